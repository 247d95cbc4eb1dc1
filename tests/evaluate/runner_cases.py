"""What the runner's tests share: the seed, the sentences and the fake grounder, and `_run`,
one episode with fakes (tests/evaluate/fakes.py). The `scene` fixture is in conftest.py."""

from __future__ import annotations

from typing import Any

import langpolicy.evaluate.runner as runner
from evaluate.fakes import FakeEnv, FakeGrounder, FakePerception, FakePolicy, belief
from langpolicy.evaluate.runner import RunnerConfig, run_episode
from langpolicy.sim.scene import Scene

SEED = 1_000_006  # cup-red, cup-blue, bowl-small-square-yellow; task: cup-red, yellow, "some"
PICK_TEXT, POUR_TEXT = "fetch the azure mug", "tip every bit into the lemon basin"  # user words
GROUNDER = FakeGrounder(
    {
        PICK_TEXT: belief(PICK_TEXT, kind="cup", color="blue"),
        POUR_TEXT: belief(POUR_TEXT, kind="bowl", color="yellow", quantity="all"),
        "grab the green cup": belief("grab the green cup", kind="cup", color="green"),
        "grab the cup": belief("grab the cup", kind="cup"),
        "grab the red cup": belief("grab the red cup", kind="cup", color="red"),
    }
)


def _run(
    scene: Scene,
    policy: FakePolicy,
    env: FakeEnv,
    pick: int = 8,
    pour: int = 8,
    grounding: str = "off",
    perception: FakePerception | None = None,
    **kw: Any,
) -> runner.EpisodeOutcome:
    cfg = RunnerConfig(max_pick_steps=pick, max_pour_steps=pour, grounding=grounding)  # type: ignore[arg-type]
    kw.setdefault("grounder", GROUNDER)
    perception = perception or FakePerception()
    return run_episode(policy, scene, perception, cfg=cfg, env=env, **kw)  # type: ignore[arg-type]
