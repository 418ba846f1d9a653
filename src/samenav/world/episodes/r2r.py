"""R2R (fine-grained, shortest paths of 4-6 edges, ~10 m, three instructions each), its continuous twin R2R-CE,
and ScaleVLN-style augmentation (more paths in the training houses, one speaker-style instruction each).

R2R-CE follows VLN-CE's ``R2R_VLNCE_v1-3`` schema: Habitat coordinates (y up; MP3D (x, y, z) -> (x, z, -y)),
positions on the floor (camera position minus camera height), ``start_rotation`` an (x, y, z, w) quaternion
about the up axis with heading 0 = facing MP3D +y = Habitat -z, ``instruction_tokens`` indexing the file's own
``instruction_vocab`` word list as in VLN-CE (readers re-tokenise the text with BERT).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from samenav.sim.coords import habitat_rotation
from samenav.world.episodes.common import HouseContext, random_heading
from samenav.world.language.fine import r2r_instruction, speaker_instruction

R2R_EDGES = (4, 6)
R2R_DIST = (7.0, 14.0)


def sample_shortest_path(ctx: HouseContext, rng: np.random.Generator, edges: tuple[int, int] = R2R_EDGES,
                         dist: tuple[float, float] = R2R_DIST, tries: int = 200) -> list[int] | None:  # fmt: skip
    """A fresh (start, goal) pair whose shortest path has ``edges`` edges and ``dist`` metres."""
    g = ctx.graph
    n = ctx.house.num_viewpoints
    for _ in range(tries):
        s = int(rng.integers(n))
        ok = (g.hops[s] >= edges[0]) & (g.hops[s] <= edges[1]) & (g.dist[s] >= dist[0]) & (g.dist[s] <= dist[1])
        goals = np.flatnonzero(ok)
        if len(goals) == 0:
            continue
        t = int(goals[int(rng.integers(len(goals)))])
        if (s, t) in ctx.used_pairs:
            continue
        ctx.used_pairs.add((s, t))
        return g.path(s, t)
    return None


def r2r_records(ctx: HouseContext, count: int, split: str, next_id: int, per_path: int) -> list[dict[str, Any]]:
    rng = ctx.rng("r2r", split)
    out = []
    for _ in range(count):
        path = sample_shortest_path(ctx, rng)
        if path is None:
            break
        heading = random_heading(rng)
        texts = [r2r_instruction(ctx.describer, path, heading, rng) for _ in range(per_path)]
        out.append({
            "distance": ctx.distance(path), "scan": ctx.house.scan, "path_id": next_id + len(out),
            "path": ctx.vps(path), "heading": heading, "instructions": texts,
            "instr_encodings": [ctx.encode(t) for t in texts],
        })  # fmt: skip
    return out


def scalevln_records(ctx: HouseContext, count: int, next_id: int) -> list[dict[str, Any]]:
    rng = ctx.rng("scalevln", "train")
    out = []
    for _ in range(count):
        path = sample_shortest_path(ctx, rng, edges=(3, 7), dist=(5.0, 16.0))
        if path is None:
            break
        heading = random_heading(rng)
        text = speaker_instruction(ctx.describer, path, heading, rng)
        pid = next_id + len(out)
        out.append({"instr_id": f"{pid}_0", "scan": ctx.house.scan, "path": ctx.vps(path), "heading": heading,
                    "instruction": text, "instr_encoding": ctx.encode(text)})  # fmt: skip
    return out


def habitat_position(ctx: HouseContext, vp: str) -> list[float]:
    """MP3D camera position -> Habitat floor position (x, z_up, -y)."""
    v = ctx.house.vp_ids.index(vp)
    x, y, z = (float(c) for c in ctx.house.pos[v])
    floor = z - float(ctx.house.height[v])
    return [round(x, 4), round(floor, 4), round(-y, 4)]


def r2r_ce_episodes(ctx: HouseContext, r2r: list[dict[str, Any]], next_id: int) -> list[dict[str, Any]]:
    """One VLN-CE episode per R2R instruction of this house (``trajectory_id`` = R2R ``path_id``)."""
    out = []
    for item in r2r:
        ref = [habitat_position(ctx, vp) for vp in item["path"]]
        for text in item["instructions"]:
            out.append({
                "episode_id": next_id + len(out), "trajectory_id": item["path_id"],
                "scene_id": f"mp3d/{item['scan']}/{item['scan']}.glb",
                "start_position": ref[0], "start_rotation": habitat_rotation(item["heading"]),
                "info": {"geodesic_distance": item["distance"]},
                "goals": [{"position": ref[-1], "radius": 3.0}],
                "instruction": {"instruction_text": text, "instruction_tokens": []},
                "reference_path": ref,
            })  # fmt: skip
    return out
