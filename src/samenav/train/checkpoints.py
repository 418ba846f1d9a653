"""Finding and vetting checkpoints before anything uses them.

A checkpoint from another model configuration would otherwise fail deep inside ``load_state_dict`` (or, worse,
load partially); here it fails first, with the tensors and config keys that disagree.
"""

from __future__ import annotations

import logging
import pickle
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from samenav.train.errors import CheckpointMismatchError, CheckpointNotFoundError

log = logging.getLogger(__name__)

LAST = "last"
CKPT_DIR = "checkpoints"


def resolve_ckpt_path(ckpt_path: str | Path | None, output_dir: str | Path) -> Path | None:
    """``None`` -> no resume; ``"last"`` -> this run folder's ``checkpoints/last.ckpt`` (None if there is none yet:
    a fresh start, so one command both starts and resumes a run); else the file, which must exist."""
    if ckpt_path is None or str(ckpt_path) == "":
        return None
    if str(ckpt_path) == LAST:
        path = Path(output_dir) / CKPT_DIR / "last.ckpt"
        if not path.is_file():
            log.warning("ckpt_path=last: no %s yet, starting from scratch", path)
            return None
        return path
    path = Path(ckpt_path).expanduser()
    if not path.is_file():
        raise CheckpointNotFoundError(f"checkpoint {path} does not exist (ckpt_path=...; use `last` to resume the "
                                      "run folder given by hydra.run.dir)")
    return path


def load_checkpoint_file(path: str | Path) -> dict[str, Any]:
    """The checkpoint dict (on CPU); a clear error for files that are not samenav/Lightning checkpoints."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointNotFoundError(f"checkpoint {path} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except (OSError, RuntimeError, EOFError, pickle.UnpicklingError) as err:
        raise CheckpointMismatchError(f"{path}: not a readable checkpoint ({err})") from None
    if not isinstance(ckpt, dict) or not isinstance(ckpt.get("state_dict"), Mapping):
        raise CheckpointMismatchError(f"{path}: no 'state_dict' — not a samenav training checkpoint "
                                      "(convert DUET/ScaleVLN/SAME weights with python -m samenav.convert)")
    return ckpt


def _config_diff(saved: Mapping[str, Any] | None, current: Mapping[str, Any] | None, prefix: str) -> list[str]:
    saved, current = dict(saved or {}), dict(current or {})
    keys = sorted(set(saved) | set(current))
    return [f"{prefix}.{k}: checkpoint {saved.get(k)!r} vs config {current.get(k)!r}"
            for k in keys if saved.get(k) != current.get(k)]  # fmt: skip


def check_compatible(
    state: Mapping[str, torch.Tensor],
    expected: Mapping[str, torch.Tensor],
    path: str | Path,
    *,
    saved_hparams: Mapping[str, Any] | None = None,
    current_hparams: Mapping[str, Any] | None = None,
) -> None:
    """Raise ``CheckpointMismatchError`` unless ``state`` has exactly the tensor names and shapes of ``expected``."""
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    shapes = [f"{k}: checkpoint {tuple(state[k].shape)} vs model {tuple(expected[k].shape)}"
              for k in expected if k in state and tuple(state[k].shape) != tuple(expected[k].shape)]  # fmt: skip
    if not (missing or unexpected or shapes):
        return
    lines = [f"checkpoint {path} was written by a different model configuration:"]
    for title, items in (("shape differs", shapes), ("missing in checkpoint", missing), ("not in model", unexpected)):
        if items:
            more = f" ... (+{len(items) - 5} more)" if len(items) > 5 else ""
            lines.append(f"  {title} ({len(items)}): " + "; ".join(items[:5]) + more)
    if saved_hparams is not None and current_hparams is not None:
        diff = [d for node in ("model", "moe") for d in _config_diff(saved_hparams.get(node), current_hparams.get(node),
                                                                      node)]  # fmt: skip
        if diff:
            lines.append("  config keys that differ: " + "; ".join(diff[:8]))
    raise CheckpointMismatchError("\n".join(lines))


def policy_state(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The policy's own tensors from a LightningModule state dict (``policy.`` prefix removed)."""
    return {k[len("policy."):]: v for k, v in state.items() if k.startswith("policy.")}


__all__ = ["LAST", "check_compatible", "load_checkpoint_file", "policy_state", "resolve_ckpt_path"]
