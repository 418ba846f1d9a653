# DAgger with more teacher forcing, for `profile=quick` (the tiny model trained from scratch for 28 min): the
# teacher-forced rollout's weight 0.5 instead of the paper's 0.2. In two seeds on the small world it raised R2R SR
# from 44.7 / 58.7 to 56.7 / 57.3 and R2R SPL from 27.9 / 42.2 to 45.4 / 44.6 (TL 15 m instead of 19-24 m: the agent
# stops nearer the goal instead of wandering past it); REVERIE and ObjectNav SR fell 4-12 points
# (experiments/acceptance/2026-12-17-teacher-weight/). The paper's tables (+experiment=...) keep algo=dagger.
defaults:
  - dagger
teacher_weight: 0.5
