# python -m samenav.eval ckpt=PATH — evaluate a checkpoint on every task and split; writes submit_{task}_{split}.json
# (scored by `python -m samenav.score`) and metrics.json into the run dir.
# python -m samenav.eval policy=random profile=quick — the uniformly random control policy.
defaults:
  - paths: default
  - hydra: default
  - data: seven_tasks
  - task: default
  - model: small
  - moe: default
  - algo: dagger           # not used by evaluation; here so that a profile's algo choice composes
  - trainer: cpu           # not used by evaluation (see `device`); here so that a profile's trainer choice composes
  - _self_
  - profile: quick

task_name: eval
seed: 0
run_name: ${samenav.run_name:${task_name},${seed}}   # eval/s0 (docs/report.md)
report: true               # write report/index.html (metrics, routing, paths) at the end (samenav.report)
torch_threads: null         # intra-op CPU threads (null = torch's default); 1 on a busy shared machine
matmul_precision: highest   # fp32 matmuls in fp32; medium = bf16 products, fp32 sums (CPUs with bf16 units); GPUs: TF32 at high
policy: checkpoint         # checkpoint | random
ckpt: null                 # required for policy=checkpoint
use_ckpt_config: true      # build the model from the checkpoint's own model/moe config (else from cfg.model/cfg.moe)
splits: [val_seen, val_unseen, test]
batch_size: ${data.val_batch_size}
device: auto               # auto | cpu | cuda
max_episodes: null         # cap per task and split (the first ones; a quick check)
