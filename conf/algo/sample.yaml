# Sample only: the agent's own sampled actions with expert labels (no teacher-forced rollout).
name: sample
teacher_weight: 0.0
sample_weight: 1.0
obj_weight: 1.0
