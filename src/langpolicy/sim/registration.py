"""The gymnasium ids of the benchmark, registered without importing torch or perception.

    import gymnasium as gym
    env = gym.make("langpolicy.sim.registration:langpolicy/PickPour-v0")

Gymnasium 1.x reads no plugin entry points: ``gym.make("module:id")`` imports `module`
first, and importing this module registers the ids (as does `register_envs()`). The ids:

* ``langpolicy/PickPour-v0``: the sequential task, pick the cup the first sentence names,
  then pour from it into the bowl the second names;
* ``langpolicy/Pick-v0``: the pick sub-task alone, ending when the cup is held.

The envs live in `langpolicy.data.task_env` (they read the scene's sentences from the
language stream the dataset uses, a floor above `sim`).
"""

from __future__ import annotations

from typing import Final

from gymnasium.envs.registration import register, registry

from langpolicy.constants import (
    MAX_PICK_STEPS,
    MAX_POUR_STEPS,
    PICK_JUDGE_STEPS,
    POUR_SETTLE_STEPS,
)

NAMESPACE: Final[str] = "langpolicy"
PICK_POUR_ID: Final[str] = "langpolicy/PickPour-v0"
PICK_ID: Final[str] = "langpolicy/Pick-v0"
ENTRY_POINT: Final[str] = "langpolicy.data.task_env:PickPourEnv"
PICK_MAX_STEPS: Final[int] = MAX_PICK_STEPS + PICK_JUDGE_STEPS
"""Control steps (20 Hz) before a Pick-v0 episode is truncated (270): the evaluation's pick
limit plus the 1 s the cup must be held to count."""
PICK_POUR_MAX_STEPS: Final[int] = PICK_MAX_STEPS + MAX_POUR_STEPS + POUR_SETTLE_STEPS
"""...and a PickPour-v0 episode (600): the evaluation's pick and pour limits plus the 1 s hold
and the 0.5 s the particles get to land."""
MAX_STEPS: Final[dict[str, int]] = {"pickpour": PICK_POUR_MAX_STEPS, "pick": PICK_MAX_STEPS}
"""Per task of PickPourEnv, its step limit."""
ENV_IDS: Final[dict[str, str]] = {PICK_POUR_ID: "pickpour", PICK_ID: "pick"}
"""Each registered id and the task it runs."""


def register_envs() -> None:
    """Register every id (once; a second call changes nothing)."""
    for env_id, task in ENV_IDS.items():
        if env_id in registry:
            continue
        # the env truncates at its own limit: no TimeLimit wrapper, one place for the rule
        register(
            id=env_id,
            entry_point=ENTRY_POINT,
            kwargs={"task": task},
            max_episode_steps=None,
            disable_env_checker=False,
        )


register_envs()
