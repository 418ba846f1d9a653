"""CVDN/NDH-style dialogs: a navigator asks, an oracle who sees the next steps of the shortest path answers.

The goal is given only as a category ("The goal room contains a plant."), so the answers are what tells the agent
where to go; each answer describes the oracle's planner path with the fine-grained leg clauses.
"""

from __future__ import annotations

import numpy as np

from samenav.world.language import phrases
from samenav.world.language.describe import Describer
from samenav.world.language.fine import leg_clauses

_OPEN_QUESTIONS = ("Which way should I go?", "Where should I go now?", "Where to next?", "Which direction now?",
                   "I am lost, where do I go?", "What should I do next?")  # fmt: skip


def question(desc: Describer, here: int, heading: float, target: str, rng: np.random.Generator) -> str:
    room = desc.house.room_of(here)
    r = rng.random()
    if r < 0.25:
        return f"Is the {target} in this {room.name}?"
    if r < 0.45:
        seen = desc.salient(here, heading, max_dist=4.0)
        if seen:
            return f"I see {phrases.obj_ref(seen[0].obj, rng)}. Where should I go?"
    if r < 0.6:
        return f"Should I go {phrases.pick(rng, ('left', 'right', 'straight'))}?"
    return phrases.pick(rng, _OPEN_QUESTIONS)


def answer(desc: Describer, planner: list[int], heading: float, target: str, goal_room: str, reached: bool,
           rng: np.random.Generator) -> str:  # fmt: skip
    """Directions along ``planner`` (the next <= 5 steps); at the end, where the target is."""
    if len(planner) < 2:
        return phrases.sentence(f"You are in the right room, the {target} is here")
    clauses = leg_clauses(desc, planner, heading, rng, landmark_prob=0.5)
    text = ", then ".join(clauses)
    if reached:
        text += f". The {target} is in the {goal_room}"
    elif rng.random() < 0.4:
        text += ". Then ask me again"
    return phrases.sentence(text)
