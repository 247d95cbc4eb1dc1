"""The runner with other kinds of policy (evaluate/runner.py, fakes): a plain `Policy`
without attention attends to nothing and its observer gets uniform attention, a
`PolicyModule` is done when its phase reaches phi_done, and sentences grounded to a detection
of no scene object, or naming another bowl, are judged as the grounding says."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from torch import nn

from evaluate.fakes import FakeEnv, FakeGrounder, FakePerception, FakePolicy, belief
from evaluate.runner_cases import GROUNDER, PICK_TEXT, POUR_TEXT, _run
from langpolicy.evaluate.runner import RunnerConfig, run_episode
from langpolicy.policy.base import ActOutput, PolicyModule
from langpolicy.sim.scene import Scene, sample_scene


class _Plain:
    """A protocol policy with neither `attention` nor `has_attention`."""

    def reset(self, instruction: str, observation: Any) -> None:
        pass

    def act(self, observation: Any) -> Any:
        from langpolicy.evaluate.protocol import Action

        return Action(np.full(7, 0.5), True)


class _Attending(_Plain):
    def __init__(self) -> None:
        self.attention = {"cup-red": 0.2, "bowl-small-square-yellow": 0.8}


def test_a_policy_without_attention_attends_to_nothing(scene: Scene) -> None:
    out = _run(scene, _Plain(), FakeEnv())  # type: ignore[arg-type]
    assert out.pick.attention == {} and out.pick.attended == ""
    attending = _run(scene, _Attending(), FakeEnv())  # type: ignore[arg-type]
    assert attending.pick.attended == "bowl-small-square-yellow"  # has_attention by default


def test_an_observer_of_a_plain_policy_gets_its_target_and_uniform_attention(scene: Scene) -> None:
    outs: list[Any] = []
    _run(scene, _Plain(), FakeEnv(), observer=lambda n, e, o, s: outs.append(o))  # type: ignore[arg-type]
    first = outs[0]
    np.testing.assert_array_equal(first.target, np.full(7, 0.5))
    np.testing.assert_array_equal(first.trajectory, np.full((1, 7), 0.5))
    np.testing.assert_allclose(first.attention, [1 / 3] * 3 + [0.0] * 3)
    assert first.phi == 1.0


class _Module(PolicyModule):
    """A PolicyModule whose phase rises 0.9499 -> 0.95 on the `edge`-th act."""

    def __init__(self, edge: int) -> None:
        nn.Module.__init__(self)
        self.edge, self.k, self.outputs = edge, 0, []

    def reset(self, features: Any, mask: Any, sentence: str, state: Any) -> np.ndarray:
        self.k = 0
        return np.array([0.6, 0.4, 0.0, 0.0, 0.0, 0.0])

    def act(self, state: Any, horizon: int = 20) -> ActOutput:
        self.k += 1
        phi = 0.95 if self.k >= self.edge else 0.9499
        out = ActOutput(np.asarray(state) + 0.01, np.zeros(6), phi, np.zeros((1, 7)))
        self.outputs.append(out)
        return out


@pytest.mark.parametrize(("phi_done", "steps"), [(0.95, 3), (0.9501, 5)])
def test_a_policy_module_is_done_when_its_phase_reaches_phi_done(
    scene: Scene, phi_done: float, steps: int
) -> None:
    module = _Module(edge=3)
    seen: list[Any] = []
    cfg = RunnerConfig(max_pick_steps=5, max_pour_steps=5, phi_done=phi_done, grounding="off")
    out = run_episode(module, scene, FakePerception(), cfg=cfg, env=FakeEnv(),  # type: ignore[arg-type]
                      observer=lambda n, e, o, s: seen.append(o))  # fmt: skip
    assert out.pick.steps == steps and out.pick.timed_out is (steps == 5)
    assert out.pick.attention == {"cup-red": 0.6, "cup-blue": 0.4, "bowl-small-square-yellow": 0.0}
    assert out.pick.attended == "cup-red"
    assert seen[:steps] == module.outputs[:steps]  # the module's own outputs, not rebuilt


def test_a_sentence_grounded_to_a_detection_of_no_scene_object_keeps_the_seeds_target(
    scene: Scene,
) -> None:
    """The green cup is a detection that matches no object: it cannot be judged against."""
    perception = FakePerception(extra=("unmatched:cup-green",))
    texts = {"pick_text": "grab the green cup", "pour_text": POUR_TEXT}
    policy = FakePolicy({"pick": 1, "pour": 1})
    out = _run(scene, policy, FakeEnv(), grounding="instruction", perception=perception, **texts)
    assert out.grounding["pick"]["target"] == "unmatched:cup-green" and out.status == "ok"
    assert out.cup == scene.task.cup
    blue = "pour it into the blue bowl"
    grounder = FakeGrounder({PICK_TEXT: GROUNDER.table[PICK_TEXT],
                             blue: belief(blue, kind="bowl", color="blue")})  # fmt: skip
    bowl = _run(scene, policy, FakeEnv(), grounding="check", grounder=grounder,
                perception=FakePerception(extra=("unmatched:bowl-large-round-blue",)),
                pick_text=PICK_TEXT, pour_text=blue)  # fmt: skip
    assert bowl.grounding["pour"]["target"] == "unmatched:bowl-large-round-blue"
    assert bowl.bowl == scene.task.bowl
    assert out.cup == scene.task.cup and out.bowl == scene.task.bowl
    assert perception.targets[1] == scene.task.cup


def test_a_pour_sentence_naming_another_bowl_is_judged_against_that_bowl() -> None:
    scene = sample_scene(1_000_003)  # the task's bowl is the pink one; a green one stands by
    assert scene.task.bowl == "bowl-small-square-pink" and "bowl-small-round-green" in scene.ids
    text = "pour a little into the green bowl"
    grounder = FakeGrounder({text: belief(text, kind="bowl", color="green", quantity="some"),
                             PICK_TEXT: belief(PICK_TEXT, kind="cup")})  # fmt: skip
    out = _run(scene, FakePolicy({"pick": 1, "pour": 1}), FakeEnv(), grounding="check",
               pick_text=PICK_TEXT, pour_text=text, grounder=grounder)  # fmt: skip
    assert (out.cup, out.bowl, out.quantity) == ("cup-red", "bowl-small-round-green", "some")
