"""langpolicy: language-conditioned imitation learning for robot manipulation.

The public API, imported lazily (``import langpolicy`` loads neither torch nor MuJoCo):

>>> import langpolicy
>>> langpolicy.__version__
'0.1.0'
>>> "run_episode" in langpolicy.__all__
True
"""

from __future__ import annotations

__version__ = "0.1.0"

TYPE_CHECKING = False  # typing.TYPE_CHECKING without importing typing (type checkers know it)

_LAZY: dict[str, str] = {
    "SHIPPED_POLICY": "langpolicy.shipped",
    "SHIPPED_DETECTOR": "langpolicy.shipped",
    "SHIPPED_GROUNDER": "langpolicy.shipped",
    "load_policy": "langpolicy.api",
    "make_scene": "langpolicy.api",
    "make_env": "langpolicy.api",
    "make_perception": "langpolicy.api",
    "ground": "langpolicy.api",
    "run_episode": "langpolicy.api",
    "evaluate": "langpolicy.api",
    "load_detector": "langpolicy.perception.detector",
    "load_grounder": "langpolicy.grounding.parser",
    "EpisodeOutcome": "langpolicy.evaluate.runner",
    "Grounding": "langpolicy.grounding.resolve",
    "LangPolicyError": "langpolicy.errors",
}
"""Public name -> the module that defines it, imported on first use."""

__all__ = [
    "SHIPPED_DETECTOR",
    "SHIPPED_GROUNDER",
    "SHIPPED_POLICY",
    "EpisodeOutcome",
    "Grounding",
    "LangPolicyError",
    "__version__",
    "evaluate",
    "ground",
    "load_detector",
    "load_grounder",
    "load_policy",
    "make_env",
    "make_perception",
    "make_scene",
    "run_episode",
]

if TYPE_CHECKING:
    from langpolicy.api import (
        evaluate,
        ground,
        load_policy,
        make_env,
        make_perception,
        make_scene,
        run_episode,
    )
    from langpolicy.errors import LangPolicyError
    from langpolicy.evaluate.runner import EpisodeOutcome
    from langpolicy.grounding.parser import load_grounder
    from langpolicy.grounding.resolve import Grounding
    from langpolicy.perception.detector import load_detector
    from langpolicy.shipped import SHIPPED_DETECTOR, SHIPPED_GROUNDER, SHIPPED_POLICY


def __getattr__(name: str) -> object:
    import importlib

    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'langpolicy' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # the next lookup is a plain one
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})
