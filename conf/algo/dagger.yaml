# DAgger (DUET/SAME): teacher-forced rollout along the reference path (weight 0.2) + rollout that samples its
# actions with "spl" expert labels (weight 1.0); obj_weight scales the object-grounding CE (REVERIE, SOON).
name: dagger
teacher_weight: 0.2
sample_weight: 1.0
obj_weight: 1.0
