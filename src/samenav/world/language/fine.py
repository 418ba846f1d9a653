"""Fine-grained R2R-style instructions (~30 words): every turn of the path and a landmark or room per leg.

Also used, with a plainer style, for ScaleVLN-style augmentation (a speaker model's output is similar text).
"""

from __future__ import annotations

import numpy as np

from samenav.world.language import phrases
from samenav.world.language.describe import Describer


def leg_clauses(desc: Describer, path: list[int], heading: float, rng: np.random.Generator,
                landmark_prob: float = 0.7) -> list[str]:  # fmt: skip
    """One clause per leg: [turn and] movement [landmark]."""
    clauses = []
    for leg in desc.legs(path, heading, rng):
        move = phrases.movement(leg, rng)
        mark = phrases.landmark(leg, rng) if rng.random() < landmark_prob else None
        body = move if mark is None else f"{move} {mark}"
        turn = phrases.turn_phrase(leg.turn, rng)
        clauses.append(body if turn is None else f"{turn} and {body}")
    return clauses


def stop_clause(desc: Describer, path: list[int], rng: np.random.Generator) -> str:
    goal = path[-1]
    heading = desc.edge_heading(path[-2], goal) if len(path) > 1 else None
    cands = desc.salient(goal, heading, max_dist=2.4)
    return phrases.stop_phrase(cands[0] if cands else None, desc.house.room_of(goal), rng)


def r2r_instruction(desc: Describer, path: list[int], heading: float, rng: np.random.Generator) -> str:
    """Human-like R2R text: clauses joined into two to four sentences, ending with where to stop."""
    clauses = leg_clauses(desc, path, heading, rng)
    sentences: list[str] = []
    k = 0
    while k < len(clauses):
        if k + 1 < len(clauses) and rng.random() < 0.45:
            sentences.append(f"{clauses[k]}, then {clauses[k + 1]}")
            k += 2
        else:
            sentences.append(clauses[k])
            k += 1
    sentences.append(stop_clause(desc, path, rng))
    return phrases.join_sentences(sentences)


def speaker_instruction(desc: Describer, path: list[int], heading: float, rng: np.random.Generator) -> str:
    """Augmentation text: the same facts in a flatter, speaker-model style (fewer landmarks)."""
    clauses = leg_clauses(desc, path, heading, rng, landmark_prob=0.4)
    return phrases.join_sentences([", ".join(clauses), stop_clause(desc, path, rng)])
