# python -m samenav.world preset=tiny|small|paper out=DIR seed=N [world.KEY=VALUE ...]
# `preset` names conf/world/{preset}.yaml; world.KEY=VALUE overrides one of its fields (house.spacing, houses.train,
# camera.feature_dim, episodes.r2r.train, ...).
defaults:
  - override hydra/job_logging: stdout
  - _self_

preset: small
out: data/world
seed: 0
layout: samenav  # file names of conf/data/layout/{layout}.yaml: samenav | duet | scalevln | same
world: {}
hydra:
  output_subdir: null
  help:  # `--help`: a usage line first, then the composed config
    app_name: python -m samenav.world
    header: "usage: ${hydra.help.app_name} [preset=tiny|small|paper] [out=DIR] [seed=N] [layout=samenav|duet|scalevln|same] [world.KEY=VALUE ...]\n"
  run:
    dir: .
