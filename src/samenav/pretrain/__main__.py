"""``python -m samenav.pretrain [overrides]`` — pretrain the dense DUET backbone with MLM, MRC, SAP and OG.

Examples::

    python -m samenav.pretrain                            # profile=quick: cached under data/pretrained/quick-<key>
    python -m samenav.pretrain profile=smoke              # seconds: tiny world and model
    python -m samenav.pretrain +experiment=scalevln       # ScaleVLN's recipe: R2R + augmentation, MLM + SAP
    python -m samenav.pretrain proxy.tasks.mrc=0 proxy.mlm_mask_rate=0.2
    python -m samenav.pretrain -m seed=0,1
    python -m samenav.pretrain profile=full trainer=gpu   # paper size
    python -m samenav.pretrain ckpt_path=last hydra.run.dir=<its run dir>   # resume a killed run
    python -m samenav.train init_from=<run dir>/policy.pt # fine-tune from it
"""

from __future__ import annotations

import sys

from omegaconf import DictConfig

from samenav.cli import hydra_command
from samenav.pretrain.config import expand_overrides
from samenav.train.config import register_resolvers

register_resolvers()


def _pretrain(cfg: DictConfig) -> int:
    from samenav.pretrain.run import main

    return main(cfg)


if __name__ == "__main__":
    sys.argv = [sys.argv[0], *expand_overrides(sys.argv[1:])]
    hydra_command("pretrain", _pretrain)()
