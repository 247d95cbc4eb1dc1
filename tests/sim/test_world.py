"""World: reset state, holding still, bitwise-deterministic rollouts, blow-up detection."""

from __future__ import annotations

import numpy as np
import pytest

from langpolicy.errors import InvalidInputError, PhysicsError
from langpolicy.sim.robot import FINGER_OPEN, HOME_QPOS
from langpolicy.sim.scene import SceneConfig, sample_scene
from langpolicy.sim.success import count_particles
from langpolicy.sim.world import World

HOME_ACTION = np.r_[HOME_QPOS, 0.0]


def _world(seed: int, **cfg: int) -> World:
    w = World(sample_scene(seed, SceneConfig(**cfg) if cfg else None))
    w.reset()
    return w


def _all_particles_in_cups(w: World) -> None:
    for cup in w.scene.cups:
        counts = count_particles(w, cup.id)
        assert counts.total == w.physics.particles_per_cup > 0
        assert counts.in_cup == counts.total, (w.scene.seed, cup.id, counts)
        assert sum(counts.in_bowl.values()) == 0


@pytest.mark.parametrize("seed", [0, 5, 11])
def test_reset_puts_arm_at_home_gripper_open_and_particles_in_cups(seed: int) -> None:
    w = _world(seed, min_cups=2)
    np.testing.assert_allclose(w.joint_positions, HOME_QPOS, atol=1e-3)
    assert w.state.shape == (7,)
    assert w.state[6] == 0.0
    assert w.finger_opening == pytest.approx(2 * FINGER_OPEN, abs=2e-3)
    assert w.data.time == 0.0
    assert not w.blown_up
    _all_particles_in_cups(w)
    for o in w.scene.objects:  # objects stand where the scene put them
        np.testing.assert_allclose(w.object_position(o.id)[:2], o.position[:2], atol=2e-3)


def test_reset_accepts_a_start_pose() -> None:
    w = World(sample_scene(2))
    q = HOME_QPOS + np.array([0.2, 0.1, -0.1, 0.0, 0.1, 0.3])
    w.reset(q)
    np.testing.assert_allclose(w.joint_positions, q, atol=1e-3)


def test_reset_undoes_a_previous_episode() -> None:
    w = _world(4)
    fresh = w.data.qpos.copy()
    w.apply_action(np.r_[HOME_QPOS + 0.3, 1.0])
    w.step(5)
    assert not np.allclose(w.data.qpos, fresh)
    w.reset()
    np.testing.assert_array_equal(w.data.qpos, fresh)
    assert w.gripper_command == 0.0


def test_holding_home_for_one_second_keeps_robot_and_particles_still() -> None:
    w = _world(5, min_cups=2)
    start = {o.id: w.object_position(o.id) for o in w.scene.objects}
    w.apply_action(HOME_ACTION)
    w.step(20)  # 20 control steps = 1 s
    assert w.data.time == pytest.approx(1.0)
    np.testing.assert_allclose(w.joint_positions, HOME_QPOS, atol=1e-2)
    _all_particles_in_cups(w)
    for oid, pos in start.items():
        np.testing.assert_allclose(w.object_position(oid), pos, atol=2e-3)


def _rollout(seed: int) -> tuple[np.ndarray, np.ndarray]:
    w = _world(seed)
    for k in range(40):
        q = HOME_QPOS + np.array(
            [0.4 * np.sin(k / 10), 0.2 * np.sin(k / 7), -0.2 * np.sin(k / 9), 0.0, 0.3, 0.0]
        )
        w.apply_action(np.r_[q, float(k > 20)])
        w.step()
    return w.data.qpos.copy(), w.data.qvel.copy()


def test_same_seed_and_actions_give_bitwise_identical_rollouts() -> None:
    qpos_a, qvel_a = _rollout(11)
    qpos_b, qvel_b = _rollout(11)
    assert qpos_a.tobytes() == qpos_b.tobytes()
    assert qvel_a.tobytes() == qvel_b.tobytes()
    w = World(sample_scene(11))
    arm = w.arm_qpos_adr
    assert np.abs(qpos_a[arm] - HOME_QPOS).max() > 0.1  # the arm really moved


def test_closing_the_gripper_closes_the_fingers() -> None:
    w = _world(6)
    w.apply_action(np.r_[HOME_QPOS, 1.0])
    w.step(10)
    assert w.gripper_command == 1.0
    assert w.state[6] == 1.0
    assert w.finger_opening < 0.005


def test_huge_velocity_raises_physics_error() -> None:
    w = _world(3)
    w.apply_action(HOME_ACTION)
    w.data.qvel[w.arm_dof_adr[0]] = 1e6
    with pytest.raises(PhysicsError, match="blow-up"):
        w.step()
    assert w.blown_up
    w.reset()
    assert not w.blown_up


def test_fast_particle_raises_physics_error() -> None:
    w = _world(3)
    w.apply_action(HOME_ACTION)
    cup = w.scene.cups[0].id
    body = w.particle_bodies[cup][0]
    dof = w.model.jnt_dofadr[w.model.body_jntadr[body]]
    w.data.qvel[dof + 2] = 60.0  # a particle flung upward at 60 m/s
    with pytest.raises(PhysicsError, match="m/s"):
        w.step()
    assert w.blown_up


@pytest.mark.parametrize("field", ["qvel", "qpos"])
def test_nan_state_raises_physics_error(field: str) -> None:
    w = _world(3)
    w.apply_action(HOME_ACTION)
    getattr(w.data, field)[w.arm_qpos_adr[1] if field == "qpos" else w.arm_dof_adr[1]] = np.nan
    with pytest.raises(PhysicsError):
        w.step()


def test_geom_object_maps_each_object_geom_to_its_scene_index() -> None:
    w = _world(8)
    m = w.model
    for i, o in enumerate(w.scene.objects):
        geoms = np.nonzero(w.geom_object == i)[0]
        assert geoms.size > 0
        assert set(m.geom_bodyid[geoms]) == {w.object_body[o.id]}
    assert w.geom_object[m.geom("table").id] == -1
    assert w.geom_object[w.finger_geoms[0]] == -1
    cup = w.scene.cups[0].id
    particle_geom = m.body_geomadr[w.particle_bodies[cup][0]]
    assert w.geom_object[particle_geom] == -1


def test_object_position_rejects_unknown_ids_listing_scene_ids() -> None:
    w = _world(8)
    with pytest.raises(InvalidInputError) as info:
        w.object_position("cup-nope")
    for oid in w.scene.ids:
        assert oid in str(info.value)


def test_control_step_is_50_ms() -> None:
    w = _world(1)
    w.apply_action(HOME_ACTION)
    w.step(3)
    assert w.data.time == pytest.approx(0.15)
    assert w.n_substeps * w.model.opt.timestep == pytest.approx(0.05)
