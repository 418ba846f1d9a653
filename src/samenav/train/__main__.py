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

import sys

import hydra
from omegaconf import DictConfig

from samenav.train.config import CONF_DIR, register_resolvers

register_resolvers()


@hydra.main(config_path=str(CONF_DIR), config_name="train", version_base="1.3")
def _hydra_main(cfg: DictConfig) -> None:
    from samenav.train.run import main

    code = main(cfg)
    if code:
        sys.exit(code)


if __name__ == "__main__":
    _hydra_main()
