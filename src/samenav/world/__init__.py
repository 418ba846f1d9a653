"""The procedural world: houses written in the real MP3D / DUET on-disk formats, for all seven tasks.

Why language is necessary here: every house is new in its layout, room placement, object colours and camera
style, so no fixed action sequence works across houses, and the start heading is random. What stays the same in
all houses is the *vocabulary*: one seeded visual embedding per room type, object category, colour, material and
size (``camera.VisualVocabulary``) and the same words for them in the text (``catalog``). The camera makes each of
the 36 views the sum of the room it looks into, the unoccluded objects near that direction (weighted by size and
closeness, with their attributes) and doors with the room beyond; the instruction generators name exactly those
things and the real turns of the path (``language.describe``). An R2R path is one of hundreds of 4-6 edge
shortest paths from its start, and only the words "turn left ... enter the kitchen ... stop by the red chair" pick
it out; REVERIE / SOON targets are chosen so colour + category + room + floor single them out among same-category
distractors elsewhere; CVDN gives only a category, so the oracle's answers carry the route; ObjectNav gives the
category and must be solved by looking. A policy blind to the text can learn only the priors (go toward doors,
stop in rooms), and a random walk almost never ends within 3 m of a goal chosen 4+ edges away.

Entry points: ``generate(preset, out, seed)``, ``python -m samenav.world preset=tiny|small|paper out=DIR seed=N``,
``python -m samenav.world.stats DIR`` and ``python -m samenav.world.plot DIR scan=... instr_id=... out=x.png``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["generate"]


def generate(preset: Any, out: str | Path, seed: int = 0, overrides: Mapping[str, Any] | None = None,
             layout: Any = None) -> Path:  # fmt: skip
    """Write the world ``preset`` under ``out`` and return the data root (see ``samenav.world.build.generate``)."""
    from samenav.world.build import generate as _generate

    return _generate(preset, out, seed=seed, overrides=overrides, layout=layout)
