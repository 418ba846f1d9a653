# Lightning Trainer arguments: every key is passed to lightning.pytorch.Trainer (`trainer.<arg>=...`; an argument not
# listed here: `+trainer.<arg>=...`). Training is step-based: the loader is endless, trainer.max_steps ends training.
_target_: lightning.pytorch.Trainer
default_root_dir: ${paths.output_dir}
max_steps: 20000
max_time: null                  # "DD:HH:MM:SS" wall-clock cap on training (evaluation runs after it)
val_check_interval: 500         # validate every N training steps ...
check_val_every_n_epoch: null   # ... counted over the whole run, not per epoch
num_sanity_val_steps: 0
gradient_clip_val: 40.0         # grad-norm clipping (DUET's 40)
gradient_clip_algorithm: norm
log_every_n_steps: 10
precision: 32-true
deterministic: false
use_distributed_sampler: false  # samenav's step sampler shards batches itself (same task on every rank)
enable_progress_bar: true
enable_model_summary: true
enable_checkpointing: true
fast_dev_run: false             # true / N: N training and validation batches, no checkpoints or loggers
min_steps: null
limit_train_batches: null
limit_val_batches: null         # per validation loader: a fraction or a number of batches
accumulate_grad_batches: 1
detect_anomaly: false
profiler: null                  # simple | advanced | pytorch
benchmark: null
