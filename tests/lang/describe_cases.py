"""Scenes and draws of descriptions shared by the description tests."""

from __future__ import annotations

from functools import cache

import numpy as np

from langpolicy.lang.describe import Description, describe_pick, describe_pour, pick_fills
from langpolicy.lang.templates import PICK_TEMPLATES, render_all
from langpolicy.sim.objects import OBJECT_CLASSES, ObjectClass, object_class


def objs(*ids: str) -> list[ObjectClass]:
    return [object_class(i) for i in ids]


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def random_scenes(seed: int, n: int) -> list[list[ObjectClass]]:
    g = rng(seed)
    return [
        [OBJECT_CLASSES[int(i)] for i in g.choice(len(OBJECT_CLASSES), g.integers(2, 8), False)]
        for _ in range(n)
    ]


def draws(seed: int, n: int, heldout: bool) -> list[Description]:
    """Pick and pour descriptions over `n` random scenes."""
    g = rng(seed)
    out: list[Description] = []
    for scene in random_scenes(seed + 1, n):
        cups = [o.id for o in scene if o.kind == "cup"]
        bowls = [o.id for o in scene if o.kind == "bowl"]
        if cups:
            out.append(describe_pick(scene, cups[int(g.integers(len(cups)))], g, heldout))
        if bowls:
            q = "some" if g.random() < 0.5 else "all"
            out.append(describe_pour(scene, bowls[int(g.integers(len(bowls)))], q, g, heldout))  # type: ignore[arg-type]
    return out


@cache
def pick_owner() -> dict[str, str]:
    """Every reachable pick sentence -> the text of the template that renders it."""
    fills = pick_fills()
    return {s: t.text for t in PICK_TEMPLATES for s in render_all(t, fills)}


def all_pick_sentences() -> set[str]:
    return set(pick_owner())
