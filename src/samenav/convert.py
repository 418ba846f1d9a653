"""Turn a DUET / ScaleVLN / SAME checkpoint into a samenav policy checkpoint, and print what mapped.

    python -m samenav.convert SRC --from duet|scalevln|same model=<config> out=DST [hydra overrides] [--verbose]

``model`` names ``conf/model/<config>.yaml`` (default ``duet_base``); further overrides use Hydra syntax:
``model.img_feat_dim=768`` (DUET's ViT features), ``model.obj_feat_dim=2048``, ``moe/routing=multi``,
``moe/position=ffn``, ``moe.num_experts=8``. From ``duet`` / ``scalevln`` the model is dense unless a routing is
given — then the dense weights are *upcycled* (every expert a copy) and only the routers start fresh. From
``same`` the default MoE is SAME's (``multi`` routing, ``query`` experts). The output is read back with
``samenav.models.weights.load_policy`` or used as ``load_checkpoint(policy, DST)``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from omegaconf import OmegaConf

from samenav.models.config import compose_config, instantiate_policy, split_model_override
from samenav.models.weights import SOURCES, CheckpointShapeError, load_checkpoint, save_policy


def conversion_config(model: str, overrides: Sequence[str], source: str) -> Any:
    """The ``model`` and ``moe`` nodes as the trainer composes them; DUET / ScaleVLN default to dense."""
    extra = list(overrides)
    if source != "same" and not any(o.startswith("moe/routing=") for o in extra):
        extra.append("moe/routing=none")
    if not any(o.startswith("model.text_init=") for o in extra):
        extra.append("model.text_init=null")  # the checkpoint provides the text encoder
    return compose_config(model, extra)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m samenav.convert", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("src", help="checkpoint file of DUET / ScaleVLN / SAME (or an HF-style directory)")
    parser.add_argument("--from", dest="source", required=True, choices=SOURCES, help="codebase that wrote SRC")
    parser.add_argument("--verbose", action="store_true", help="list every mapped tensor")
    parser.add_argument("overrides", nargs="*", help="model=<config> out=<path> and Hydra overrides")
    args = parser.parse_intermixed_args(argv)

    outs = [o.removeprefix("out=") for o in args.overrides if o.startswith("out=")]
    if not outs or not outs[-1]:
        parser.error("out=DST is required")
    out = outs[-1]
    try:
        model, rest = split_model_override([o for o in args.overrides if not o.startswith("out=")], "duet_base")
    except ValueError as err:
        parser.error(str(err))

    cfg = conversion_config(model, rest, args.source)
    policy = instantiate_policy(cfg)
    try:
        report = load_checkpoint(policy, args.src, source=args.source)
    except CheckpointShapeError as err:
        print(err, file=sys.stderr)
        return 2
    print(report.format(verbose=args.verbose))
    save_policy(out, policy, OmegaConf.to_container(cfg.model, resolve=True),  # type: ignore[arg-type]
                OmegaConf.to_container(cfg.moe, resolve=True), report)  # type: ignore[arg-type]
    print(f"wrote {out} (model={model}, moe={OmegaConf.to_container(cfg.moe)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
