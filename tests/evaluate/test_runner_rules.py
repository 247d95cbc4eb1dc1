"""The runner's rules (evaluate/runner.py), decided with fakes (tests/evaluate/fakes.py) in
milliseconds: a sub-task ends on the step the policy says done or at its step limit (a
time-out fails whatever the physics says), the pick is judged 20 steps after it ends and the
pour 10 steps after, a blow-up ends the episode (grounding and judging by the sentences:
test_runner_grounding.py). Expected step counts are hand-added from the rule (pick + 20 +
pour + 10)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import langpolicy.evaluate.runner as runner
from evaluate.fakes import FakeEnv, FakePerception, FakePolicy
from evaluate.runner_cases import GROUNDER, PICK_TEXT, POUR_TEXT, SEED, _run
from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.runner import RunnerConfig, generated_texts, run_episode, step_limits
from langpolicy.sim.env import ACTION_HIGH, ACTION_LOW
from langpolicy.sim.scene import Scene, sample_scene


def test_each_subtask_ends_on_the_step_the_policy_says_done(scene: Scene) -> None:
    env = FakeEnv(pick_from=1, pour_from=1)
    policy = FakePolicy({"pick": 5, "pour": 3})
    perception = FakePerception()
    out = _run(scene, policy, env, perception=perception)
    assert out.seed == SEED and perception.images == [(320, 569, 3)] * 2  # each start's image
    assert (out.pick.steps, out.pour.steps if out.pour else None) == (5, 3)
    assert not out.pick.timed_out and out.pour is not None and not out.pour.timed_out
    assert out.status == "ok" and out.pick_success and out.pour_success and out.seq_success
    assert env.steps == 5 + 20 + 3 + 10 and len(policy.acts) == 8
    assert [s for s, _ in policy.resets] == list(generated_texts(scene))  # the seed's own
    assert len(out.pick.states) == 6 and len(out.pick.tools) == 5 and out.mode == "cl"


@pytest.mark.parametrize(
    ("done_at", "steps", "timed_out"), [(7, 7, False), (8, 8, False), (9, 8, True), (None, 8, True)]
)
def test_the_pick_step_limit_on_both_sides(
    scene: Scene, done_at: int | None, steps: int, timed_out: bool
) -> None:
    env = FakeEnv(pick_from=1, pour_from=1)  # the physics says success throughout
    out = _run(scene, FakePolicy({"pick": done_at, "pour": 2}), env, pick=8)
    assert out.pick.steps == steps and out.pick.timed_out is timed_out
    assert out.pick_success is not timed_out  # a time-out fails whatever the physics says
    assert out.pour_success and out.seq_success is not timed_out
    assert out.status == ("timeout" if timed_out else "ok")
    assert env.steps == steps + 20 + 2 + 10


@pytest.mark.parametrize(("done_at", "steps", "timed_out"), [(6, 6, False), (7, 6, True)])
def test_the_pour_step_limit_on_both_sides(
    scene: Scene, done_at: int, steps: int, timed_out: bool
) -> None:
    env = FakeEnv(pick_from=1, pour_from=1)
    out = _run(scene, FakePolicy({"pick": 2, "pour": done_at}), env, pour=6)
    assert out.pour is not None and out.pour.steps == steps and out.pour.timed_out is timed_out
    assert out.pick_success and out.pour_success is not timed_out
    assert out.status == ("timeout" if timed_out else "ok")


@pytest.mark.parametrize(("pick_from", "ok"), [(24, True), (25, True), (26, False)])
def test_the_pick_is_judged_after_the_second_that_follows_it(
    scene: Scene, pick_from: int, ok: bool
) -> None:
    """Pick done at step 5: the hold ends at env step 25, where the flag is read."""
    out = _run(scene, FakePolicy({"pick": 5, "pour": 3}), FakeEnv(pick_from=pick_from))
    assert out.pick_success is ok


@pytest.mark.parametrize(("pour_from", "ok"), [(38, True), (39, False)])
def test_the_pour_is_judged_after_half_a_second_of_settling(
    scene: Scene, pour_from: int, ok: bool
) -> None:
    """Pour done at env step 5 + 20 + 3 = 28; the particles settle until step 38."""
    env = FakeEnv(pick_from=1, pour_from=pour_from)
    out = _run(scene, FakePolicy({"pick": 5, "pour": 3}), env)
    assert out.pour_success is ok and env.steps == 38


@pytest.mark.parametrize("far", [10.0, -10.0])  # beyond every joint limit and the gripper's
def test_the_targets_sent_are_clipped_to_the_action_limits(scene: Scene, far: float) -> None:
    env = FakeEnv()
    _run(scene, FakePolicy({"pick": 2, "pour": 2}, target=np.full(7, far)), env)
    edge = ACTION_HIGH if far > 0 else ACTION_LOW
    for a in env.actions:  # the sub-tasks' targets and the held ones alike
        np.testing.assert_array_equal(a, edge)


@pytest.mark.parametrize("offset", [20.0, -20.0])
def test_the_held_target_is_the_state_the_subtask_ended_in_clipped(
    scene: Scene, offset: float
) -> None:
    env = FakeEnv(offset=offset)  # the state drifts past the limits
    _run(scene, FakePolicy({"pick": 2, "pour": 2}, target=np.zeros(7)), env)
    edge = ACTION_HIGH if offset > 0 else ACTION_LOW
    held = env.actions[2 : 2 + 20] + env.actions[2 + 20 + 2 :]
    assert len(held) == 20 + 10
    for a in held:
        np.testing.assert_array_equal(a, edge)


@pytest.mark.parametrize(
    ("blow_at", "pick_steps", "pour_steps"),
    [(3, 3, None), (5, 5, None), (5 + 20, 5, None), (5 + 20 + 2, 5, 2), (5 + 20 + 3 + 10, 5, 3)],
)
def test_a_blow_up_ends_the_episode_as_a_failure(
    scene: Scene, blow_at: int, pick_steps: int, pour_steps: int | None
) -> None:
    env = FakeEnv(pick_from=1, pour_from=1, blow_at=blow_at)
    out = _run(scene, FakePolicy({"pick": 5, "pour": 3}), env)
    assert out.status == "blowup" and env.steps == blow_at
    assert out.pick.steps == pick_steps and out.pour_success is False and not out.seq_success
    assert (out.pour.steps if out.pour else None) == pour_steps
    assert out.particles == {}
    assert out.pick.timed_out is False  # a blown-up sub-task did not time out
    if pour_steps is None:
        assert out.pick_success is False and out.pour is None


def test_the_particles_are_read_after_settling(scene: Scene) -> None:
    env = FakeEnv(pick_from=1, pour_from=1)
    out = _run(scene, FakePolicy({"pick": 2, "pour": 2}), env)
    assert out.particles == env.particles
    record = out.to_json()
    assert record["poured_fraction"] == 20 / 24 and record["particles_in_cup"] == 4


def test_the_attended_object_is_the_one_with_the_most_attention(scene: Scene) -> None:
    policy = FakePolicy({"pick": 1, "pour": 1})
    out = _run(scene, policy, FakeEnv())
    assert out.pick.attended == "cup-blue"  # 0.7 on the second candidate
    assert out.pick.candidate_ids == scene.ids and out.pick.attention == policy.attention
    policy.has_attention = False  # a variant without attention attends to nothing
    assert _run(scene, policy, FakeEnv()).pick.attended == ""


def test_the_policy_is_given_the_observation_of_its_subtask(scene: Scene) -> None:
    policy = FakePolicy({"pick": 2, "pour": 2})
    _run(scene, policy, FakeEnv())
    (_, pick_obs), (_, pour_obs) = policy.resets
    assert pick_obs["subtask"] == 0 and pour_obs["subtask"] == 1 and "image" in pick_obs
    np.testing.assert_array_equal(pick_obs["state"], np.full(7, 0.25))  # the reset state
    np.testing.assert_array_equal(policy.acts[1]["state"], np.full(7, 0.26))  # after a step
    np.testing.assert_array_equal(pour_obs["state"], np.full(7, 0.27))  # the held state
    assert "image" not in policy.acts[0]


def test_gt_mode_gives_the_recorded_states_then_the_last_one(scene: Scene) -> None:
    feeds = {"pick": np.array([[0.1] * 7, [0.2] * 7]), "pour": np.array([[0.5] * 7])}
    policy = FakePolicy({"pick": None, "pour": None})
    out = _run(scene, policy, FakeEnv(), pick=4, pour=2, gt_states=feeds)
    given = [float(obs["state"][0]) for obs in policy.acts]
    assert given == [0.1, 0.2, 0.2, 0.2, 0.5, 0.5] and out.mode == "gt"
    assert [float(obs["state"][0]) for _, obs in policy.resets] == [0.1, 0.5]


@pytest.mark.parametrize(
    ("states", "match"),
    [
        ({"pick": np.zeros((2, 7))}, "'pour'"),
        ({"pick": np.zeros((2, 6)), "pour": np.zeros((2, 7))}, r"\(T >= 1, 7\)"),
        ({"pick": np.zeros((0, 7)), "pour": np.zeros((2, 7))}, r"\(T >= 1, 7\)"),
        ({"pick": np.zeros(7), "pour": np.zeros((2, 7))}, r"\(T >= 1, 7\)"),
        ({"pick": np.zeros((1, 7)), "pour": np.zeros((1, 7, 1))}, r"gt_states\['pour'\]"),
    ],
)
def test_recorded_states_of_the_wrong_shape_are_refused(
    scene: Scene, states: dict[str, np.ndarray], match: str
) -> None:
    with pytest.raises(InvalidInputError, match=match):
        _run(scene, FakePolicy({"pick": 1, "pour": 1}), FakeEnv(), gt_states=states)


def test_one_recorded_state_per_subtask_is_enough(scene: Scene) -> None:
    feeds = {"pick": np.zeros((1, 7)), "pour": np.zeros((1, 7))}
    assert _run(scene, FakePolicy({"pick": 1, "pour": 1}), FakeEnv(), gt_states=feeds).mode == "gt"


def test_the_observer_sees_every_control_step_but_not_the_held_ones(scene: Scene) -> None:
    seen: list[tuple[str, float, int]] = []
    fake = FakeEnv()

    def observer(name: str, env: Any, out: Any, slots: Any) -> None:
        assert env is fake
        seen.append((name, float(out.phi), len(slots.ids)))

    _run(scene, FakePolicy({"pick": 2, "pour": 3}), fake, observer=observer)
    assert seen == [("pick", 0.0, 6), ("pick", 1.0, 6)] + [("pour", 0.0, 6)] * 2 + [
        ("pour", 1.0, 6)
    ]


def test_without_an_env_one_is_made_with_room_for_both_limits(
    scene: Scene, monkeypatch: pytest.MonkeyPatch
) -> None:
    made: list[Any] = []

    def make(config: Any, render_mode: Any = "the env's default") -> FakeEnv:
        made.append((config, render_mode))
        return FakeEnv()

    monkeypatch.setattr(runner, "TabletopEnv", make)
    cfg = RunnerConfig(max_pick_steps=7, max_pour_steps=9, grounding="off", lighting="heldout")
    run_episode(FakePolicy({"pick": 1, "pour": 1}), scene, FakePerception(), cfg=cfg)  # type: ignore[arg-type]
    ((config, render_mode),) = made
    assert (config.max_steps, config.lighting, render_mode) == (7 + 9 + 100, "heldout", None)


@pytest.mark.parametrize(("pick", "pour"), [(0, 1), (1, 0), (-1, 5)])
def test_step_limits_below_one_are_refused(pick: int, pour: int) -> None:
    with pytest.raises(InvalidInputError, match="step limits must be >= 1"):
        RunnerConfig(max_pick_steps=pick, max_pour_steps=pour)


def test_the_smallest_step_limits_and_the_defaults() -> None:
    cfg = RunnerConfig(max_pick_steps=1, max_pour_steps=1)
    assert (cfg.max_pick_steps, cfg.max_pour_steps) == (1, 1)
    default = RunnerConfig()
    assert (default.max_pick_steps, default.max_pour_steps) == (250, 320)  # docs/benchmark.md
    assert default.phi_done == 0.95 and default.grounding == "instruction"
    with pytest.raises(InvalidInputError, match=r"^unknown grounding mode 'maybe'; valid: "):
        RunnerConfig(grounding="maybe")  # type: ignore[arg-type]


def test_step_limits_come_from_the_checkpoint_or_the_defaults() -> None:
    assert step_limits({}) == (250, 320)
    assert step_limits({"max_pick_steps": "90", "max_pour_steps": 130.0}) == (90, 130)
    assert step_limits({"max_pick_steps": 90}) == (90, 320)
    assert step_limits({"max_pour_steps": 7}) == (250, 7)


def test_held_out_words_give_the_held_out_sentences() -> None:
    scene = sample_scene(1_000_003)
    policy = FakePolicy({"pick": 1, "pour": 1})
    out = _run(scene, policy, FakeEnv(), heldout_words=True)
    heldout = (
        "collect the teacup on the table",
        "empty the full amount into the basin that is fuchsia",
    )
    assert generated_texts(scene, heldout=True) == heldout  # "teacup", "fuchsia": held out
    plain = ("collect the cup on the table", "can you tip all of it into the tub that is boxy")
    assert generated_texts(scene) == plain
    assert (out.pick.text, out.pour.text if out.pour else None) == heldout
    assert [t for t, _ in policy.resets] == list(heldout)


def test_the_probe_follows_the_judged_objects_and_the_push(scene: Scene) -> None:
    import dataclasses

    from langpolicy.sim.variation import Push

    closing = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])  # over cup-blue (x 0.1), closed
    cfg = RunnerConfig(max_pick_steps=3, max_pour_steps=3, push=Push())
    env = FakeEnv(left_from=2 + 20 + 3 + 4)  # a particle leaves on the 4th settling step
    out = run_episode(
        FakePolicy({"pick": 2, "pour": 3}, target=closing), scene, FakePerception(),  # type: ignore[arg-type]
        pick_text=PICK_TEXT, pour_text=POUR_TEXT, cfg=cfg, env=env, grounder=GROUNDER,  # type: ignore[arg-type]
    )  # fmt: skip
    grasp = out.events["grasp"]
    assert grasp["target"] == "cup-blue" and grasp["step"] == 1 and grasp["correct"]
    assert grasp["dst_cm"] == 0.0
    assert out.events["push"] == {"step": 1, "wrench": [1.0, 2.0, 0.0]}
    assert out.events["pour_event"]["step"] == 4  # counted within the settling
    assert out.events["pour_event"]["target"] == "bowl-small-square-yellow"
    assert len(out.pour.tools) == 3 if out.pour else False  # no tool point while settling
    again = run_episode(
        FakePolicy({"pick": 2, "pour": 3}, target=closing), scene, FakePerception(),  # type: ignore[arg-type]
        pick_text=PICK_TEXT, pour_text=POUR_TEXT, env=FakeEnv(), grounder=GROUNDER,  # type: ignore[arg-type]
        cfg=dataclasses.replace(cfg, push=None),
    )  # fmt: skip
    assert again.events["push"] is None and again.events["pour_event"] is None


def test_the_recorded_states_are_the_simulated_ones_from_the_start(scene: Scene) -> None:
    out = _run(scene, FakePolicy({"pick": 2, "pour": 1}), FakeEnv())
    assert out.pick.states == [[0.25] * 7, [0.26] * 7, [0.27] * 7]
    assert out.pour is not None and out.pour.states == [[0.27] * 7, [0.28] * 7]
    assert out.pick.tools == [[0.26] * 3, [0.27] * 3]
