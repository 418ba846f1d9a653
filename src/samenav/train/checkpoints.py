"""Finding, vetting and writing checkpoints.

A checkpoint from another model configuration would otherwise fail deep inside ``load_state_dict`` (or, worse,
load partially); here it fails first, with the tensors and config keys that disagree.

Writing: :class:`AtomicCheckpointIO` is the trainer's checkpoint plugin. Lightning's own writes through a temporary
file in ``$TMPDIR`` and moves it into place, which is a copy when ``$TMPDIR`` is another filesystem: a kill during
the copy leaves a truncated ``last.ckpt`` and an orphan in ``$TMPDIR``. Here the temporary file lies beside the
target, is flushed to disk and renamed over it (one atomic step on POSIX filesystems), so a checkpoint under its
final name is always whole; :func:`remove_orphans` clears what a kill during a write left behind.
"""

from __future__ import annotations

import logging
import pickle
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from lightning.pytorch.plugins.io import TorchCheckpointIO

from samenav.atomic import TMP_SUFFIX, write_atomically
from samenav.errors import CheckpointMismatchError, CheckpointNotFoundError, CheckpointWriteError, DivergenceError
from samenav.models.weights import policy_state

log = logging.getLogger(__name__)

LAST = "last"
CKPT_DIR = "checkpoints"



def resolve_ckpt_path(ckpt_path: str | Path | None, output_dir: str | Path, run_dir_given: bool = True) -> Path | None:
    """``None`` -> no resume; ``"last"`` -> this run folder's ``checkpoints/last.ckpt`` (None if there is none yet:
    a fresh start, so one command both starts and resumes a run); else the file, which must exist.

    ``run_dir_given``: whether the user named the run folder (``hydra.run.dir``). ``last`` in a folder Hydra just
    made up (a new time stamp) can only be a forgotten ``hydra.run.dir``: an error, not a fresh run elsewhere."""
    if ckpt_path is None or str(ckpt_path) == "":
        return None
    if str(ckpt_path) == LAST:
        from samenav.errors import RunFolderError

        if not run_dir_given:
            raise RunFolderError("ckpt_path=last resumes the run folder named by hydra.run.dir=<run folder> "
                                 f"(hydra.sweep.dir under -m); none was given, so {output_dir} is a new folder")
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


# -- writing ------------------------------------------------------------------------------------------------------
def non_finite_tensors(state: Mapping[str, Any]) -> list[str]:
    """Names of the floating-point tensors in ``state`` that hold a NaN or an infinity."""
    return [k for k, v in state.items()
            if isinstance(v, torch.Tensor) and v.is_floating_point() and not bool(torch.isfinite(v).all())]  # fmt: skip


class AtomicCheckpointIO(TorchCheckpointIO):
    """The trainer's checkpoint writer: :func:`write_atomically` in the checkpoint's own folder; a failed write
    stops the run (``CheckpointWriteError``) instead of being logged and forgotten, and weights that hold NaN /
    inf are never written over a good checkpoint (``DivergenceError``)."""

    def save_checkpoint(self, checkpoint: dict[str, Any], path: Any, storage_options: Any | None = None) -> None:
        if storage_options is not None:
            raise TypeError(f"{type(self).__name__}.save_checkpoint takes no storage_options, got {storage_options}")
        path = Path(path)
        bad = non_finite_tensors(checkpoint.get("state_dict") or {})
        if bad:
            raise DivergenceError(f"weights ({', '.join(bad[:4])}{' ...' if len(bad) > 4 else ''})",
                                  int(checkpoint.get("global_step", -1)), None,
                                  detail=f"in the checkpoint for {path}, which was not written")  # fmt: skip
        try:
            write_atomically(path, lambda f: torch.save(checkpoint, f))
        except OSError as err:
            raise CheckpointWriteError(f"cannot write checkpoint {path}: {err.strerror or err}") from None


def remove_orphans(*folders: Path) -> list[Path]:
    """Delete the temporary files (``.NAME.*.tmp``) a killed write left in ``folders``; returns what was removed.
    Only call this while holding the run folder's lock: another run's write in progress looks the same."""
    removed = []
    for folder in folders:
        if folder.is_dir():
            for tmp in folder.glob(f".*{TMP_SUFFIX}"):
                if tmp.is_file():
                    tmp.unlink(missing_ok=True)
                    removed.append(tmp)
    if removed:
        log.info("removed %d temporary file(s) of an interrupted write: %s", len(removed),
                 ", ".join(p.name for p in removed))  # fmt: skip
    return removed


__all__ = [
    "LAST",
    "AtomicCheckpointIO",
    "check_compatible",
    "load_checkpoint_file",
    "non_finite_tensors",
    "policy_state",
    "remove_orphans",
    "resolve_ckpt_path",
    "write_atomically",
]
