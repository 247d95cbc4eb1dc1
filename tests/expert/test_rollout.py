"""The expert's demonstrations: successful, recorded as executed, reproducible, replayable."""

from __future__ import annotations

import numpy as np
import pytest

from langpolicy.constants import IMAGE_HEIGHT, IMAGE_WIDTH, N_DOF
from langpolicy.expert.rollout import ExpertEpisode, replay_states, run_expert
from langpolicy.sim.scene import sample_scene


@pytest.fixture(scope="module")
def episode() -> ExpertEpisode:
    return run_expert(sample_scene(12))


@pytest.mark.parametrize("seed", [3, 8, 21])
def test_expert_succeeds_on_these_seeds(seed: int) -> None:
    ep = run_expert(sample_scene(seed), record_images=False)
    assert ep.status == "ok", ep.error
    assert ep.pick.success and ep.pour.success
    assert ep.particles["in_target"] > 0.5 * ep.particles["left_cup"]


def test_some_pours_clearly_less_than_all_on_the_same_scene() -> None:
    scene = sample_scene(14)
    some = run_expert(scene.with_task(quantity="some"), record_images=False)
    everything = run_expert(scene.with_task(quantity="all"), record_images=False)
    assert some.success and everything.success
    assert 0.2 <= some.poured_fraction <= 0.7
    assert everything.poured_fraction >= 0.9


def test_records_hold_executed_states_and_commands(episode: ExpertEpisode) -> None:
    for sub in (episode.pick, episode.pour):
        assert sub.states.shape == sub.commands.shape == (sub.length, N_DOF)
        assert sub.image is not None and sub.image.shape == (IMAGE_HEIGHT, IMAGE_WIDTH, 3)
        assert {o["id"] for o in sub.objects} == set(episode.scene.ids)
        assert sub.phase[0] == 0.0 and sub.phase[-1] == 1.0
    # Executed states lag the commands (servo tracking): they are not the plan.
    lag = np.abs(episode.pick.states[1:, :6] - episode.pick.commands[:-1, :6]).max()
    assert 0.0 < lag < 0.2
    # The gripper entry of the state is the last command sent.
    np.testing.assert_array_equal(episode.pick.states[1:, 6], episode.pick.commands[:-1, 6])


def test_pour_starts_where_the_pick_ended(episode: ExpertEpisode) -> None:
    assert episode.pick.success
    # The pick ends at the 1 s hold: its last command is the one before the pour's start.
    assert episode.pour.states[0, 6] == 1.0
    step = np.abs(episode.pour.states[0, :6] - episode.pick.states[-1, :6]).max()
    assert step < 0.05


def test_same_seed_gives_the_same_demonstration() -> None:
    a = run_expert(sample_scene(5), record_images=False)
    b = run_expert(sample_scene(5), record_images=False)
    np.testing.assert_array_equal(a.pick.states, b.pick.states)
    np.testing.assert_array_equal(a.pour.commands, b.pour.commands)


def test_replaying_recorded_states_as_targets_keeps_the_success(episode: ExpertEpisode) -> None:
    assert replay_states(episode) == (True, True)
