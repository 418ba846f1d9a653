"""Training: the LightningModule, the run (``train``), checkpoints, evaluation, results files.

``python -m samenav.train`` is the command line; ``samenav.train.run.train(cfg)`` the same run in-process, with
``samenav.train.config.compose_config("train", overrides, output_dir)`` building ``cfg`` as the CLI would.
"""
