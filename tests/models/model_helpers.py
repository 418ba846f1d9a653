"""Builders for the model tests: contract-valid random batches (``models.synthetic``) and one policy step."""

from __future__ import annotations

from dataclasses import dataclass

from samenav.models import NavInputs, PanoramaInputs, SAMEPolicy, TextInputs
from samenav.models.synthetic import nav_inputs_from_panorama, random_panorama, random_text


@dataclass
class Batch:
    text: TextInputs
    pano: PanoramaInputs


def make_batch(batch: int = 4, num_objects: int = 5, seed: int = 0, obj_dim: int | None = None) -> Batch:
    return Batch(random_text(batch, max_len=12, seed=seed),
                 random_panorama(batch, num_objects=num_objects, obj_dim=obj_dim, seed=seed + 1))


def run_step(policy: SAMEPolicy, batch: Batch, nav_seed: int = 2, num_nodes: int = 8,
             ) -> tuple[object, NavInputs]:
    """encode_text -> encode_panorama -> navigate; returns (NavOutput, NavInputs)."""
    text = policy.encode_text(batch.text)
    pano = policy.encode_panorama(batch.pano)
    nav = nav_inputs_from_panorama(batch.pano, pano, num_nodes=num_nodes, seed=nav_seed)
    return policy.navigate(text, pano, nav), nav
