"""Turn a DUET / ScaleVLN / SAME checkpoint into a samenav policy checkpoint, and print what mapped.

    python -m samenav.convert SRC [--from auto|duet|scalevln|same] [model=<config>] out=DST [overrides] [--verbose]

``model`` names ``conf/model/<config>.yaml`` (default ``duet_base``). The sizes the checkpoint's tensors fix
(image / object / angle feature sizes, vocabulary, hidden and FFN width, number of layers, experts) are read off
the checkpoint and override the config's, each one printed; ``model.num_heads`` cannot be seen in the tensors and
stays the config's. An override given here (``model.img_feat_dim=768``, ``moe/routing=multi``,
``moe/position=ffn``, ``moe.num_experts=8``) wins; if it does not fit, the error lists every disagreeing tensor
and the override that would fit (exit code 2). From a dense file (DUET, ScaleVLN) the model is dense unless a
routing is given: then the dense weights are *upcycled* (every expert a copy) and only the routers start fresh.
From a file with experts (SAME) the experts' position and number come from the file, the routing from its
routers where they tell (else SAME's ``multi``). ``--from`` (default ``auto``: read from the file) only checks.
The output is what ``init_from=DST`` (training) and ``ckpt=DST`` (``python -m samenav.eval``) read.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from typing import Any

from hydra.errors import InstantiationException
from omegaconf import OmegaConf

from samenav.models.config import build_policy, compose_config, split_model_override
from samenav.models.weights import (
    SOURCES,
    CheckpointShapeError,
    checkpoint_tensors,
    detect_format,
    fitting_overrides,
    infer_model_sizes,
    load_checkpoint,
    read_raw,
    save_policy,
    strip_prefixes,
)


def conversion_config(model: str, overrides: Sequence[str], source: str) -> Any:
    """The ``model`` and ``moe`` nodes as the trainer composes them; DUET / ScaleVLN default to dense."""
    extra = list(overrides)
    if source != "same" and not any(o.startswith("moe/routing=") for o in extra):
        extra.append("moe/routing=none")
    if not any(o.startswith("model.text_init=") for o in extra):
        extra.append("model.text_init=null")  # the checkpoint provides the text encoder
    return compose_config(model, extra)


def infer_routing(names: Sequence[str]) -> str | None:
    """SAME's routing from its router tensors where they tell; None where they do not (``task`` / ``text_task``)."""
    if any(".moe.gate." in k for k in names):
        return "token"
    merge = any(".routing_embed_merge." in k for k in names)
    task = any(".task_embedding." in k for k in names)
    if merge:
        return "multi_task" if task else "multi"
    if any("_encoder.encoder.router." in k for k in names):
        return None if task else "text"
    return None


def shape_overrides(tensors: Mapping[str, Any], model: str, given: Sequence[str], with_experts: bool,
                    ) -> list[tuple[str, str]]:
    """``(override, evidence)`` for each size of the checkpoint that config ``model`` lacks and ``given`` leaves."""
    def named(key: str) -> bool:
        return any(o.split("=", 1)[0].lstrip("+~") == key for o in given)

    base = compose_config(model, [o for o in given if not o.startswith("moe")])
    out = [(f"{key}={'null' if value is None else value}", evidence)
           for key, value, evidence in fitting_overrides(tensors, base.model) if not named(key)]
    if with_experts:
        sizes = infer_model_sizes(tensors)
        if "moe.position" in sizes and not named("moe/position"):
            out.append((f"moe/position={sizes['moe.position'][0]}", sizes["moe.position"][1]))
        if "moe.num_experts" in sizes and not named("moe.num_experts"):
            out.append((f"moe.num_experts={sizes['moe.num_experts'][0]}", sizes["moe.num_experts"][1]))
        routing = infer_routing(list(strip_prefixes(tensors)))
        if routing is not None and not named("moe/routing"):
            out.append((f"moe/routing={routing}", "its router tensors"))
    return out


def fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m samenav.convert", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("src", help="checkpoint file of DUET / ScaleVLN / SAME (or an HF-style directory)")
    parser.add_argument("--from", dest="source", default="auto", choices=[s for s in SOURCES if s != "samenav"],
                        help="codebase that wrote SRC (default: read from the file)")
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

    try:
        raw = read_raw(args.src)
        fmt = detect_format(raw)
    except (OSError, ValueError) as err:
        return fail(f"{args.src}: {err}" if str(args.src) not in str(err) else str(err))
    if fmt in ("samenav", "lightning"):
        return fail(f"{args.src} is already a samenav {'policy file' if fmt == 'samenav' else 'training checkpoint'}; "
                    "use it as init_from= or ckpt= directly")
    tensors = checkpoint_tensors(raw, fmt)
    source = "same" if fmt == "same" or args.source == "same" else "duet"
    inferred = shape_overrides(tensors, model, rest, with_experts=fmt == "same")
    for override, evidence in inferred:
        print(f"from the checkpoint's shapes: {override}  ({evidence})")
    cfg = conversion_config(model, [*rest, *(o for o, _ in inferred)], source)
    try:
        policy = build_policy(cfg.model, cfg.moe)
    except (InstantiationException, TypeError, ValueError) as err:  # hydra wraps the constructor's ValueError
        cause = err.__cause__ or err
        return fail(f"model config {model} with {' '.join(rest + [o for o, _ in inferred]) or 'no overrides'}: "
                    f"{str(cause).splitlines()[0]} (model.num_heads is not visible in the checkpoint; set it)")
    try:
        report = load_checkpoint(policy, raw, source=args.source, name=str(args.src))
    except CheckpointShapeError as err:
        print(err, file=sys.stderr)
        return 2
    except ValueError as err:
        return fail(str(err).splitlines()[0])
    print(report.format(verbose=args.verbose))
    save_policy(out, policy, OmegaConf.to_container(cfg.model, resolve=True),  # type: ignore[arg-type]
                OmegaConf.to_container(cfg.moe, resolve=True), report)  # type: ignore[arg-type]
    print(f"wrote {out} (model={model}, moe={OmegaConf.to_container(cfg.moe)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
