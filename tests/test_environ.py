"""langpolicy leaves the process environment as it found it: preserved_environ undoes
additions, changes and removals and never overrides a caller's value; importing langpolicy,
loading the policy, detector, grounder and word encoder, and rendering the env (whose
libraries write MUJOCO_GL, PYOPENGL_PLATFORM, PYGAME_HIDE_SUPPORT_PROMPT and
TORCHINDUCTOR_CACHE_DIR on their way) change nothing, in a fresh process."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from langpolicy.environ import preserved_environ

CHILD = """
import json, os
before = dict(os.environ)
import langpolicy
langpolicy.load_policy()
langpolicy.load_detector()
langpolicy.load_grounder()
from langpolicy.lang.encoders import minilm_word_vectors
assert minilm_word_vectors(["cup"]).shape == (1, 384)
env = langpolicy.make_env(1000001)
assert env.render().std() > 0  # EGL rendering works with MUJOCO_GL put back
env.close()
after = dict(os.environ)
print(json.dumps({k: [before.get(k), after.get(k)] for k in set(before) | set(after)
                  if before.get(k) != after.get(k)}))
"""


def test_additions_changes_and_removals_are_undone(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LP_KEEP", "mine")
    monkeypatch.setenv("LP_GONE", "was here")
    monkeypatch.delenv("LP_NEW", raising=False)
    before = dict(os.environ)
    with preserved_environ(LP_KEEP="theirs", LP_DEFAULT="d"):
        assert os.environ["LP_KEEP"] == "mine"  # a caller's value is never overridden
        assert os.environ["LP_DEFAULT"] == "d"
        os.environ["LP_NEW"] = "1"
        os.environ["LP_KEEP"] = "changed"
        del os.environ["LP_GONE"]
    assert dict(os.environ) == before


def test_an_error_inside_still_restores() -> None:
    before = dict(os.environ)
    with pytest.raises(RuntimeError), preserved_environ(LP_DEFAULT="d"):
        os.environ["LP_NEW"] = "1"
        raise RuntimeError("boom")
    assert dict(os.environ) == before


def test_importing_and_loading_everything_changes_no_variable() -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    done = subprocess.run(
        [sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.strip().splitlines()[-1]) == {}
