# Lightning Trainer arguments (any key here or `trainer.<arg>=...` on the command line is passed to
# lightning.pytorch.Trainer). Training is step-based: the loader is endless, trainer.max_steps ends training.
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
