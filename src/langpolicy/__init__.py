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
    "Policy": "langpolicy.evaluate.protocol",
    "Action": "langpolicy.evaluate.protocol",
    "ModulePolicy": "langpolicy.evaluate.protocol",
    "make_policy": "langpolicy.evaluate.protocol",
    "PickPourEnv": "langpolicy.data.task_env",
    "CandidateObservation": "langpolicy.evaluate.candidate_observation",
    "register_envs": "langpolicy.sim.registration",
}
"""Public name -> the module that defines it, imported on first use."""

__all__ = [
    "SHIPPED_DETECTOR",
    "SHIPPED_GROUNDER",
    "SHIPPED_POLICY",
    "Action",
    "CandidateObservation",
    "EpisodeOutcome",
    "Grounding",
    "LangPolicyError",
    "ModulePolicy",
    "PickPourEnv",
    "Policy",
    "__version__",
    "evaluate",
    "ground",
    "load_detector",
    "load_grounder",
    "load_policy",
    "make_env",
    "make_perception",
    "make_policy",
    "make_scene",
    "register_envs",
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
    from langpolicy.data.task_env import PickPourEnv
    from langpolicy.errors import LangPolicyError
    from langpolicy.evaluate.candidate_observation import CandidateObservation
    from langpolicy.evaluate.protocol import Action, ModulePolicy, Policy, make_policy
    from langpolicy.evaluate.runner import EpisodeOutcome
    from langpolicy.grounding.parser import load_grounder
    from langpolicy.grounding.resolve import Grounding
    from langpolicy.perception.detector import load_detector
    from langpolicy.shipped import SHIPPED_DETECTOR, SHIPPED_GROUNDER, SHIPPED_POLICY
    from langpolicy.sim.registration import register_envs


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
