"""Config scalars checked against the type hints of the constructor they go to, so a wrong value names its key.

Some constructors store a value of the wrong type without complaint (Lightning's Trainer takes
``max_steps=3.5``); others fail deep inside with a message about the operation, not the key
(``'<=' not supported between 'float' and 'str'`` for ``optim.lr=abc``). ``mistyped`` turns either into
``optim.lr='abc': expected float | Tensor``.
"""

from __future__ import annotations

import types
import typing
from typing import Any

import torch
from omegaconf import OmegaConf


def admits(hint: Any, value: Any) -> bool:
    """Whether a plain config value fits a type hint. Hints it cannot judge (other classes, containers) admit
    everything, so only a clear mismatch (``max_steps=abc``) is named."""
    origin = typing.get_origin(hint)
    if origin is typing.Union or origin is types.UnionType:
        return any(admits(h, value) for h in typing.get_args(hint))
    if origin is typing.Literal:
        return value in typing.get_args(hint)
    if hint is type(None):
        return value is None
    if hint in (int, float):  # YAML's 1 is an int where a float is asked; a bool is no number
        return isinstance(value, (int, float) if hint is float else int) and not isinstance(value, bool)
    if hint in (bool, str):
        return isinstance(value, hint)
    if hint is torch.Tensor:  # a config scalar becomes a tensor only as a number (an optimizer's lr)
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    return True


def _name(hint: Any) -> str:
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return " | ".join(_name(h) for h in typing.get_args(hint))
    if hint is type(None):
        return "None"
    return hint.__name__ if isinstance(hint, type) else str(hint).replace("typing.", "")


def mistyped(node: Any, key: str) -> str | None:
    """The first scalar of ``node`` whose value its ``_target_``'s signature rules out, as ``key.name=value:
    expected hint``; None when every scalar fits or the target has no hints to judge by."""
    from hydra.utils import get_object

    try:
        target = get_object(node._target_)
        hints = typing.get_type_hints(target.__init__ if isinstance(target, type) else target)
    except Exception:  # no hints to judge by: the caller reports the constructor's own error
        return None
    for name, value in OmegaConf.to_container(node, resolve=True).items():
        if name in hints and (value is None or isinstance(value, (bool, int, float, str))) \
                and not admits(hints[name], value):  # fmt: skip
            return f"{key}.{name}={value!r}: expected {_name(hints[name])}"
    return None


__all__ = ["admits", "mistyped"]
