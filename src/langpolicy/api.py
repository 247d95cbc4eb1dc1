"""The public Python API, re-exported flat from `langpolicy`: load the shipped models, make a
scene or an env from a seed, ground a sentence, run an episode from sentences (judged
against them), evaluate a policy. The runner's rules (step limits, target ids, random
streams) stay inside.

>>> import langpolicy
>>> langpolicy.SHIPPED_POLICY.name
'policy.safetensors'
"""

from __future__ import annotations

import weakref
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from langpolicy.constants import TEST_SEED_START
from langpolicy.errors import InvalidInputError, unknown
from langpolicy.shipped import SHIPPED_POLICY

if TYPE_CHECKING:
    from langpolicy.evaluate.runner import EpisodeOutcome, Perception, RunnerConfig
    from langpolicy.grounding.resolve import Grounding
    from langpolicy.policy.base import PolicyModule
    from langpolicy.sim.env import TabletopEnv
    from langpolicy.sim.scene import Scene

PerceptionName = Literal["detector", "oracle"]
SUBTASKS: tuple[str, ...] = ("pick", "pour")

_STEP_LIMITS: weakref.WeakKeyDictionary[Any, tuple[int, int]] = weakref.WeakKeyDictionary()
"""Loaded policy -> its (pick, pour) step limits, read from its checkpoint at load time."""


def load_policy(path: str | Path | None = None) -> PolicyModule:
    """The policy at `path`, the shipped one (`SHIPPED_POLICY`) when None. A detector or
    grounder file is refused with a message naming what it is.

    >>> policy = load_policy()  # doctest: +SKIP
    """
    from langpolicy.evaluate.runner import step_limits
    from langpolicy.policy.checkpoint import extra_info
    from langpolicy.policy.checkpoint import load_policy as load

    p = Path(path) if path is not None else SHIPPED_POLICY
    policy = load(p)
    extra = extra_info(p)
    _STEP_LIMITS[policy] = step_limits(extra)
    return policy


def make_scene(seed: int) -> Scene:
    """The scene of `seed`: which cups and bowls stand where, and its task (the same seed
    gives the same scene on every machine). Seeds >= 1,000,000 are the test scenes.

    >>> scene = make_scene(1000001)
    >>> scene.seed, len(scene.objects) >= 2
    (1000001, True)
    """
    from langpolicy.sim.scene import sample_scene

    return sample_scene(seed)


def make_env(seed: int | None = None, *, illumination: bool = False) -> TabletopEnv:
    """The benchmark's gymnasium env, reset to `seed`'s scene (not reset when None);
    `illumination` draws the lights from the held-out range.

    >>> env = make_env(1000001)
    >>> env.ground_truth()[0]["id"] in {o.id for o in make_scene(1000001).objects}
    True
    >>> env.close()
    """
    from langpolicy.sim.env import EnvConfig, TabletopEnv
    from langpolicy.sim.scene import sample_scene

    env = TabletopEnv(EnvConfig(lighting="heldout" if illumination else None))
    if seed is not None:
        env.reset(options={"scene": sample_scene(seed)})
    return env


def make_perception(
    name: PerceptionName = "detector", *, seed: int = 0, detector: str | Path | None = None
) -> Perception:
    """What the policy sees: "detector" (the shipped one unless `detector` is a path) or
    "oracle" (the simulator's ground truth). `make_perception(...).candidates(env)` gives the
    candidate slots of the env's current camera image; `seed` orders the oracle's slots."""
    from langpolicy.evaluate.perception import make_perception as make
    from langpolicy.evaluate.runner import STREAM_EVAL_ORDER
    from langpolicy.sim.seeds import stream

    return make(name, stream(seed, STREAM_EVAL_ORDER), detector)


def ground(
    sentence: str,
    seed: int,
    *,
    subtask: Literal["pick", "pour"] = "pick",
    perception: PerceptionName = "detector",
) -> Grounding:
    """Which object of `seed`'s scene `sentence` names, as the camera first sees it: a
    Grounding with `.ok`, `.status` ("ok", "no_match", "ambiguous"), `.target` (an object
    id), `.matches` and a `.message` for a person. No physics step is taken.

    >>> g = ground("pick up the blue cup", seed=1000001)  # doctest: +SKIP
    >>> g.ok, g.target  # doctest: +SKIP
    (True, 'cup-blue')
    """
    from langpolicy.evaluate.sentences import ground_episode

    if subtask not in SUBTASKS:
        raise unknown("subtask", subtask, SUBTASKS)
    if not sentence.strip():
        raise InvalidInputError("the sentence is empty; say which object you mean")
    env = make_env(seed)
    try:
        seen_by = make_perception(perception, seed=seed)
        return ground_episode(env, seen_by, {subtask: sentence})[subtask]
    finally:
        env.close()


def run_episode(
    pick: str,
    pour: str | None = None,
    *,
    seed: int,
    policy: PolicyModule | str | Path | None = None,
    perception: PerceptionName = "detector",
    force: bool = False,
) -> EpisodeOutcome:
    """The robot in `seed`'s scene told `pick`, then `pour` (the generator's pour sentence
    for the scene when None), judged against what the sentences name: `.pick_success`,
    `.pour_success`, `.seq_success`, `.status` ("ok", "timeout", "blowup", "refused"),
    `.grounding`, `.to_json()`. A sentence that fits no object or several is refused before
    the robot moves (status "refused") unless `force`. `policy`: a loaded policy, a
    checkpoint path, or None for the shipped one.

    >>> episode = run_episode("pick up the blue cup", seed=1000001)  # doctest: +SKIP
    >>> episode.pick_success  # doctest: +SKIP
    True
    """
    from langpolicy.evaluate.runner import run_episode as run

    model = policy if policy is not None and not isinstance(policy, str | Path) else None
    model = model or load_policy(policy)  # type: ignore[arg-type]
    return run(
        model,
        make_scene(seed),
        make_perception(perception, seed=seed),
        pick_text=pick,
        pour_text=pour,
        cfg=_runner_config(model),
        force=force,
        judge="sentence",
    )


def evaluate(
    model: str | Path | None = None,
    *,
    episodes: int = 100,
    seed: int = TEST_SEED_START,
    out: str | Path | None = None,
    workers: int = 2,
    perception: PerceptionName = "detector",
    progress: bool = False,
) -> dict[str, Any]:
    """The benchmark's metrics (the paper's, with 95% CIs) of the policy checkpoint
    `model` (None: the shipped one) over `episodes` test scenes from `seed`, as
    `langpolicy evaluate` writes them to metrics.json; with `out`, that directory gets
    metrics.json and episodes.jsonl and a rerun resumes.

    >>> metrics = evaluate(episodes=4, workers=1)  # doctest: +SKIP
    >>> sorted(metrics["seq"])  # doctest: +SKIP
    ['ci95', 'n', 'rate']
    """
    from langpolicy.evaluate.evaluate import evaluate_seeds

    result = evaluate_seeds(
        Path(model) if model is not None else SHIPPED_POLICY,
        seed,
        episodes,
        workers=workers,
        perception=perception,
        out=out,
        progress=progress,
    )
    metrics: dict[str, Any] = result["metrics"]
    return metrics


def _runner_config(policy: PolicyModule) -> RunnerConfig:
    from langpolicy.evaluate.runner import RunnerConfig

    limits = _STEP_LIMITS.get(policy)
    if limits is None:
        return RunnerConfig()
    return RunnerConfig(max_pick_steps=limits[0], max_pour_steps=limits[1])
