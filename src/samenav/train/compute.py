"""Process-wide compute settings of a run: CPU threads, the fp32 matmul precision, freed memory kept for reuse.

``configure`` runs in the launching process (``samenav.train``, ``samenav.eval``) and, through
:class:`samenav.train.callbacks.ComputeSettings`, again on every DDP rank: spawned ranks start from a fresh
interpreter that inherits none of these settings.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import logging
import platform
from collections.abc import Iterator

import torch

from samenav.errors import ConfigError

log = logging.getLogger(__name__)

MATMUL_PRECISIONS = ("highest", "high", "medium")
_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4  # mallopt parameters (malloc.h)


def configure(threads: int | None = None, matmul_precision: str = "highest") -> None:
    """``threads``: intra-op CPU threads (None = torch's default). ``matmul_precision``: torch's
    ``set_float32_matmul_precision``; "highest" computes fp32 matmuls in fp32, "medium" lets them use bf16 products
    with fp32 accumulation (2.4-2.8x the fp32 throughput on CPUs with AMX; on GPUs "high" means TF32)."""
    if matmul_precision not in MATMUL_PRECISIONS:
        raise ConfigError(f"matmul_precision: expected one of {', '.join(MATMUL_PRECISIONS)}, got {matmul_precision!r}")
    if threads:
        torch.set_num_threads(int(threads))
    torch.set_float32_matmul_precision(matmul_precision)
    keep_freed_memory()


@contextlib.contextmanager
def matmul_precision(name: str) -> Iterator[None]:
    """torch's fp32 matmul precision set to ``name`` inside the block and restored after it (benchmarks, tests)."""
    before = torch.get_float32_matmul_precision()
    torch.set_float32_matmul_precision(name)
    try:
        yield
    finally:
        torch.set_float32_matmul_precision(before)


@functools.cache
def keep_freed_memory() -> bool:
    """Have glibc's malloc keep freed memory for the next allocation instead of returning it to the system.

    By default glibc maps every block above its mmap threshold (128 KiB, adapting up to 32 MiB) separately and
    unmaps it on free, so a training step's large activations and gradients land on fresh pages that the kernel
    zeroes and faults in again at every step: a tenth of the paper-size model's training step on the CPU. With
    mmap and trimming off, freed blocks stay in the heap and the next step reuses them; the process keeps its peak
    size. Returns whether the setting took (False where the C library is not glibc).
    """
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    done = bool(libc.mallopt(_M_MMAP_MAX, 0)) and bool(libc.mallopt(_M_TRIM_THRESHOLD, 2**31 - 1))
    log.debug("glibc malloc keeps freed memory: %s", done)
    return done


__all__ = ["MATMUL_PRECISIONS", "configure", "keep_freed_memory", "matmul_precision"]
