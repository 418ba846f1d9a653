"""``python -m samenav.train [overrides]`` — train SAME (default: seven tasks, embedded world) and evaluate it.

Examples::

    python -m samenav.train                                  # profile=quick: small world, small model, CPU
    python -m samenav.train profile=smoke                    # seconds: tiny world and model
    python -m samenav.train data.blind=true                  # language-blind control
    python -m samenav.train +experiment=moe_routing          # one table's default row
    python -m samenav.train -m seed=0,1,2                    # a multirun
    python -m samenav.train ckpt_path=last hydra.run.dir=outputs/train/runs/<time>   # resume a killed run
"""

from __future__ import annotations

from omegaconf import DictConfig

from samenav.cli import hydra_command
from samenav.train.config import register_resolvers

register_resolvers()


def _train(cfg: DictConfig) -> int:
    from samenav.train.run import main

    return main(cfg)


train_command = hydra_command("train", _train)

if __name__ == "__main__":
    train_command()
