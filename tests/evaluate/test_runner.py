"""A closed-loop episode runs pick then pour and reports what the policy attended to."""

from __future__ import annotations

import numpy as np

from langpolicy.evaluate.runner import RunnerConfig, generated_texts, run_episode
from langpolicy.perception.oracle import OraclePerception
from langpolicy.sim.scene import sample_scene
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
