"""RxR guide records: long, deliberately non-shortest paths (start -> waypoint -> goal, no revisits).

Languages: en-US / en-IN (kept by the RxR-EN reader) and a fraction of hi-IN guides (filtered out by it).
``timed_instruction`` gives each word a start/end time as a speaking annotator would (0.35-0.45 s a word).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from samenav.world.episodes.common import HouseContext, random_heading
from samenav.world.language.long import hindi_instruction, rxr_instruction

RXR_EDGES = (7, 14)


def sample_detour(ctx: HouseContext, rng: np.random.Generator, tries: int = 300) -> list[int] | None:
    g = ctx.graph
    n = ctx.house.num_viewpoints
    for _ in range(tries):
        s, w = (int(x) for x in rng.integers(n, size=2))
        if g.hops[s, w] < 3:
            continue
        first = g.path(s, w)
        goals = np.flatnonzero((g.hops[w] >= 3) & (g.hops[w] <= RXR_EDGES[1] - len(first) + 1))
        if len(goals) == 0:
            continue
        t = int(goals[int(rng.integers(len(goals)))])
        path = first + g.path(w, t)[1:]
        if len(set(path)) != len(path) or not RXR_EDGES[0] <= len(path) - 1 <= RXR_EDGES[1]:
            continue
        if len(path) - 1 <= g.hops[s, t] + 1:  # must really differ from the shortest path
            continue
        return path
    return None


def _timed(text: str, rng: np.random.Generator) -> list[dict[str, Any]]:
    words = text.split()
    start = round(float(rng.uniform(0.5, 1.5)), 2)
    durations = np.round(rng.uniform(0.35, 0.45, size=len(words)), 2).tolist()
    out = []
    t = start
    for word, dt in zip(words, durations):
        out.append({"word": word, "start_time": t, "end_time": round(t + dt, 2)})
        t = round(t + dt + 0.05, 2)
    return out


def rxr_records(ctx: HouseContext, count: int, split: str, next_id: int, hindi_fraction: float) -> list[dict[str, Any]]:
    rng = ctx.rng("rxr_en", split)
    out = []
    for _ in range(count):
        path = sample_detour(ctx, rng)
        if path is None:
            break
        heading = random_heading(rng)
        r = rng.random()
        if r < hindi_fraction:
            language, text = "hi-IN", hindi_instruction(ctx.describer, path, heading, rng)
        else:
            language = "en-US" if rng.random() < 0.6 else "en-IN"
            text = rxr_instruction(ctx.describer, path, heading, rng)
        iid = next_id + len(out)
        out.append({
            "instruction_id": iid, "annotator_id": int(rng.integers(1, 200)), "language": language,
            "path_id": iid, "scan": ctx.house.scan, "path": ctx.vps(path), "heading": heading,
            "instruction": text, "timed_instruction": _timed(text, rng),
            "edit_distance": round(float(rng.uniform(0.0, 0.3)), 3),
        })  # fmt: skip
    return out
