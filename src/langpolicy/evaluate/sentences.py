"""Grounding an episode's sentences: what perception sees in the first camera image, and
the grounder's answer for each sentence (no physics step)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from langpolicy.grounding.parser import Grounder, load_grounder
from langpolicy.grounding.resolve import Grounding, Seen, ground, seen_from_slots
from langpolicy.sim.env import TabletopEnv

if TYPE_CHECKING:
    from langpolicy.evaluate.runner import Perception


def perceive(env: TabletopEnv, perception: Perception) -> list[Seen]:
    """The objects perception reports in the current camera image (no physics step)."""
    slots = perception.candidates(env, env.render(), "")
    return seen_from_slots(slots.ids, slots.features, slots.mask)


def ground_texts(
    seen: Sequence[Seen], texts: Mapping[str, str], grounder: Grounder | None = None
) -> dict[str, Grounding]:
    """Ground the "pick" and "pour" sentences of `texts` against the seen objects."""
    grounder = grounder or load_grounder()
    names = [k for k in ("pick", "pour") if texts.get(k)]
    beliefs = grounder.parse_batch([texts[k] for k in names])
    return {k: ground(b, k, seen) for k, b in zip(names, beliefs, strict=True)}


def ground_episode(
    env: TabletopEnv,
    perception: Perception,
    texts: Mapping[str, str],
    grounder: Grounder | None = None,
) -> dict[str, Grounding]:
    """Ground the pick and pour sentences against the scene as the camera first sees it,
    with the perception that runs the episode; `env` must be reset. Steps no physics."""
    return ground_texts(perceive(env, perception), texts, grounder)
