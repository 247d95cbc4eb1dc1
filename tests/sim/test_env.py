"""TabletopEnv: gymnasium API, reproducible resets, action validation, push, blow-up."""

from __future__ import annotations

import warnings
from collections.abc import Iterator

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from langpolicy.errors import InvalidInputError
from langpolicy.sim.env import ACTION_HIGH, ACTION_LOW, EnvConfig, TabletopEnv, validate_action
from langpolicy.sim.robot import HOME_QPOS
from langpolicy.sim.scene import sample_scene
from langpolicy.sim.variation import Push

HOME_ACTION = np.r_[HOME_QPOS, 0.0]


@pytest.fixture(scope="module")
def env() -> Iterator[TabletopEnv]:
    """A non-rendering env (resets are 5x faster); every test resets it first."""
    e = TabletopEnv(render_mode=None)
    yield e
    e.close()


@pytest.fixture(scope="module")
def rgb_env() -> Iterator[TabletopEnv]:
    e = TabletopEnv()
    yield e
    e.close()


def test_gymnasium_env_checker_passes() -> None:
    e = TabletopEnv()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # any checker warning fails the test, except:
            # advice, not errors: joint-angle spaces are not normalized, and no registry spec.
            warnings.filterwarnings("ignore", message=".*symmetric and normalized space")
            warnings.filterwarnings("ignore", message=".*alternative render modes")
            check_env(e)
    finally:
        e.close()


def test_spaces_are_the_7d_joint_and_gripper_layout(env: TabletopEnv) -> None:
    for space in (env.observation_space, env.action_space):
        assert space.shape == (7,)
        np.testing.assert_array_equal(space.low, ACTION_LOW)
        np.testing.assert_array_equal(space.high, ACTION_HIGH)
    assert (ACTION_LOW[6], ACTION_HIGH[6]) == (0.0, 1.0)
    assert ACTION_HIGH[2] == pytest.approx(np.pi)


def test_reset_with_the_same_seed_is_reproducible(rgb_env: TabletopEnv) -> None:
    env = rgb_env
    obs_a, info_a = env.reset(seed=21)
    scene_a = env.world.scene  # type: ignore[union-attr]
    obs_b, info_b = env.reset(seed=21)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(info_a["image"], info_b["image"])
    assert scene_a == env.world.scene == sample_scene(21)  # type: ignore[union-attr]
    assert info_a["particles"] == info_b["particles"]
    env.reset(seed=22)
    assert env.world.scene != scene_a  # type: ignore[union-attr]


def test_reset_observation_and_info(rgb_env: TabletopEnv) -> None:
    env = rgb_env
    obs, info = env.reset(seed=3)
    assert obs.shape == (7,) and obs.dtype == np.float64
    assert env.observation_space.contains(obs)
    np.testing.assert_allclose(obs[:6], HOME_QPOS, atol=1e-3)
    assert obs[6] == 0.0
    assert info["image"].shape == (320, 569, 3)
    assert info["image"].dtype == np.uint8
    assert info["status"] == "ok" and info["steps"] == 0
    assert not info["pick_success"] and not info["pour_success"]
    assert info["particles"]["in_cup"] == info["particles"]["total"] == 24
    assert set(info["tool_distance"]) == set(env.world.scene.ids)  # type: ignore[union-attr]


def test_reset_uses_a_given_scene_and_start_pose(env: TabletopEnv) -> None:
    scene = sample_scene(40).with_task(quantity="some")
    q = HOME_QPOS + np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0])
    obs, _ = env.reset(options={"scene": scene, "qpos": q})
    assert env.world.scene is scene  # type: ignore[union-attr]
    np.testing.assert_allclose(obs[:6], q, atol=1e-3)
    with pytest.raises(InvalidInputError, match="Scene"):
        env.reset(options={"scene": "seed 40"})


def test_reset_without_a_seed_draws_a_training_scene() -> None:
    e = TabletopEnv(render_mode=None)
    try:
        _, info = e.reset()
        assert "image" not in info  # no render_mode, no image
        assert 0 <= e.world.scene.seed < 900_000  # type: ignore[union-attr]
    finally:
        e.close()


def test_step_before_reset_raises() -> None:
    e = TabletopEnv()
    with pytest.raises(InvalidInputError, match="reset"):
        e.step(HOME_ACTION)
    with pytest.raises(InvalidInputError, match="reset"):
        e.render()


@pytest.mark.parametrize(
    ("action", "pattern"),
    [
        (HOME_QPOS, r"shape \(7,\)"),
        (np.r_[HOME_ACTION, 0.0], r"shape \(7,\)"),
        (np.zeros((1, 7)), r"shape \(7,\)"),
        (np.r_[np.nan, HOME_ACTION[1:]], "finite"),
        (np.r_[HOME_QPOS[:6], np.inf], "finite"),
        (np.r_[HOME_QPOS[:2], 4.0, HOME_QPOS[3:], 0.0], r"action\[2\] \(joint 2\)"),
        (np.r_[-7.0, HOME_QPOS[1:], 0.0], r"action\[0\] \(joint 0\)"),
        (np.r_[HOME_QPOS, 1.5], r"action\[6\] \(gripper command\) = 1\.5"),
        (np.r_[HOME_QPOS, -0.1], r"gripper command"),
    ],
)
def test_step_rejects_invalid_actions_naming_the_problem(
    env: TabletopEnv, action: np.ndarray, pattern: str
) -> None:
    env.reset(seed=1)
    before = env.world.data.qpos.copy()  # type: ignore[union-attr]
    with pytest.raises(ValueError, match=pattern):
        env.step(action)
    np.testing.assert_array_equal(env.world.data.qpos, before)  # type: ignore[union-attr]
    assert env.steps == 0


def test_validate_action_accepts_the_limits_and_lists() -> None:
    np.testing.assert_array_equal(validate_action(ACTION_HIGH), ACTION_HIGH)
    np.testing.assert_array_equal(validate_action(ACTION_LOW), ACTION_LOW)
    assert validate_action(list(HOME_ACTION)).dtype == np.float64


def test_step_holds_still_and_counts_steps(env: TabletopEnv) -> None:
    obs, _ = env.reset(seed=2)
    for k in range(1, 4):
        obs, reward, terminated, truncated, info = env.step(HOME_ACTION)
        assert info["steps"] == k
        assert (reward, terminated, truncated) == (0.0, False, False)
    np.testing.assert_allclose(obs[:6], HOME_QPOS, atol=1e-2)
    assert env.world.data.time == pytest.approx(0.15)  # type: ignore[union-attr]


def _wrist_after(env: TabletopEnv, push: Push | None, steps: int = 6) -> np.ndarray:
    env.reset(seed=4)
    if push is not None:
        env.push(push)
    for _ in range(steps):
        env.step(HOME_ACTION)
    w = env.world
    assert w is not None
    return w.data.xpos[w.wrist_body].copy()


def test_push_changes_the_trajectory(env: TabletopEnv) -> None:
    still_a = _wrist_after(env, None)
    still_b = _wrist_after(env, None)
    pushed = _wrist_after(env, Push())
    np.testing.assert_array_equal(still_a, still_b)  # without a push: bitwise the same
    assert np.linalg.norm(pushed - still_a) > 1e-5
    strong = _wrist_after(env, Push(force=200.0))
    assert np.linalg.norm(strong - still_a) > np.linalg.norm(pushed - still_a)


def test_push_is_applied_for_its_duration_then_cleared(env: TabletopEnv) -> None:
    env.reset(seed=4)
    w = env.world
    assert w is not None
    wrench = env.push(Push(force=30.0, duration=0.2))  # 4 control steps
    assert np.linalg.norm(wrench[:2]) == pytest.approx(30.0) and wrench[2] == 0.0
    for _ in range(3):
        env.step(HOME_ACTION)
        np.testing.assert_array_equal(w.data.xfrc_applied[w.wrist_body], wrench)
    env.step(HOME_ACTION)
    np.testing.assert_array_equal(w.data.xfrc_applied[w.wrist_body], 0.0)


def test_push_direction_is_reproducible_per_scene(env: TabletopEnv) -> None:
    env.reset(seed=4)
    first = env.push()
    env.reset(seed=4)
    np.testing.assert_array_equal(env.push(), first)
    env.reset(seed=5)
    assert not np.array_equal(env.push(), first)


def test_blowup_terminates_the_episode_and_further_steps_raise(env: TabletopEnv) -> None:
    env.reset(seed=6)
    w = env.world
    assert w is not None
    w.data.qvel[w.arm_dof_adr[0]] = 1e6
    _, reward, terminated, truncated, info = env.step(HOME_ACTION)
    assert terminated and not truncated and reward == 0.0
    assert info["status"] == "blowup"
    assert "blow-up" in info["error"]
    with pytest.raises(InvalidInputError, match="blowup"):
        env.step(HOME_ACTION)
    env.reset(seed=6)  # a reset starts a fresh episode
    assert env.step(HOME_ACTION)[4]["status"] == "ok"


def test_nan_velocity_terminates_the_episode(env: TabletopEnv) -> None:
    env.reset(seed=6)
    w = env.world
    assert w is not None
    w.data.qvel[w.arm_dof_adr[1]] = np.nan
    _, _, terminated, _, info = env.step(HOME_ACTION)
    assert terminated and info["status"] == "blowup"


def test_episode_truncates_at_max_steps() -> None:
    e = TabletopEnv(EnvConfig(max_steps=3), render_mode=None)
    try:
        e.reset(seed=0)
        flags = [e.step(HOME_ACTION)[3] for _ in range(3)]
        assert flags == [False, False, True]
        assert e.status == "timeout"
        with pytest.raises(InvalidInputError, match="timeout"):
            e.step(HOME_ACTION)
    finally:
        e.close()


def test_heldout_lighting_changes_the_image_not_the_scene() -> None:
    images = []
    for lighting in (None, "heldout"):
        e = TabletopEnv(EnvConfig(lighting=lighting))
        try:
            obs, info = e.reset(seed=12)
            images.append((obs, info["image"], e.world.scene))  # type: ignore[union-attr]
        finally:
            e.close()
    (obs_a, img_a, scene_a), (obs_b, img_b, scene_b) = images
    assert scene_a == scene_b
    np.testing.assert_array_equal(obs_a, obs_b)
    assert np.abs(img_a.astype(int) - img_b.astype(int)).mean() > 2.0


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [({"lighting": "night"}, "lighting"), ({"max_steps": 0}, "max_steps")],
)
def test_env_config_rejects_invalid_settings(kwargs: dict[str, object], pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        EnvConfig(**kwargs)  # type: ignore[arg-type]


def test_unknown_render_mode_is_rejected() -> None:
    with pytest.raises(ValueError, match="render_mode"):
        TabletopEnv(render_mode="human")
