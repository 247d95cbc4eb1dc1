"""The scripted grasp-lift-pour moves particles into the target bowl by physics alone."""

from __future__ import annotations

import numpy as np
import pytest

from langpolicy.expert.ik import IKSolver, side_grasp_rotation
from langpolicy.expert.planner import ExpertConfig, plan_pick, plan_pour
from langpolicy.sim.env import TabletopEnv
from langpolicy.sim.robot import HOME_QPOS
from langpolicy.sim.scene import sample_scene


def _rollout(seed: int) -> tuple[dict, dict]:
    env = TabletopEnv(render_mode=None)
    scene = sample_scene(seed)
    state, info = env.reset(options={"scene": scene})
    assert env.world is not None
    ik = IKSolver(env.world.model)
    rng = np.random.default_rng(seed)
    for action in plan_pick(scene, ik, state[:6], rng):
        state, _, terminated, _, info = env.step(action)
        assert not terminated, info
    after_pick = info
    for action in plan_pour(scene, ik, state[:6], rng):
        state, _, terminated, _, info = env.step(action)
        assert not terminated, info
    return after_pick, info


@pytest.mark.parametrize("seed", [0, 5])
def test_scripted_grasp_lift_pour_moves_particles_into_the_target_bowl(seed: int) -> None:
    after_pick, final = _rollout(seed)
    assert after_pick["pick_success"], "the cup should be held and lifted for 1 s"
    assert after_pick["particles"]["in_cup"] == after_pick["particles"]["total"]
    p = final["particles"]
    assert p["left_cup"] >= 0.5 * p["total"]
    assert p["in_target"] > 0.5 * p["left_cup"]
    assert final["pour_success"]


def test_ik_reaches_a_side_grasp_pose_exactly() -> None:
    env = TabletopEnv(render_mode=None)
    env.reset(seed=0)
    assert env.world is not None
    ik = IKSolver(env.world.model)
    target = np.array([0.6, 0.2, 0.055])
    rot = side_grasp_rotation(target[:2])
    res = ik.solve(target, rot, HOME_QPOS)
    pos, mat = ik.forward(res.qpos)
    assert res.converged
    np.testing.assert_allclose(pos, target, atol=1e-3)
    np.testing.assert_allclose(mat, rot, atol=1e-2)


def test_expert_config_rejects_some_tilt_above_all_tilt() -> None:
    with pytest.raises(ValueError, match="tilt_some_deg"):
        ExpertConfig(tilt_some_deg=190, tilt_all_deg=170)


def test_the_expert_always_approaches_radially_so_the_grasp_depends_on_the_cup_alone() -> None:
    from langpolicy.expert.planner import choose_approach
    from langpolicy.sim.mjcf import PhysicsConfig
    from langpolicy.sim.world import World

    for seed in range(40):
        scene = sample_scene(seed)
        world = World(scene, PhysicsConfig())
        world.reset(None)
        u = choose_approach(scene, IKSolver(world.model), world.state[:6])
        cup = np.asarray(scene.object(scene.task.cup).position[:2])
        assert u == pytest.approx(cup / np.linalg.norm(cup), abs=1e-9), seed
