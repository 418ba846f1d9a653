"""Observations -> padded tensors, once per navigation step.

Everything per element is plain numpy stacking; the result is moved to the policy's device with one
:func:`device_tensor` per field, so the batch costs a handful of tensor ops whatever its size.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import Tensor

from samenav.models.inputs import PanoramaInputs, TextInputs

if TYPE_CHECKING:
    from samenav.data.episode import Episode
    from samenav.sim.env import Observation


def device_tensor(array: np.ndarray, device: torch.device | str) -> Tensor:
    """``array`` as a tensor on ``device`` without a host synchronisation.

    On the CPU the tensor shares the array's memory. On CUDA a blocking copy from pageable memory waits for the
    stream (a sync at every navigation step); from pinned memory with ``non_blocking`` it is queued behind the
    kernels already launched, and the pinned buffer lives until the copy is done (torch's caching host allocator).
    """
    tensor = torch.from_numpy(array)
    device = torch.device(device)
    if device.type == "cpu":
        return tensor
    if device.type == "cuda":
        return tensor.pin_memory().to(device, non_blocking=True)
    return tensor.to(device)


@dataclass
class ObservationBatch:
    """One step's observations as arrays, plus the candidate layout the graph memory needs.

    Candidates are flattened over the batch (``C`` = total candidates): ``cand_batch[c]`` is the element,
    ``cand_view[c]`` the view (MatterSim ``pointId``) the candidate is seen in.
    """

    inputs: PanoramaInputs
    scans: list[str]
    viewpoints: list[str]
    headings: np.ndarray  # (B,) radians
    elevations: np.ndarray  # (B,)
    positions: np.ndarray  # (B, 3)
    cand_batch: np.ndarray  # (C,) int64
    cand_view: np.ndarray  # (C,) int64
    cand_vps: list[str]  # (C,)
    cand_positions: np.ndarray  # (C, 3)
    obj_ids: list[list[str]]  # per element, the ids of its K_b objects (empty without objects)
    obj_directions: np.ndarray | None  # (B, K, 2) absolute heading / elevation of each object, or None

    @property
    def batch_size(self) -> int:
        return len(self.viewpoints)


def _stack_padded(arrays: Sequence[np.ndarray], width: int, tail: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Stack ``(K_b, *tail)`` arrays into ``(B, width, *tail)`` zeros-padded, with a ``(B, width)`` mask."""
    out = np.zeros((len(arrays), width, *tail), dtype=np.float32)
    mask = np.zeros((len(arrays), width), dtype=bool)
    for b, a in enumerate(arrays):
        k = len(a)
        if k:
            out[b, :k] = a
            mask[b, :k] = True
    return out, mask


def batch_observations(observations: Sequence[Observation], device: torch.device | str = "cpu") -> ObservationBatch:
    """Stack a batch of observations into :class:`PanoramaInputs` and the flat candidate layout.

    Objects (REVERIE / SOON) are padded to the largest count in the batch, at least one slot so that the
    object branch always has a (masked) token; batches without any object store carry ``None``.
    Two candidates seen in the same view share that view's token: ``cand_mask`` marks the view once and the
    graph memory links it to the first listed one (DUET instead duplicates the view token per candidate).
    """
    views = np.stack([o.view_feats for o in observations]).astype(np.float32, copy=False)
    angles = np.stack([o.view_angles for o in observations]).astype(np.float32, copy=False)
    b_size, num_views = views.shape[:2]

    cand_batch = np.fromiter((b for b, o in enumerate(observations) for _ in o.candidates), dtype=np.int64)
    cands = [c for o in observations for c in o.candidates]
    cand_view = np.fromiter((c.point_id for c in cands), dtype=np.int64, count=len(cands))
    cand_positions = (
        np.stack([c.position for c in cands]).astype(np.float64) if cands else np.zeros((0, 3), dtype=np.float64)
    )
    cand_mask = np.zeros((b_size, num_views), dtype=bool)
    cand_mask[cand_batch, cand_view] = True

    has_objects = any(o.obj_feats is not None for o in observations)
    obj_feats = obj_angles = obj_boxes = obj_mask = None
    obj_directions = None
    obj_ids: list[list[str]] = [[str(i) for i in (o.obj_ids if o.obj_feats is not None else ())] for o in observations]
    if has_objects:
        width = max(1, max(len(ids) for ids in obj_ids))
        dim = next(o.obj_feats.shape[1] for o in observations if o.obj_feats is not None)
        angle_dim = angles.shape[2]
        empty = (np.zeros((0, dim)), np.zeros((0, angle_dim)), np.zeros((0, 3)))
        parts = [(o.obj_feats, o.obj_angles, o.obj_boxes) if o.obj_feats is not None else empty for o in observations]
        feats, mask = _stack_padded([p[0] for p in parts], width, (dim,))
        oang, _ = _stack_padded([p[1] for p in parts], width, (angle_dim,))
        boxes, _ = _stack_padded([p[2] for p in parts], width, (3,))
        obj_directions = _object_directions(oang, observations, width)
        obj_feats, obj_angles, obj_boxes, obj_mask = (device_tensor(x, device) for x in (feats, oang, boxes, mask))

    inputs = PanoramaInputs(
        view_feats=device_tensor(views, device),
        view_angles=device_tensor(angles, device),
        view_mask=torch.ones(b_size, num_views, dtype=torch.bool, device=device),
        cand_mask=device_tensor(cand_mask, device),
        obj_feats=obj_feats,
        obj_angles=obj_angles,
        obj_boxes=obj_boxes,
        obj_mask=obj_mask,
    )
    return ObservationBatch(
        inputs=inputs,
        scans=[o.scan for o in observations],
        viewpoints=[o.viewpoint for o in observations],
        headings=np.array([o.heading for o in observations], dtype=np.float64),
        elevations=np.array([o.elevation for o in observations], dtype=np.float64),
        positions=np.stack([o.position for o in observations]).astype(np.float64),
        cand_batch=cand_batch,
        cand_view=cand_view,
        cand_vps=[c.viewpoint for c in cands],
        cand_positions=cand_positions,
        obj_ids=obj_ids,
        obj_directions=obj_directions,
    )


def _object_directions(obj_angles: np.ndarray, observations: Sequence[Observation], width: int) -> np.ndarray:
    """Absolute (heading, elevation) of each object, for SOON's predicted target direction.

    Taken from ``Observation.obj_directions`` where the environment gives them, else recovered from the
    agent-relative angle feature [sin h, cos h, sin e, cos e] plus the agent's heading / elevation.
    """
    given = [getattr(o, "obj_directions", None) for o in observations]
    if all(d is not None or o.obj_feats is None for d, o in zip(given, observations)):
        out, _ = _stack_padded([d if d is not None else np.zeros((0, 2)) for d in given], width, (2,))
        return out.astype(np.float64)
    heading = np.arctan2(obj_angles[..., 0], obj_angles[..., 1])
    elevation = np.arctan2(obj_angles[..., 2], obj_angles[..., 3])
    base_h = np.array([o.heading for o in observations])[:, None]
    base_e = np.array([o.elevation for o in observations])[:, None]
    return np.stack([np.mod(heading + base_h, 2 * np.pi), elevation + base_e], -1)


def text_inputs(episodes: Sequence[Episode], device: torch.device | str = "cpu") -> TextInputs:
    """Pad the episodes' pre-encoded instructions ([CLS] ... [SEP]) into one id matrix."""
    lengths = np.array([len(e.instr_encoding) for e in episodes], dtype=np.int64)
    width = max(1, int(lengths.max()))
    ids = np.zeros((len(episodes), width), dtype=np.int64)
    mask = np.arange(width)[None, :] < lengths[:, None]
    ids[mask] = np.fromiter((t for e in episodes for t in e.instr_encoding), dtype=np.int64, count=int(lengths.sum()))
    task_ids = np.array([e.task_id for e in episodes], dtype=np.int64)
    return TextInputs(
        ids=device_tensor(ids, device),
        mask=device_tensor(mask, device),
        task_ids=device_tensor(task_ids, device),
    )


__all__ = ["ObservationBatch", "batch_observations", "device_tensor", "text_inputs"]
