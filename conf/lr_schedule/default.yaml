# The learning-rate multiplier (samenav.train.schedule): LambdaLR applies it at every optimizer step. The module
# completes this partial with trainer.max_steps and the trainer.max_time Timer.
_target_: samenav.train.schedule.schedule_factor
_partial_: true
name: constant          # constant | linear | cosine (decay to final x lr at total_steps)
warmup_steps: 0         # linear warmup from lr / warmup_steps
total_steps: null       # null = trainer.max_steps
decay_steps: null       # null = decay from the end of warmup; N = hold the peak, decay over the last N steps
clock: steps            # steps | time: the budget is trainer.max_time, the rate decays over its last decay_fraction
decay_fraction: null    # clock=time only: e.g. 0.3 = hold the peak for 70% of max_time, then decay to final x lr
final: 0.0
