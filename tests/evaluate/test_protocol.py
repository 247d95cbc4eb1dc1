"""Any policy in `evaluate`: the protocol's adapter keeps the shipped kind's episodes as
they were, a user's policy named by `--policy module:factory` gets every metric the
checkpoint run gets, and each bad spec gets an error that says what is wrong."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from langpolicy.cli import main
from langpolicy.constants import IMAGE_HEIGHT, IMAGE_WIDTH
from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.protocol import (
    Action,
    ModulePolicy,
    as_action,
    load_factory,
    make_policy,
    parse_policy_args,
)
from langpolicy.evaluate.runner import RunnerConfig, run_episode
from langpolicy.perception.oracle import OraclePerception
from langpolicy.policy.checkpoint import save_policy
from langpolicy.sim.scene import sample_scene
from policy.conftest import make_policy as make_module

HOLDER = textwrap.dedent(
    '''
    """A policy of the protocol: holds the start pose, says done after `steps` steps."""
    import numpy as np

    from langpolicy.evaluate.protocol import Action

    SEEN = []

    class Holder:
        def __init__(self, steps):
            self.steps, self.k, self.start = steps, 0, None

        def reset(self, instruction, observation):
            self.k, self.start = 0, np.array(observation["state"])
            slots = zip(observation["candidate_ids"], observation["candidate_mask"])
            ids = [i for i, m in slots if m]
            self.attention = {i: float(i.startswith("cup")) for i in ids}
            SEEN.append((instruction, observation["subtask"], observation["image"].shape))

        def act(self, observation):
            self.k += 1
            return Action(self.start, done=self.k >= self.steps)

    def make(steps=2):
        return Holder(steps)

    class NoAct:
        def reset(self, instruction, observation):
            pass

    NUMBER = 3
    '''
)


@pytest.fixture
def user_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """holder.py in a fresh current directory, as a user's own module would be."""
    (tmp_path / "holder.py").write_text(HOLDER)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delitem(__import__("sys").modules, "holder", raising=False)
    return tmp_path


def _key_paths(d: Any, prefix: str = "") -> set[str]:
    """Every nested key of a JSON object, as dotted paths (lists are leaves)."""
    if not isinstance(d, dict):
        return set()
    out = set()
    for k, v in d.items():
        out.add(prefix + k)
        out |= _key_paths(v, prefix + k + ".")
    return out


def _evaluate(out: Path, *policy: str) -> dict[str, Any]:
    args = ["evaluate", *policy, "--workers", "1", "--out", str(out), "--episodes", "1"]
    assert main([*args, "--perception", "oracle", "--grounding", "off", "--seed", "1000000"]) == 0
    return json.loads((out / "metrics.json").read_text())  # type: ignore[no-any-return]


def test_a_user_policy_gets_every_metric_of_a_checkpoint_run(
    user_module: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = user_module / "tiny.safetensors"
    save_policy(make_module(), model, {"max_pick_steps": 6, "max_pour_steps": 6})
    ours = _evaluate(user_module / "ours", "--model", str(model))
    theirs = _evaluate(user_module / "theirs", "--policy", "holder:make", "--policy-arg", "steps=3")
    args = {"config.policy_args.steps"}  # the factory's own arguments, a user's choice
    assert _key_paths(theirs) - args == _key_paths(ours)
    import holder  # type: ignore[import-not-found]

    episode = json.loads((user_module / "theirs" / "episodes.jsonl").read_text())
    # the policy read each sub-task's sentence, with the first image, and stopped when it said
    seen = holder.SEEN
    assert seen == [
        (episode["pick_text"], 0, (IMAGE_HEIGHT, IMAGE_WIDTH, 3)),
        (episode["pour_text"], 1, (IMAGE_HEIGHT, IMAGE_WIDTH, 3)),
    ]
    assert episode["pick"]["steps"] == episode["pour"]["steps"] == 3
    assert episode["status"] == "ok"  # done, not timed out
    assert episode["pick_attended"].startswith("cup")  # its own attention is reported
    run = json.loads((user_module / "theirs" / "run.json").read_text())["arguments"]
    assert run["policy"] == "holder:make" and run["policy_args"] == {"steps": 3}
    assert run["model"] is None and theirs["config"]["policy_args"] == {"steps": 3}


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("holder", "must be package.module:factory"),
        ("nowhere.at_all:make", "no module 'nowhere'"),
        ("holder:missing", "has no attribute 'missing'; it has: Action, Holder, NUMBER"),
        ("holder:NUMBER", "'NUMBER' is a int, not callable"),
        ("holder:NoAct", "returned a NoAct that lacks act()"),
        ("holder:SEEN.copy", "returned a list that lacks reset(), act()"),
    ],
)
def test_a_bad_policy_spec_says_what_is_wrong(user_module: Path, spec: str, message: str) -> None:
    with pytest.raises(InvalidInputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        make_policy(spec)


def test_a_factory_that_does_not_take_the_args_is_refused(user_module: Path) -> None:
    with pytest.raises(InvalidInputError, match=r"does not take \['width'\]"):
        make_policy("holder:make", {"width": 3})
    assert callable(load_factory("holder:make"))
    assert make_policy("holder:make", {"steps": 4}).steps == 4  # type: ignore[attr-defined]


def test_the_cli_refuses_model_with_policy_and_args_without_policy(
    user_module: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["evaluate", "--out", str(user_module / "o"), "--episodes", "1"]
    assert main([*base, "--model", "x.safetensors", "--policy", "holder:make"]) == 2
    assert "not both" in capsys.readouterr().err
    assert main([*base, "--policy-arg", "steps=3"]) == 2
    assert "--policy-arg needs --policy" in capsys.readouterr().err
    assert main([*base, "--policy", "holder:NoAct"]) == 2
    assert "lacks act()" in capsys.readouterr().err


def test_policy_args_read_json_values_and_keep_other_strings() -> None:
    assert parse_policy_args(["a=3", "b=0.5", "c=true", "d=abc", "e=", "f=[1, 2]"]) == {
        "a": 3, "b": 0.5, "c": True, "d": "abc", "e": "", "f": [1, 2],
    }  # fmt: skip
    for bad in ("steps", "1x=2", "=3"):
        with pytest.raises(InvalidInputError, match="KEY=VALUE"):
            parse_policy_args([bad])


def test_act_may_return_an_action_or_a_seven_vector() -> None:
    a = as_action([0.0] * 7)
    assert a.done is False and a.target.shape == (7,)
    given = Action(np.ones(7), done=True)
    assert as_action(given) is given
    for bad in ([0.0] * 6, "go", None):
        with pytest.raises(InvalidInputError, match=r"must return an Action or a \(7,\) array"):
            as_action(bad)


def test_the_module_adapter_says_done_at_phi_done_and_keeps_the_episode() -> None:
    """The shipped kind through the adapter: the same episode as the module given directly
    (run_episode wraps it), and done exactly from phi >= phi_done."""
    scene = sample_scene(1_000_003)
    cfg = RunnerConfig(max_pick_steps=5, max_pour_steps=5)

    def episode(policy: object) -> dict[str, Any]:
        rng = np.random.default_rng(0)
        return run_episode(policy, scene, OraclePerception(rng), cfg=cfg).to_json(True)  # type: ignore[arg-type]

    assert episode(make_module()) == episode(ModulePolicy(make_module(), cfg.phi_done))
    module = make_module()
    adapter = ModulePolicy(module, 0.5)
    obs = {
        "state": np.zeros(7),
        "candidates": np.zeros((6, 5), np.float32),
        "candidate_mask": np.array([True, True, False, False, False, False]),
        "candidate_ids": ("cup_a", "bowl_b", "", "", "", ""),
    }
    adapter.reset("pick up the red cup", obs)
    assert set(adapter.attention) == {"cup_a", "bowl_b"}
    out = adapter.act(obs)
    assert adapter.last_output is not None
    phi = adapter.last_output.phi
    for threshold, done in ((phi, True), (np.nextafter(phi, 2.0), False)):
        adapter = ModulePolicy(module, float(threshold))
        adapter.reset("pick up the red cup", obs)
        assert adapter.act(obs).done is done
    assert out.target.shape == (7,)


@pytest.mark.parametrize("variant", ["ff-attention", "full-rnn"])
def test_the_baselines_run_through_the_same_protocol(variant: str) -> None:
    """A variant without attention, wrapped like ours, attends to nothing (no accuracy)."""
    import torch

    from langpolicy.policy.config import PolicyConfig
    from langpolicy.policy.language import WordTable
    from langpolicy.policy.variants.registry import build_policy
    from policy.conftest import VOCAB

    torch.manual_seed(0)
    module = build_policy(
        PolicyConfig(variant=variant, encoder="trainable"),
        WordTable.build("trainable", VOCAB, dim=16),
    )
    module.normalizer.fit(np.array([[-1.0] * 6 + [0.0], [1.0] * 6 + [1.0]]))
    cfg = RunnerConfig(max_pick_steps=3, max_pour_steps=3)
    scene = sample_scene(1_000_003)
    out = run_episode(module, scene, OraclePerception(np.random.default_rng(0)), cfg=cfg)
    assert not module.has_attention and out.pick.attended == "" and out.pick.steps <= 3
    assert set(out.pick.attention) == set(scene.ids)  # reported, uniform, not judged
