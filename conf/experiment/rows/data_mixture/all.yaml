# @package _global_
# Table 1 row 'all' (experiments/specs/data_mixture.yaml): R2R + REVERIE + MP3D, the experiment's own config.
{}
