# DAgger with more teacher forcing, for `profile=quick` (the tiny model trained from scratch on a short budget): the
# teacher-forced rollout weighs 0.5 instead of the paper's 0.2, so the agent sees more stops at the reference end
# (the runs behind the choice: docs/results.md). The paper's tables (+experiment=...) keep algo=dagger.
defaults:
  - dagger
teacher_weight: 0.5
