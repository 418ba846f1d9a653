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
  - optim: adamw           # optim.lr, optim.weight_decay, optim.betas (conf/optim/adamw.yaml)
  - lr_schedule: default   # lr_schedule.name=linear, .warmup_steps, ... (conf/lr_schedule/default.yaml)
  - trainer: cpu
  - logger: wandb          # wandb (offline unless you logged in) + CSV; logger=csv for CSV only
  - callbacks: default
  - _self_                 # before the profile: a profile's optim / lr_schedule values win over this file's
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
