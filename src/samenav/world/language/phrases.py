"""Phrase banks shared by the generators: turns, movements through rooms and doors, landmarks, stops.

Every phrase names rooms and objects with the catalog's words (the same words the camera's vocabulary embeds),
and every turn word comes from the geometry (``geometry.turn_word``); the banks only vary the surface form.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from samenav.world.camera import SeenObject
from samenav.world.house import ObjectInstance, Room
from samenav.world.language.describe import Leg

TURNS: dict[str, tuple[str, ...]] = {
    "left": ("turn left", "take a left", "make a left turn", "turn to your left"),
    "right": ("turn right", "take a right", "make a right turn", "turn to your right"),
    "slight_left": ("bear left", "veer slightly left", "go slightly left"),
    "slight_right": ("bear right", "veer slightly right", "go slightly right"),
    "around": ("turn around", "turn around", "face the other way"),
}
STOPS = ("stop next to", "stop in front of", "wait by", "stop near", "wait next to", "stop beside")


def pick(rng: np.random.Generator, options: Sequence[str]) -> str:
    return options[int(rng.integers(len(options)))]


def the(room: Room) -> str:
    return f"the {room.name}"


def obj_ref(obj: ObjectInstance, rng: np.random.Generator, colour_prob: float = 0.85) -> str:
    """``the red chair`` (usually with the colour, the attribute the camera shows most strongly)."""
    return "the " + obj.phrase(colour=bool(rng.random() < colour_prob))


def turn_phrase(turn: str, rng: np.random.Generator) -> str | None:
    return None if turn == "straight" else pick(rng, TURNS[turn])


def movement(leg: Leg, rng: np.random.Generator) -> str:
    """How the leg moves: stairs, leaving a room, entering one, or crossing the current one."""
    if leg.stairs == "up":
        return pick(rng, ("go up the stairs", "walk up the stairs", "climb the stairs", "head upstairs"))
    if leg.stairs == "down":
        return pick(rng, ("go down the stairs", "walk down the stairs", "head downstairs"))
    a, b = leg.start_room, leg.end_room
    if a.rid != b.rid:
        if b.rtype == "hallway":
            return pick(rng, (f"exit {the(a)} into the hallway", "walk out into the hallway", "step into the hallway",
                              f"leave {the(a)} and enter the hallway"))  # fmt: skip
        if b.rtype == "stairs":
            return pick(rng, ("walk to the staircase", "go to the stairs", "walk toward the staircase"))
        return pick(rng, (f"enter {the(b)}", f"walk into {the(b)}", f"go through the doorway into {the(b)}",
                          f"go into {the(b)}"))  # fmt: skip
    steps = len(leg.vps) - 1
    if a.rtype == "hallway":
        return pick(rng, ("walk down the hallway", "continue along the hallway", "walk along the hallway"))
    if steps <= 1:
        return pick(rng, ("walk forward", "take a step forward", "go forward", "move ahead"))
    return pick(rng, ("walk straight ahead", f"walk across {the(a)}", "continue straight", "keep walking forward"))


def landmark(leg: Leg, rng: np.random.Generator) -> str | None:
    if leg.landmark is None:
        return None
    ref = obj_ref(leg.landmark.obj, rng)
    side = leg.landmark_side
    if side == "ahead":
        return pick(rng, (f"toward {ref}", f"up to {ref}", f"to {ref}"))
    if side == "behind":
        return pick(rng, (f"past {ref}", f"passing {ref}"))
    return pick(rng, (f"with {ref} on your {side}", f"keeping {ref} on your {side}", f"past {ref} on your {side}"))


def stop_phrase(goal: SeenObject | None, room: Room, rng: np.random.Generator) -> str:
    if goal is None:
        return pick(rng, (f"stop in {the(room)}", f"wait in {the(room)}", f"stop once you are in {the(room)}"))
    ref = obj_ref(goal.obj, rng, colour_prob=0.9)
    if rng.random() < 0.2:
        return f"{pick(rng, STOPS)} {ref} in {the(room)}"
    return f"{pick(rng, STOPS)} {ref}"


def sentence(text: str) -> str:
    text = text.strip()
    return text[:1].upper() + text[1:] + ("" if text.endswith(".") else ".")


def join_sentences(parts: Sequence[str]) -> str:
    return " ".join(sentence(p) for p in parts if p)
