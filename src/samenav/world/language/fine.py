"""Fine-grained R2R-style instructions (~30 words): every turn of the path and a landmark or room per leg.

Also used, with a plainer style, for ScaleVLN-style augmentation (a speaker model's output is similar text).
"""

from __future__ import annotations

import numpy as np

from samenav.world.camera import SeenObject
from samenav.world.language import phrases
from samenav.world.language.describe import Describer, Leg


def spoken(legs: list[Leg], named_goal: bool) -> list[int]:
    """Which legs an annotator would describe.

    In the start room only the first leg (its turn says which way to go) before the leg that leaves the room; in the
    goal room nothing after the last door when the stop clause names an object there ("stop by the blue vase").
    """
    doors = [k for k, leg in enumerate(legs) if leg.through_door or leg.stairs]
    keep = list(range(len(legs)))
    if doors:
        keep = [k for k in keep if k == 0 or k >= doors[0]]
        if named_goal:
            keep = [k for k in keep if k <= doors[-1]]
    return keep


def leg_clauses(desc: Describer, path: list[int], heading: float, rng: np.random.Generator,
                landmark_prob: float = 0.7, max_landmarks: int = 2, named_goal: bool = False) -> list[str]:  # fmt: skip
    """One clause per spoken leg: [turn and] movement [landmark]; at most ``max_landmarks`` landmarks."""
    clauses = []
    marks = 0
    legs = desc.legs(path, heading, rng)
    keep = set(spoken(legs, named_goal))
    for k, leg in enumerate(legs):
        if k not in keep:
            continue
        nxt = legs[k + 1] if k + 1 < len(legs) else None
        if (
            leg.turn == "straight"
            and not leg.stairs
            and not leg.through_door
            and nxt is not None
            and nxt.turn == "straight"
            and nxt.through_door
        ):
            continue  # "walk forward, then go into the kitchen" says no more than "go into the kitchen"
        move = phrases.movement(leg, rng)
        mark = phrases.landmark(leg, rng) if marks < max_landmarks and rng.random() < landmark_prob else None
        marks += mark is not None
        body = move if mark is None else f"{move} {mark}"
        turn = phrases.turn_phrase(leg.turn, rng)
        clauses.append(body if turn is None else f"{turn} and {body}")
    return clauses


def goal_object(desc: Describer, path: list[int]) -> SeenObject | None:
    """The object a stop clause names: the most salient one within 2.4 m of the goal, if any."""
    goal = path[-1]
    heading = desc.edge_heading(path[-2], goal) if len(path) > 1 else None
    cands = desc.salient(goal, heading, max_dist=2.4)
    return cands[0] if cands else None


def stop_clause(desc: Describer, path: list[int], rng: np.random.Generator) -> str:
    return phrases.stop_phrase(goal_object(desc, path), desc.house.room_of(path[-1]), rng)


def r2r_instruction(desc: Describer, path: list[int], heading: float, rng: np.random.Generator) -> str:
    """Human-like R2R text: clauses joined into two to four sentences, ending with where to stop."""
    clauses = leg_clauses(desc, path, heading, rng, landmark_prob=0.55, named_goal=goal_object(desc, path) is not None)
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
    clauses = leg_clauses(desc, path, heading, rng, landmark_prob=0.4, named_goal=goal_object(desc, path) is not None)
    return phrases.join_sentences([", ".join(clauses), stop_clause(desc, path, rng)])
