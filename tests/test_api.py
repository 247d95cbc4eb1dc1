"""The public Python API: `import langpolicy` stays light (no torch, no MuJoCo) and every
exported name resolves; the docstring examples hold; load_policy() is the shipped policy
with its checkpoint's step limits; perception needs no target id; a sentence is grounded or
refused without a physics step; the README's Python quickstart runs as written."""

from __future__ import annotations

import doctest
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from safetensors import safe_open

import langpolicy
from langpolicy import api, environ, provenance
from langpolicy.errors import LangPolicyError
from langpolicy.sim.env import TabletopEnv

ROOT = Path(__file__).resolve().parents[1]


def test_importing_langpolicy_loads_neither_torch_nor_mujoco() -> None:
    code = "import sys, langpolicy; print('torch' in sys.modules, 'mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_every_exported_name_resolves() -> None:
    for name in langpolicy.__all__:
        assert getattr(langpolicy, name) is not None, name
    assert set(langpolicy.__all__) <= set(dir(langpolicy))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = langpolicy.nope  # type: ignore[attr-defined]


@pytest.mark.parametrize("module", [langpolicy, api, environ, provenance], ids=lambda m: m.__name__)
def test_the_docstring_examples_hold(module: object) -> None:
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)  # type: ignore[arg-type]
    assert result.failed == 0 and result.attempted > 0


def test_load_policy_without_argument_is_the_shipped_one_with_its_step_limits() -> None:
    with safe_open(str(langpolicy.SHIPPED_POLICY), framework="pt") as fh:
        extra = json.loads(fh.metadata()["extra"])
    policy = langpolicy.load_policy()
    cfg = api._runner_config(policy)
    assert (cfg.max_pick_steps, cfg.max_pour_steps) == (
        extra["max_pick_steps"],
        extra["max_pour_steps"],
    )


def test_a_detector_file_given_as_the_policy_says_so() -> None:
    with pytest.raises(LangPolicyError, match="is a detector file, not a policy file"):
        langpolicy.load_policy(langpolicy.SHIPPED_DETECTOR)


@pytest.mark.parametrize("name", ["detector", "oracle"])
def test_candidates_need_no_target_id(name: str) -> None:
    env = langpolicy.make_env(7)
    slots = langpolicy.make_perception(name, seed=7).candidates(env)
    scene_ids = set(langpolicy.make_scene(7).ids)
    seen = {i for i, m in zip(slots.ids, slots.mask, strict=True) if m}
    env.close()
    assert seen and seen <= scene_ids


def test_grounding_an_unknown_subtask_or_empty_sentence_is_a_clear_error() -> None:
    with pytest.raises(LangPolicyError, match=r"pick.*pour"):
        langpolicy.ground("pick up the cup", seed=7, subtask="lift")  # type: ignore[arg-type]
    with pytest.raises(LangPolicyError, match="empty"):
        langpolicy.ground("  ", seed=7)


def test_a_sentence_that_fits_nothing_is_refused_before_any_physics_step(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def no_step(*_: object, **__: object) -> None:
        raise AssertionError("the physics was stepped")

    monkeypatch.setattr(TabletopEnv, "step", no_step)
    episode = langpolicy.run_episode("pick up the purple cup", seed=7, perception="oracle")
    assert episode.status == "refused" and not episode.pick_success
    assert episode.grounding["pick"]["status"] == "no_match"


def readme_python() -> str:
    """The README's first ```python block: the quickstart."""
    text = (ROOT / "README.md").read_text()
    found = re.search(r"```python\n(.*?)```", text, re.DOTALL)
    assert found, "README.md has no python block"
    return found.group(1)


def test_the_readme_python_quickstart_runs_as_written(capsys: pytest.CaptureFixture[str]) -> None:
    code = readme_python()
    assert "langpolicy.run_episode(" in code  # the quickstart, not another block
    exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "ok cup-green"  # what the README's comment says it prints
    assert lines[1] in {"True True", "True False", "False False"}
