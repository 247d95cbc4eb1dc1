"""The gymnasium task: registered ids that load without torch, check_env clean in each render
mode, the seed's exact scene and sentences, the sparse reward on the detectors' success and
the shaped term's sum, terminated on success and truncated at the step limit."""

from __future__ import annotations

import functools
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from langpolicy.data.task_env import INSTRUCTION_CHARSET, MAX_INSTRUCTION_CHARS, PickPourEnv
from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.runner import generated_texts
from langpolicy.expert.rollout import ExpertEpisode, run_expert
from langpolicy.sim.registration import PICK_ID, PICK_MAX_STEPS, PICK_POUR_ID
from langpolicy.sim.scene import sample_scene

NORMALIZED_HINT = ".*symmetric and normalized space"
"""check_env's advice for Box actions; ours are joint targets in rad (the dataset's unit)."""


def test_make_by_id_registers_without_importing_torch() -> None:
    code = (
        "import sys, gymnasium as gym\n"
        f"env = gym.make('langpolicy.sim.registration:{PICK_POUR_ID}')\n"
        f"pick = gym.make('{PICK_ID}')\n"
        "obs, info = env.reset(seed=1000000)\n"
        "assert isinstance(obs['instruction'], str), obs\n"
        "print(sorted(m for m in ('torch', 'langpolicy.perception') if m in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300
    )
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env_passes_in_each_render_mode(render_mode: str | None) -> None:
    env = gym.make(PICK_ID, render_mode=render_mode)
    assert env.unwrapped.metadata["render_modes"] == ["rgb_array"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any other warning of check_env fails the test
        warnings.filterwarnings("ignore", message=NORMALIZED_HINT)
        check_env(env.unwrapped)
    frame = env.unwrapped.render()
    assert (frame is None) == (render_mode is None)
    env.close()


def test_render_mode_defaults_to_none_and_bad_kwargs_list_the_options() -> None:
    assert PickPourEnv().render_mode is None
    with pytest.raises(InvalidInputError, match=r"'human'.*None, 'rgb_array'"):
        PickPourEnv(render_mode="human")
    with pytest.raises(InvalidInputError, match=r"'dense'.*'sparse', 'shaped'"):
        PickPourEnv(reward="dense")
    with pytest.raises(InvalidInputError, match=r"'pour'.*'pickpour', 'pick'"):
        PickPourEnv(task="pour")


def test_the_same_seed_gives_the_same_scene_and_the_generated_sentences() -> None:
    env = PickPourEnv(image=True)
    obs_a, info_a = env.reset(seed=1_000_003)
    positions_a = env.sim.ground_truth()
    obs_b, info_b = PickPourEnv(image=True).reset(seed=1_000_003)
    assert np.array_equal(obs_a["image"], obs_b["image"])  # the pixels, exactly
    assert np.array_equal(obs_a["state"], obs_b["state"])
    assert info_a["texts"] == info_b["texts"]
    scene = sample_scene(1_000_003)
    assert (info_a["texts"]["pick"], info_a["texts"]["pour"]) == generated_texts(scene)
    assert obs_a["instruction"] == info_a["texts"]["pick"] and obs_a["subtask"] == 0
    assert [o["id"] for o in positions_a] == list(scene.ids)
    env.reset(seed=1_000_004)
    assert env.scene.seed == 1_000_004 and env.scene != scene


def test_given_sentences_must_fit_the_text_space() -> None:
    env = PickPourEnv()
    obs, info = env.reset(seed=1_000_003, options={"pick_text": "Grab the RED cup, please!"})
    assert obs["instruction"] == "Grab the RED cup, please!"
    assert info["texts"]["pour"] == generated_texts(sample_scene(1_000_003))[1]
    assert env.observation_space["instruction"].contains(obs["instruction"])
    with pytest.raises(InvalidInputError, match="not allowed: 'é'"):
        env.reset(seed=1, options={"pick_text": "grab the café cup"})
    with pytest.raises(InvalidInputError, match="1 to 256"):
        env.reset(seed=1, options={"pour_text": "x" * (MAX_INSTRUCTION_CHARS + 1)})
    with pytest.raises(InvalidInputError, match="unknown reset option 'scene'"):
        env.reset(seed=1, options={"scene": None})


def test_every_generated_sentence_fits_the_text_space() -> None:
    space = PickPourEnv().observation_space["instruction"]
    for seed in range(0, 4000, 40):
        for heldout in (False, True):
            for text in generated_texts(sample_scene(seed), heldout):
                assert space.contains(text), text
                assert set(text) <= set(INSTRUCTION_CHARSET)


@functools.cache
def _demo(seed: int) -> ExpertEpisode:
    demo = run_expert(sample_scene(seed), record_images=False)
    assert demo.success
    return demo


def _replay(env: PickPourEnv, seed: int) -> tuple[list[float], list[int], bool, dict]:
    """Send the expert's commands for `seed`; rewards, subtasks seen, terminated, last info."""
    demo = _demo(seed)
    env.reset(seed=seed)
    rewards, subtasks = [], []
    commands = [*demo.pick.commands, *demo.pour.commands]
    hold = [commands[-1]] * 40  # the particles land
    for a in [*commands, *hold]:
        obs, r, terminated, truncated, info = env.step(a)
        rewards.append(r)
        subtasks.append(obs["subtask"])
        assert not truncated
        if terminated:
            return rewards, subtasks, True, info
    return rewards, subtasks, False, info


def test_the_expert_earns_both_sparse_rewards_and_terminates_on_the_pour() -> None:
    env = PickPourEnv()
    rewards, subtasks, terminated, info = _replay(env, 1_000_003)
    assert terminated and info["pour_success"] and info["pick_success"]
    assert sorted(set(rewards)) == [0.0, 1.0] and sum(rewards) == 2.0
    switch = subtasks.index(1)  # the pick's reward comes on the step the instruction changes
    assert rewards[switch] == 1.0 and rewards[-1] == 1.0
    assert info["texts"]["pour"] == generated_texts(sample_scene(1_000_003))[1]


def test_pick_terminates_on_the_pick_and_the_shaped_reward_sums_the_distance_closed() -> None:
    env = PickPourEnv("pick", reward="shaped")
    env.reset(seed=1_000_003)
    start = env._tool_distance()
    rewards, subtasks, terminated, info = _replay(env, 1_000_003)
    assert terminated and info["pick_success"] and set(subtasks) == {0}
    assert sum(rewards) == pytest.approx(1.0 + start - env._tool_distance(), abs=1e-9)


def test_truncated_at_the_step_limit_not_before() -> None:
    env = PickPourEnv("pick")
    obs, _ = env.reset(seed=1_000_003)
    still = obs["state"]
    for step in range(1, PICK_MAX_STEPS + 1):
        _, reward, terminated, truncated, _ = env.step(still)
        assert reward == 0.0 and not terminated
        assert truncated is (step == PICK_MAX_STEPS), step
