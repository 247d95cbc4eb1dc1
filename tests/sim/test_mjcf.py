"""PhysicsConfig and the particles' joints: slide particles move as free ones and cost less.

The premise of `particle_joint="slide"` is physical, so it is tested on the free joint
itself: with frictionless contacts (condim 1) nothing turns a sphere, so dropping its three
rotations loses nothing.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from langpolicy.errors import InvalidInputError
from langpolicy.sim.mjcf import PARTICLE_JOINTS, PhysicsConfig
from langpolicy.sim.robot import HOME_QPOS
from langpolicy.sim.scene import SceneConfig, sample_scene
from langpolicy.sim.world import World


def _world(joint: str, seed: int = 5) -> World:
    w = World(sample_scene(seed, SceneConfig(min_cups=2)), PhysicsConfig(particle_joint=joint))
    w.reset()
    return w


def test_a_slide_particle_has_three_degrees_of_freedom_a_free_one_six() -> None:
    slide, free = _world("slide"), _world("free")
    n = sum(len(ids) for ids in slide.particle_bodies.values())
    assert n == 2 * 24
    assert free.model.nv - slide.model.nv == 3 * n
    body = slide.particle_bodies[slide.scene.cups[0].id][0]
    adr = slide.model.body_jntadr[body]
    assert list(slide.model.jnt_type[adr : adr + 3]) == [mujoco.mjtJoint.mjJNT_SLIDE] * 3


def test_reset_puts_slide_particles_where_free_ones_rest() -> None:
    slide, free = _world("slide"), _world("free")
    for cup in slide.scene.cups:
        np.testing.assert_allclose(
            slide.particle_positions(cup.id), free.particle_positions(cup.id), atol=1e-3
        )


def test_frictionless_contacts_never_turn_a_free_particle() -> None:
    w = World(sample_scene(5), PhysicsConfig(particle_joint="free", sleep=False))
    w.reset()
    m, d = w.model, w.data
    bodies = np.concatenate(list(w.particle_bodies.values()))
    dof = m.jnt_dofadr[m.body_jntadr[bodies]][:, None]
    lin, rot = (dof + np.arange(3)).ravel(), (dof + np.arange(3, 6)).ravel()
    d.qvel[lin] = np.random.default_rng(0).uniform(-0.4, 0.4, lin.size)  # stir them
    w.apply_action(np.r_[HOME_QPOS, 0.0])
    contacts = 0
    for _ in range(10):
        w.step()
        contacts = max(contacts, int(d.ncon))
        assert np.abs(d.qvel[rot]).max() < 1e-9  # no contact turned a sphere
    assert contacts > 24  # the particles did hit the cup and one another


@pytest.mark.parametrize("joint", PARTICLE_JOINTS)
def test_place_particles_puts_the_chosen_ones_at_world_positions(joint: str) -> None:
    w = _world(joint)
    cup = w.scene.cups[0].id
    mujoco.mj_kinematics(w.model, w.data)  # xpos of the current qpos, not of the last step's
    before = w.particle_positions(cup)
    target = np.array([[0.6, -0.2, 0.5], [0.61, -0.2, 0.5]])
    w.place_particles(cup, target, which=np.array([3, 7]))
    mujoco.mj_kinematics(w.model, w.data)
    after = w.particle_positions(cup)
    np.testing.assert_allclose(after[[3, 7]], target, atol=1e-12)
    others = np.setdiff1d(np.arange(len(after)), [3, 7])
    np.testing.assert_array_equal(after[others], before[others])


def test_unknown_particle_joint_is_refused_listing_the_valid_ones() -> None:
    with pytest.raises(InvalidInputError, match="slide, free") as info:
        PhysicsConfig(particle_joint="ball")
    assert "'ball'" in str(info.value)
    assert PARTICLE_JOINTS == ("slide", "free")


@pytest.mark.parametrize("condim", [3, 4, 6])
def test_slide_particles_with_friction_are_refused(condim: int) -> None:
    with pytest.raises(InvalidInputError, match="particle_joint='free'"):
        PhysicsConfig(particle_condim=condim)
    assert PhysicsConfig(particle_condim=condim, particle_joint="free").particle_condim == condim
    assert PhysicsConfig(particle_condim=1).particle_joint == "slide"
