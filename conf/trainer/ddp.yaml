# Data parallel: every rank draws the same task each step and a disjoint shard of the global batch
# (global batch = data.batch_size x devices). CPU test run: trainer=ddp trainer.accelerator=cpu trainer.devices=2
# trainer.strategy=ddp_spawn
defaults:
  - default
accelerator: auto
devices: auto
num_nodes: 1
strategy: ddp                    # the policy gives every parameter a gradient: no find_unused_parameters needed
sync_batchnorm: false
