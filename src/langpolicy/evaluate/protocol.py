"""The contract any policy meets to be scored by `langpolicy evaluate`: reset, then act.

A policy is any object with two methods::

    class MyPolicy:
        def reset(self, instruction: str, observation: Observation) -> None:
            ...  # a sub-task starts: read the sentence (and the candidates, the image)

        def act(self, observation: Observation) -> Action:
            return Action(target=next_joints, done=finished)

The runner calls ``reset`` at the start of each sub-task (the pick, then the pour, with no
reset of the scene between them) and ``act`` at every control step (20 Hz) until the policy
says ``done`` or the sub-task's step limit passes; a sub-task that reaches its limit is a
time-out, which counts as a failure. ``act`` may return a bare (7,) array: it then never
says done, and every sub-task times out, so a policy that can finish returns an `Action`.

An observation is a mapping with the keys of the gymnasium env's observation
(`langpolicy/PickPour-v0` with the candidate wrapper), so one policy serves both:

==================  ==============  ============================================================
key                 shape, dtype    meaning
==================  ==============  ============================================================
``state``           (7,) float64    6 joint angles (rad) + gripper command in [0, 1]
``subtask``         int             0: pick, 1: pour
``instruction``     str             the sentence of the current sub-task
``candidates``      (C, 5) float32  per slot: [class index / 22, box x0, y0, x1, y1]
``candidate_mask``  (C,) bool       which slots hold an object
``candidate_ids``   C str           the scene's object id in each slot ("" when empty)
``image``           (H, W, 3) uint8 the camera image the candidates came from (reset only)
==================  ==============  ============================================================

Optionally, a policy that attends to one candidate sets ``attention`` (a mapping from
candidate id to weight) in ``reset``; the metrics then report its attention accuracy. The
shipped policy and the baselines (`langpolicy.policy.variants`) run through this same
contract, by `ModulePolicy`.
"""

from __future__ import annotations

import importlib
import inspect
import json
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Final, Protocol, runtime_checkable

import numpy as np

from langpolicy.constants import N_DOF
from langpolicy.errors import InvalidInputError

if TYPE_CHECKING:
    from langpolicy.data.candidates import CandidateSlots
    from langpolicy.policy.base import ActOutput, PolicyModule

Observation = Mapping[str, Any]
"""What a policy is given; the keys are in the module's docstring."""
SUBTASKS: Final[tuple[str, ...]] = ("pick", "pour")
REQUIRED: Final[tuple[str, ...]] = ("reset", "act")
"""The methods a policy must have."""


@dataclass(frozen=True)
class Action:
    """One control step's command."""

    target: np.ndarray
    """(7,) the next joint targets (rad) + gripper command in [0, 1] (> 0.5 closes);
    clipped to the joint limits by the runner."""
    done: bool = False
    """The policy has finished the current sub-task: the runner moves on."""


@runtime_checkable
class Policy(Protocol):
    """What `langpolicy evaluate --policy` and `run_episode` call."""

    def reset(self, instruction: str, observation: Observation) -> None: ...

    def act(self, observation: Observation) -> Action | np.ndarray: ...


def observation(
    state: np.ndarray,
    subtask: str,
    instruction: str,
    slots: CandidateSlots,
    image: np.ndarray | None = None,
) -> dict[str, Any]:
    """The observation mapping the runner gives a policy (keys in the module docstring)."""
    obs: dict[str, Any] = {
        "state": np.asarray(state, dtype=np.float64),
        "subtask": SUBTASKS.index(subtask),
        "instruction": instruction,
        "candidates": slots.features,
        "candidate_mask": slots.mask,
        "candidate_ids": tuple(slots.ids),
    }
    if image is not None:
        obs["image"] = image
    return obs


def as_action(value: object) -> Action:
    """An Action from what `act` returned (an Action or a (7,) array), or a clear error."""
    if isinstance(value, Action):
        return value
    try:
        target = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        target = np.zeros(0)
    if target.shape != (N_DOF,):
        raise InvalidInputError(
            f"act() must return an Action or a ({N_DOF},) array of joint targets + gripper, "
            f"got {type(value).__name__} {getattr(target, 'shape', '')}"
        )
    return Action(target)


class ModulePolicy:
    """A langpolicy `PolicyModule` (the shipped policy, a variant) behind the protocol: its
    phase phi says done at `phi_done`, its attention becomes `attention`."""

    def __init__(self, module: PolicyModule, phi_done: float) -> None:
        self.module = module
        self.phi_done = phi_done
        self.has_attention = module.has_attention
        self.attention: dict[str, float] = {}
        self.last_output: ActOutput | None = None

    def reset(self, instruction: str, observation: Observation) -> None:
        mask = observation["candidate_mask"]
        attn = self.module.reset(observation["candidates"], mask, instruction, observation["state"])
        ids = observation["candidate_ids"]
        self.attention = {i: float(a) for i, a, m in zip(ids, attn, mask, strict=True) if m}

    def act(self, observation: Observation) -> Action:
        out = self.module.act(observation["state"])
        self.last_output = out
        return Action(out.target, out.phi >= self.phi_done)


def missing_methods(policy: object) -> list[str]:
    """The protocol's methods `policy` lacks (or has but cannot call)."""
    return [name for name in REQUIRED if not callable(getattr(policy, name, None))]


def parse_policy_args(items: Sequence[str]) -> dict[str, Any]:
    """``["k=v", ...]`` -> keyword arguments; a value that reads as JSON (a number, true,
    false, null, a list) is that value, anything else the string itself."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.isidentifier():
            raise InvalidInputError(
                f"--policy-arg {item!r} must be KEY=VALUE with KEY a Python name, e.g. hidden=64"
            )
        try:
            out[key] = json.loads(raw)
        except ValueError:
            out[key] = raw
    return out


def _import(module_name: str, spec: str) -> Any:
    """Import `module_name` as `python -m` would from the current directory (the directory
    is on the path only during the import)."""
    here = os.getcwd()
    added = here not in sys.path
    if added:
        sys.path.insert(0, here)
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        raise InvalidInputError(
            f"--policy {spec}: no module {err.name!r} (looked in the current directory "
            f"{here} and the installed packages)"
        ) from None
    finally:
        if added:
            sys.path.remove(here)


def load_factory(spec: str) -> Callable[..., Any]:
    """``package.module:factory`` -> the factory, or InvalidInputError saying what is wrong."""
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise InvalidInputError(
            f"--policy {spec!r} must be package.module:factory, e.g. examples.bc_policy:make_policy"
        )
    module = _import(module_name, spec)
    factory: Any = module
    for part in attr.split("."):
        if not hasattr(factory, part):
            names = sorted(n for n in vars(module) if not n.startswith("_"))
            raise InvalidInputError(
                f"--policy {spec}: module {module_name!r} has no attribute {attr!r}; "
                f"it has: {', '.join(names) or 'nothing public'}"
            )
        factory = getattr(factory, part)
    if not callable(factory):
        raise InvalidInputError(
            f"--policy {spec}: {attr!r} is a {type(factory).__name__}, not callable; name a "
            "function or class that returns the policy"
        )
    return factory


def make_policy(spec: str, kwargs: Mapping[str, Any] | None = None) -> Policy:
    """Call the factory that `spec` names with `kwargs`; the policy it returns, checked."""
    factory = load_factory(spec)
    kwargs = dict(kwargs or {})
    try:
        inspect.signature(factory).bind(**kwargs)
    except TypeError as err:
        raise InvalidInputError(
            f"--policy {spec}: the factory does not take {sorted(kwargs)}: {err}"
        ) from None
    except ValueError:
        pass  # no signature to check (a builtin): the call says
    policy = factory(**kwargs)
    missing = missing_methods(policy)
    if missing:
        raise InvalidInputError(
            f"--policy {spec} returned a {type(policy).__name__} that lacks "
            f"{', '.join(f'{m}()' for m in missing)}; a policy needs reset(instruction, "
            "observation) and act(observation) (langpolicy.evaluate.protocol)"
        )
    return policy
