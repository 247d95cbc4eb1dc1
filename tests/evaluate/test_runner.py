"""A closed-loop episode runs pick then pour, reports what the policy attended to and records
what the metrics need; GT mode feeds the demonstration's states."""

from __future__ import annotations

import numpy as np
import pytest

from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.events import EpisodeProbe, nearest_object, push_due
from langpolicy.evaluate.protocol import Action, Observation
from langpolicy.evaluate.runner import RunnerConfig, generated_texts, run_episode
from langpolicy.expert.rollout import run_expert
from langpolicy.perception.oracle import OraclePerception
from langpolicy.policy.model import ActOutput
from langpolicy.sim.env import EnvConfig, TabletopEnv
from langpolicy.sim.scene import sample_scene
from langpolicy.sim.variation import Push
from policy.conftest import make_policy


def test_an_untrained_policy_runs_both_subtasks_to_their_step_limits() -> None:
    policy = make_policy(seed=0)
    scene = sample_scene(1_000_003)
    cfg = RunnerConfig(max_pick_steps=15, max_pour_steps=15, phi_done=2.0)  # never "done"
    out = run_episode(policy, scene, OraclePerception(np.random.default_rng(0)), cfg=cfg)
    assert out.pick.steps == 15 and out.pour is not None and out.pour.steps == 15
    assert out.pick.timed_out and out.status == "timeout"
    assert set(out.pick.attention) == set(scene.ids)
    assert abs(sum(out.pick.attention.values()) - 1.0) < 1e-5
    assert out.pick.attended in scene.ids
    assert not out.pick_success  # it never closed on the cup
    record = out.to_json()
    assert record["pick"]["text"] == generated_texts(scene)[0]
    assert "states" not in record["pick"]


def test_given_sentences_replace_the_generated_ones() -> None:
    policy = make_policy(seed=0)
    cfg = RunnerConfig(max_pick_steps=3, max_pour_steps=3)
    out = run_episode(
        policy,
        sample_scene(1_000_004),
        OraclePerception(np.random.default_rng(0)),
        pick_text="grab the red cup",
        pour_text="pour it all out",
        cfg=cfg,
    )
    assert out.pick.text == "grab the red cup"
    assert out.pour is not None and out.pour.text == "pour it all out"


def test_gt_mode_feeds_the_demonstration_states_then_its_last_one() -> None:
    policy = make_policy(seed=0)
    fed: list[np.ndarray] = []
    started: list[np.ndarray] = []
    act, reset = policy.act, policy.reset

    def recording_act(state: np.ndarray, horizon: int = 20) -> ActOutput:
        fed.append(np.array(state))
        return act(state, horizon)

    def recording_reset(f: np.ndarray, m: np.ndarray, text: str, state: np.ndarray) -> np.ndarray:
        started.append(np.array(state))
        return reset(f, m, text, state)

    policy.act = recording_act  # type: ignore[method-assign]
    policy.reset = recording_reset  # type: ignore[method-assign]
    demo = {
        "pick": np.linspace(0.0, 0.2, 3)[:, None] * np.ones((1, 7)),  # 3 states
        "pour": np.full((2, 7), 0.3),
    }
    cfg = RunnerConfig(max_pick_steps=5, max_pour_steps=4, phi_done=2.0)
    out = run_episode(
        policy,
        sample_scene(1_000_003),
        OraclePerception(np.random.default_rng(0)),
        cfg=cfg,
        gt_states=demo,
    )
    pick_idx = [0, 1, 2, 2, 2]  # after the demonstration's length: its last state
    expected = [demo["pick"][i] for i in pick_idx] + [demo["pour"][i] for i in [0, 1, 1, 1]]
    assert len(fed) == 9
    for got, want in zip(fed, expected, strict=True):
        np.testing.assert_allclose(got, want)
    np.testing.assert_allclose(started[0], demo["pick"][0])
    np.testing.assert_allclose(started[1], demo["pour"][0])
    assert out.mode == "gt"
    # the targets were executed in the simulator: the recorded states are the simulated ones
    assert len(out.pick.states) == 6 and not np.allclose(out.pick.states[1], demo["pick"][1])


def test_gt_states_must_hold_both_subtasks() -> None:
    with pytest.raises(InvalidInputError, match="'pour'"):
        run_episode(
            make_policy(),
            sample_scene(1_000_003),
            OraclePerception(np.random.default_rng(0)),
            cfg=RunnerConfig(max_pick_steps=2, max_pour_steps=2),
            gt_states={"pick": np.zeros((3, 7))},
        )


def test_an_episode_records_what_the_metrics_need() -> None:
    cfg = RunnerConfig(max_pick_steps=4, max_pour_steps=4, phi_done=2.0)
    out = run_episode(
        make_policy(), sample_scene(1_000_003), OraclePerception(np.random.default_rng(0)), cfg=cfg
    )
    assert len(out.pick.tools) == 4 and len(out.pick.tools[0]) == 3
    record = out.to_json()
    for key in (
        "pick_text", "pour_text", "pick_attended", "pour_attended", "pick_attention",
        "pour_attention", "particles_in_target", "particles_elsewhere", "particles_in_cup",
        "grasp", "pour_event", "push",
    ):  # fmt: skip
        assert key in record, key
    assert record["particles_in_cup"] == record["particles_total"] == 24
    assert record["pour_event"] is None  # nothing left the cup
    assert record["pick_attention"] == out.pick.attention


def test_nearest_object_is_judged_in_the_horizontal_plane() -> None:
    positions = {"cup-red": np.array([0.5, 0.0, 0.0]), "bowl-x": np.array([0.6, 0.0, 0.0])}
    tool = np.array([0.52, 0.0, 0.5])  # high above, nearer the cup in x-y
    assert nearest_object(tool, positions) == "cup-red"
    assert nearest_object(tool, positions, exclude=("cup-red",)) == "bowl-x"
    assert nearest_object(tool, {}) == ""


def test_the_push_comes_at_30_percent_of_the_way() -> None:
    start, target = np.array([0.0, 0.0, 1.0]), np.zeros(3)
    assert not push_due(start, np.array([0.0, 0.0, 0.75]), target, 0.3)
    assert push_due(start, np.array([0.0, 0.0, 0.69]), target, 0.3)
    assert not push_due(target, target, target, 0.3)  # no way to go


def test_probe_finds_grasp_pour_and_pushes_on_an_expert_replay() -> None:
    """Replaying a demonstration: the grasp is over the target cup, the pour over the bowl,
    and a probe with a push pushes once the tool has covered 30% of its way."""
    scene = sample_scene(1_000_000)
    demo = run_expert(scene, record_images=False)
    assert demo.success
    for push in (None, Push()):
        env = TabletopEnv(EnvConfig(), render_mode=None)
        _, info = env.reset(options={"scene": scene})
        probe = EpisodeProbe(scene.task.cup, scene.task.bowl, push)
        for name, sub in (("pick", demo.pick), ("pour", demo.pour)):
            probe.start(name, env, info)
            for k, target in enumerate(np.concatenate([sub.states[1:], sub.commands[-1:]])):
                _, _, _, _, info = env.step(target)
                probe.step(name, env, target, info, k + 1)
        if push is None:
            assert probe.grasp is not None and probe.grasp.correct and probe.grasp.dst_cm < 3
            assert probe.grasp.step == 1 + int(np.argmax(demo.pick.states[1:, 6] > 0.5))
            assert probe.pour is not None and probe.pour.nearest == scene.task.bowl
            assert probe.push_step is None and len(probe.tools["pick"]) == demo.pick.length
        else:
            assert probe.push_step is not None and probe.grasp is not None
            assert probe.push_step < probe.grasp.step
            assert probe.to_json()["push"]["wrench"][2] == 0.0  # horizontal


class _Replay:
    """A stand-in policy of the protocol that sends the expert's pick commands, then holds
    the last one; it says done after the last command if `finish`, else never."""

    def __init__(self, commands: np.ndarray, finish: bool) -> None:
        self.commands, self.k, self.finish = commands, 0, finish

    def reset(self, instruction: str, observation: Observation) -> None:
        self.k = 0

    def act(self, observation: Observation) -> Action:
        target = self.commands[min(self.k, len(self.commands) - 1)]
        self.k += 1
        return Action(target, self.finish and self.k >= len(self.commands))


def test_a_timed_out_subtask_fails_even_where_the_physics_succeeds() -> None:
    scene = sample_scene(1_000_003)
    demo = run_expert(scene, record_images=False)
    assert demo.pick.success
    cfg = RunnerConfig(max_pick_steps=len(demo.pick.commands) + 5, max_pour_steps=3)
    outcomes = {
        finish: run_episode(
            _Replay(demo.pick.commands, finish),
            scene,
            OraclePerception(np.random.default_rng(0)),
            cfg=cfg,
        )
        for finish in (True, False)
    }
    assert outcomes[True].pick_success and not outcomes[True].pick.timed_out  # same grasp
    late = outcomes[False]
    assert late.pick.timed_out and late.status == "timeout"
    assert not late.pick_success and not late.seq_success
