"""Per-house context shared by every task sampler: graph, camera, describer, object goal viewpoints, tokenizer."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from samenav.data.tokenizer import BertTokenizer, default_tokenizer
from samenav.tasks import get_task
from samenav.world.camera import Camera
from samenav.world.graph import HouseGraph
from samenav.world.house import House, ObjectInstance
from samenav.world.language.describe import Describer

SPLIT_CODES = {"train": 1, "val_seen": 2, "val_unseen": 3, "test": 4}


class Encoder:
    """bert-base-uncased ids of the world's texts: ``BertTokenizer.encode``, truncated on the right."""

    def __init__(self, tokenizer: BertTokenizer | None = None) -> None:
        self.tok = tokenizer or default_tokenizer()

    def encode(self, text: str, max_len: int) -> list[int]:
        return self.tok.encode(text, max_len)


@dataclass
class HouseContext:
    """Everything a sampler needs about one house."""

    house: House
    graph: HouseGraph
    camera: Camera
    encoder: Encoder
    seed: int
    max_tokens: int = 512
    used_pairs: set[tuple[int, int]] = field(default_factory=set)  # (start, goal) of R2R-family paths
    _obj2vps: dict[int, list[int]] | None = None

    def __post_init__(self) -> None:
        self.describer = Describer(self.house, self.graph, self.camera)

    def rng(self, task: str, split: str, stream: int = 0) -> np.random.Generator:
        code = get_task(task).world_code  # the task's random stream (samenav.tasks)
        return np.random.default_rng([self.seed, self.house.index, code, SPLIT_CODES[split], stream])

    @property
    def obj2vps(self) -> dict[int, list[int]]:
        """Object id -> viewpoints whose BBoxes entry shows it (within 3 m, in some view): REVERIE's goal set."""
        if self._obj2vps is None:
            out: dict[int, list[int]] = {}
            for v in range(self.house.num_viewpoints):
                for oid in self.camera.bbox_entries(v):
                    out.setdefault(int(oid), []).append(v)
            self._obj2vps = out
        return self._obj2vps

    def obj(self, oid: int) -> ObjectInstance:
        return self.house.objects[oid - 1]

    def vp(self, v: int) -> str:
        return self.house.vp_ids[v]

    def vps(self, path: list[int]) -> list[str]:
        return [self.house.vp_ids[v] for v in path]

    def encode(self, text: str) -> list[int]:
        return self.encoder.encode(text, self.max_tokens)

    def distance(self, path: list[int]) -> float:
        return round(self.graph.length(path), 4)


def random_heading(rng: np.random.Generator) -> float:
    return round(float(rng.uniform(0, 2 * math.pi)), 4)


def quota(total: int, n: int, i: int) -> int:
    """Share of house ``i`` among ``n`` houses when ``total`` items are spread evenly."""
    return total // n + (1 if i < total % n else 0)
