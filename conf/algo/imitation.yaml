# Imitation only: teacher forcing along the reference path.
name: imitation
teacher_weight: 1.0
sample_weight: 0.0
obj_weight: 1.0
