"""The fixed inputs of the golden-master pin (test_pinned_actions.py) and the function that
turns a policy into the numbers it pins; shared by the test and by data/record_pins.py.

Three scenes with oracle-style candidates ([class / 22, x0, y0, x1, y1]), one sentence per
sub-task and a fixed sequence of robot states fed in place of the simulator (no physics).
The shipped ensemble runs them through its batched step; each member runs them alone too,
so both run-time paths are pinned. Seeded, untrained policies of the other variants pin
the training losses (all steps and sampled steps) and the FF-step run time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from langpolicy.policy import batch as K
from langpolicy.policy.base import PolicyModule
from langpolicy.policy.checkpoint import load_policy
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.ensemble import EnsemblePolicy
from langpolicy.policy.language import WordTable
from langpolicy.policy.losses import sample_loss_steps
from langpolicy.policy.variants import build_policy

from .conftest import VOCAB, make_batch

STEPS = 12
"""Control steps per sub-task: enough for the phase floor and ceiling to act."""
START = np.array([0.0, -0.6, 0.0, -2.0, 0.0, 1.5, 0.0])
"""A start pose near the expert's (rad; gripper open)."""


@dataclass(frozen=True)
class Scene:
    features: np.ndarray  # (C, 5)
    mask: np.ndarray  # (C,)
    sentences: tuple[str, str]  # pick, pour
    reduced_bank: bool = False
    """Drop the bank's sentences holding the scene's words first, so that the snap runs."""


def _box(cls: int, x: float, y: float, size: float) -> list[float]:
    return [cls / 22.0, x - size, y - size, x + size, y + size]


CLASSES = range(2, 8)
SCENES: tuple[Scene, ...] = (
    Scene(
        np.array(
            [_box(3, 0.30, 0.40, 0.04), _box(11, 0.55, 0.35, 0.06), _box(7, 0.70, 0.60, 0.05)]
            + [[0.0] * 5] * 3,
            dtype=np.float32,
        ),
        np.array([True, True, True, False, False, False]),
        ("pick up the red cup", "pour all of it into the green bowl"),
    ),
    Scene(
        np.array(
            [
                _box(c, 0.2 + 0.12 * i, 0.3 + 0.07 * (i % 3), 0.05)
                for i, c in enumerate(range(2, 8))
            ],
            dtype=np.float32,
        ),
        np.ones(6, dtype=bool),
        ("grasp the mug", "add a portion to the tub that is crimson"),
    ),
    Scene(
        np.array(
            [_box(14, 0.45, 0.50, 0.07), _box(1, 0.25, 0.62, 0.04)] + [[0.0] * 5] * 4,
            dtype=np.float32,
        ),
        np.array([True, True, False, False, False, False]),
        ("lift the azure beaker", "sprinkle a pinch into the cobalt basin"),
        reduced_bank=True,
    ),
)

TRAINED_SENTENCES = ("pick up the red cup", "pour some into the green bowl")
"""The untrained policies' sentences (their words are conftest.VOCAB's)."""


def states(start: np.ndarray, k: int) -> np.ndarray:
    """(STEPS, 7): the states fed to act(), a smooth sweep away from `start`."""
    t = np.arange(1, STEPS + 1)[:, None] / STEPS
    sweep = np.array([0.3, 0.25, -0.2, 0.35, 0.1, -0.3, 0.0]) * (1 + 0.5 * k)
    out = start + t * sweep + 0.01 * np.sin(7.0 * t + k)
    out[:, 6] = 1.0 if k % 2 else 0.0  # the gripper: open to pick, closed to pour
    return out


def rollout(policy: PolicyModule, scene: Scene, prefix: str) -> dict[str, list[float]]:
    """Pick then pour of one scene: the attention at each reset; target, phi and attention
    of every step; the predicted trajectory of the last one."""
    out: dict[str, list[float]] = {}
    state = START
    for k, sentence in enumerate(scene.sentences):
        key = f"{prefix}/{k}"
        out[f"{key}/reset_attention"] = policy.reset(
            scene.features, scene.mask, sentence, state
        ).tolist()
        rows = [policy.act(s) for s in states(state, k)]
        out[f"{key}/targets"] = np.stack([r.target for r in rows]).ravel().tolist()
        out[f"{key}/phi"] = [r.phi for r in rows]
        out[f"{key}/attention"] = np.stack([r.attention for r in rows]).ravel().tolist()
        out[f"{key}/trajectory"] = rows[-1].trajectory.ravel().tolist()
        state = states(state, k)[-1]
    return out


def shipped_actions() -> dict[str, list[float]]:
    """The shipped ensemble, batched, and each of its members alone, on SCENES."""
    policy = load_policy()
    assert isinstance(policy, EnsemblePolicy)
    out: dict[str, list[float]] = {}
    for i, scene in enumerate(SCENES):
        if scene.reduced_bank:
            words = {"azure", "beaker", "cobalt", "basin"}
            keep = [s for s in policy.bank.sentences if not words & set(s.split())]
            policy.set_sentence_bank(keep)
        out |= rollout(policy, scene, f"shipped/{i}")
        for j, member in enumerate(policy.policies()):
            out |= rollout(member, scene, f"member{j}/{i}")
    return out


def untrained(variant: str, seed: int = 0) -> PolicyModule:
    torch.manual_seed(seed)
    cfg = PolicyConfig(encoder="trainable", variant=variant, target="commands")
    policy = build_policy(cfg, WordTable.build("trainable", VOCAB, dim=16))
    policy.normalizer.fit(np.random.default_rng(seed).random((50, 7)) * 2 - 1)
    return policy


VARIANTS = ("ours", "ff-step", "loss-trajectory-only", "rnn-controller", "ff-attention")


def training_losses() -> dict[str, list[float]]:
    """Every info value of forward() on a fixed batch, all steps and 5 sampled steps, for
    seeded untrained policies; and the norm of their parameters' gradient."""
    out: dict[str, list[float]] = {}
    batch = make_batch(b=4, t=30, seed=3)
    batch[K.COMMANDS] = batch[K.STATES] + 0.01
    sampled = dict(batch)
    sampled[K.LOSS_STEPS] = sample_loss_steps(batch[K.LENGTH], 5, torch.Generator().manual_seed(1))
    for variant in VARIANTS:
        for name, b in (("all", batch), ("sampled", sampled)):
            if name == "sampled" and variant not in ("ours", "ff-step"):
                continue
            policy = untrained(variant)
            loss, info = policy(b)
            loss.backward()
            grads = [p.grad for p in policy.parameters() if p.grad is not None]
            out |= {f"loss/{variant}/{name}/{k}": [v] for k, v in info.items()}
            out[f"grad/{variant}/{name}"] = [float(torch.cat([g.ravel() for g in grads]).norm())]
    return out


def ff_step_actions() -> dict[str, list[float]]:
    """A seeded FF-step policy's run time (its phase floor included) on the first scene."""
    policy = untrained("ff-step").eval()
    scene = Scene(SCENES[0].features, SCENES[0].mask, TRAINED_SENTENCES)
    return rollout(policy, scene, "ff-step/0")


def pinned() -> dict[str, list[float]]:
    return shipped_actions() | training_losses() | ff_step_actions()
