"""``python -m samenav.world preset=tiny|small|paper out=DIR seed=N [layout=NAME] [world.KEY=VALUE ...]`` — generate a
procedural world in the DUET data formats (Hydra, conf/world.yaml), its files named as ``conf/data/layout/NAME.yaml``
says (samenav's own by default; duet, scalevln, same: the releases' names).

``world.KEY=VALUE`` overrides one field of the preset (``world.houses.train=8``, ``world.camera.feature_dim=768``).
Options are checked before Hydra runs so that a typo fails with the list of valid ones.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Sequence

TOP_LEVEL = ("preset", "out", "seed", "layout")


def check_overrides(args: Sequence[str]) -> list[str]:
    """Validate ``key=value`` arguments; returns them with ``world.*`` keys made appendable (``+world.*``)."""
    from samenav.world.config import available_presets, validate_key

    out = []
    for arg in args:
        if arg.startswith("-") or "=" not in arg:
            out.append(arg)  # Hydra flags (--help, -m, --cfg job ...)
            continue
        key, value = arg.split("=", 1)
        bare = key.lstrip("+~")
        if bare.startswith("hydra.") or bare.startswith("hydra/"):
            out.append(arg)
        elif bare in TOP_LEVEL:
            if bare == "preset" and value not in available_presets():
                raise ValueError(f"unknown world preset {value!r}; valid presets: {', '.join(available_presets())}")
            from samenav.data.layout import available_layouts

            if bare == "layout" and value not in available_layouts():
                raise ValueError(f"unknown data layout {value!r}; valid layouts: {', '.join(available_layouts())}")
            out.append(f"{bare}={value}")
        elif bare.startswith("world."):
            validate_key(bare[len("world.") :])
            out.append(f"++{bare}={value}")
        else:
            raise ValueError(f"unknown option {bare!r}; valid options: {', '.join(TOP_LEVEL)}, world.KEY "
                             "(a preset field, e.g. world.houses.train)")  # fmt: skip
    return out


def _run() -> None:
    from omegaconf import DictConfig, OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from samenav.cli import hydra_command
    from samenav.world.build import generate
    from samenav.world.config import conf_dir

    def main(cfg: DictConfig) -> None:
        try:
            overrides = _flatten(OmegaConf.to_container(cfg.world, resolve=True) or {})
            root = generate(str(cfg.preset), cfg.out, seed=int(cfg.seed), overrides=overrides, layout=str(cfg.layout))
        except OmegaConfBaseException as err:  # a value of the wrong type: name the key (world.houses.train)
            key, first = getattr(err, "full_key", None), str(err).splitlines()[0]
            _fail(f"world.{key}: {first}" if key else first)
        except ValueError as err:  # an impossible value (houses.train=0 ...): the generator names the field
            _fail(f"world option: {err}")
        except OSError as err:  # out= a folder that cannot be created or written
            _fail(f"out={cfg.out}: cannot write the world there ({err.strerror or err})")
        print(f"world {cfg.preset} (seed {cfg.seed}, layout {cfg.layout}) written to {root}")

    hydra_command("world", main, conf_dir())()


def _fail(message: str) -> None:
    """One line and exit 2 from inside Hydra's main (which would print a traceback for an exception)."""
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and not str(prefix + k).startswith(("houses", "episodes", "instructions_per_path")):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def cli(argv: Sequence[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        sys.argv = [sys.argv[0], *check_overrides(args)]
        _run()
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(cli())
