# python -m samenav.train — SAME on the seven-task mixture of the embedded procedural world, then evaluation.
# Every key is a Hydra override: `profile=smoke`, `trainer.max_steps=100`, `data.blind=true`, `moe/routing=token`,
# `+experiment=moe_routing`, `-m seed=0,1,2`. Resume a killed run: `ckpt_path=last hydra.run.dir=<its run dir>`.
defaults:
  - paths: default
  - hydra: default
  - data: seven_tasks
  - task: default
  - model: small
  - moe: default
  - algo: dagger
  - trainer: cpu
  - logger: wandb          # wandb (offline unless you logged in) + CSV; logger=csv for CSV only
  - callbacks: default
  - _self_                 # before the profile: a profile's optim / schedule values win over this file's defaults
  - profile: quick         # smoke | quick | full: world preset, model size and schedule together

task_name: train
seed: 0
run_name: ${samenav.run_name:${task_name},${seed}}   # loggers' run name: <experiment>/<row>/s<seed>, train/s0 (docs/report.md)
run_group: ${samenav.run_group:${task_name}}        # the table or experiment (else the task name)
run_tags: ${samenav.run_tags:${oc.select:profile_name,null}}   # profile:<profile>, data:<task mixture>
report: true               # write report/index.html (curves, metrics, routing, paths) at the end (samenav.report)
torch_threads: null         # intra-op CPU threads (null = torch's default); 1 on a busy shared machine
matmul_precision: highest   # fp32 matmuls in fp32; medium = bf16 products, fp32 sums (CPUs with bf16 units); GPUs: TF32 at high
ckpt_path: null            # a .ckpt to resume from, or `last` (this run dir's checkpoints/last.ckpt)
overwrite: false           # true: a fresh run may replace the finished run in its folder (docs/runs.md)
init_from: null            # weights to initialise the policy from (no optimizer state)
init_source: auto          # its format: auto (read from the file) | samenav (policy file or .ckpt) | duet | scalevln | same
evaluate: true             # evaluate the best checkpoint on every task and split after training
eval_splits: [val_seen, val_unseen, test]
eval_batch_size: ${data.val_batch_size}
eval_max_episodes: null    # cap per task and split of the final evaluation (null = every episode)
optim:
  lr: 1.0e-5
  schedule:
    name: constant          # constant | linear | cosine (decay to final x lr at total_steps)
    warmup_steps: 0         # linear warmup from lr / warmup_steps
    total_steps: null       # null = trainer.max_steps
    decay_steps: null       # null = decay from the end of warmup; N = hold the peak, decay over the last N steps
    clock: steps            # steps | time: the budget is trainer.max_time, the rate decays over its last decay_fraction
    decay_fraction: null    # clock=time only: e.g. 0.3 = hold the peak for 70% of max_time, then decay to final x lr
    final: 0.0
  weight_decay: 0.01
  betas: [0.9, 0.999]
