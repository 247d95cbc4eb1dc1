"""The run time of a recurrent policy: what lives between `reset` and `act`.

`start_subtask` turns a sub-task's inputs into its task embedding e, the controller's first
hidden state and the attention (with the run-time deviations `commit_attention` and
`snap_sentence`). `RecurrentRuntime` keeps them, with the phase and its bounds
(policy.phase), and runs one control step of M policies at a time from a controller's
`Cell`: ours (M = 1), the FF-step ablation (M = 1) and an ensemble of ours (M members
stacked, policy.stacked).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch
import torch.nn.functional as F

from langpolicy.errors import InvalidInputError
from langpolicy.policy.attention import SemanticModel, SemanticModule
from langpolicy.policy.base import check_candidates, check_state
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.language import WordTable
from langpolicy.policy.normalize import Normalizer
from langpolicy.policy.outputs import Decode
from langpolicy.policy.phase import PhaseBounds
from langpolicy.policy.sentence_bank import SentenceBank

Cell = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], tuple[torch.Tensor, ...]]
"""One control step of M policies: (r (M, D) normalized, hidden, e (M, E)) -> (plan (M, P),
phi (M,), new hidden); the hidden state's layout is the cell's own."""


class _Lift(Protocol):
    def initial_hidden(self, r0: torch.Tensor) -> torch.Tensor: ...


class SemanticPolicy(Protocol):
    """What start_subtask reads: ours' semantic model and a controller with a lift of r_0
    (ours, FF-attention and FF-step)."""

    config: PolicyConfig
    words: WordTable
    normalizer: Normalizer
    bank: SentenceBank
    semantic: SemanticModule

    @property
    def controller(self) -> _Lift: ...

    def encode_features(self, f: torch.Tensor) -> torch.Tensor: ...


@dataclass
class Subtask:
    """The state of M policies within one sub-task."""

    e: torch.Tensor  # (M, E) task embeddings
    hidden: torch.Tensor  # the controller's recurrent state (its cell's layout)
    delta: torch.Tensor  # (M,) delta_phi, from e alone
    attention: np.ndarray  # (C,) what the policy reports
    bounds: PhaseBounds
    phi: torch.Tensor | None = None  # (M,) the last step's phase (None before the first)


@dataclass(frozen=True)
class Step:
    """One control step of M policies, normalized units."""

    target: torch.Tensor  # (M, D) the next target
    phi: torch.Tensor  # (M,) the phase acted on
    trajectory: torch.Tensor  # (M, Q, D) the predicted rest (Q = 1: the next target alone)


class RecurrentRuntime:
    """Holds the Subtask between reset (`start`) and act (`step`)."""

    def __init__(self) -> None:
        self.subtask: Subtask | None = None

    def start(self, subtask: Subtask) -> None:
        self.subtask = subtask

    def current(self) -> Subtask:
        if self.subtask is None:
            raise InvalidInputError("call reset(...) before act(...)")
        return self.subtask

    def step(self, r: torch.Tensor, cell: Cell, decode: Decode | None, horizon: int) -> Step:
        """r (M, D) normalized -> the Step; the phase is bounded (Subtask.bounds) and the
        next target read from the plan at phi + delta_phi (`decode`; None: the plan is the
        next target itself, and there is no look-ahead)."""
        sub = self.current()
        plan, phi, sub.hidden = cell(r, sub.hidden, sub.e)
        phi = sub.bounds(phi, sub.phi, sub.delta)
        sub.phi = phi
        if decode is None:
            return Step(plan, phi, plan.unsqueeze(1))
        nxt = decode((phi + sub.delta).unsqueeze(-1), plan).squeeze(-2)  # (M, D)
        phases = torch.stack(  # (M, Q): phi .. 1
            [torch.linspace(float(p), 1.0, horizon, device=phi.device) for p in phi]
        )
        return Step(nxt, phi, decode(phases, plan))


def bounds_of(policies: list[tuple[PolicyConfig, bool]]) -> PhaseBounds:
    """The PhaseBounds of policies given as (config, monotone_phase)."""
    return PhaseBounds(
        [c.phase_floor for c, _ in policies],
        [c.phase_ceiling for c, _ in policies],
        [m for _, m in policies],
    )


def start_subtask(
    policy: SemanticPolicy,
    features: np.ndarray,
    candidate_mask: np.ndarray,
    sentence: str,
    state: np.ndarray,
    choice: int | None = None,
) -> tuple[torch.Tensor, torch.Tensor, np.ndarray]:
    """The semantic model's task embedding e (1, E), the controller's first hidden state
    (from the start state r_0) and the attention (C,). `choice` (with
    `config.commit_attention`): the candidate e' reads instead of the most attended one."""
    f, m = check_candidates(features, candidate_mask)
    dev = policy.normalizer.low.device  # the policy's device (--device)
    ids, wmask = (t.to(dev) for t in policy.words.ids([sentence], extend=True, warn=True))
    words = policy.words(ids)  # (1, L, d)
    feats = policy.encode_features(torch.as_tensor(f, device=dev).unsqueeze(0))  # (1, C, F)
    cmask = torch.as_tensor(m, device=dev).unsqueeze(0)  # (1, C)
    sem = policy.semantic
    cfg = policy.config
    if cfg.semantic_settings:  # deviations at run time: see PolicyConfig
        if not isinstance(sem, SemanticModel):
            raise InvalidInputError(
                f"{' and '.join(cfg.semantic_settings)} need the paper's semantic model; "
                f"variant {cfg.variant!r} has {type(sem).__name__}"
            )
        s = sem.sentence(words, wmask)  # (1, S): the attention reads the sentence's own
        attn, _ = sem.attend(feats, cmask, s)  # (1, C)
        s_e = policy.bank.snap(policy, sentence, s) if cfg.snap_sentence else s
        a_e = committed(attn, cmask, choice) if cfg.commit_attention else attn  # (1, C)
        e = sem.task_embedding(feats, a_e, s_e)
    else:
        e, attn, _ = sem(words, wmask, feats, cmask)
    r0 = policy.normalizer(torch.as_tensor(check_state(state), device=dev).unsqueeze(0))
    return e, policy.controller.initial_hidden(r0), attn[0].cpu().numpy()


def committed(attn: torch.Tensor, cmask: torch.Tensor, choice: int | None = None) -> torch.Tensor:
    """One-hot (1, C) at `choice`, or at the most attended candidate; no candidate at all
    keeps the (all-zero) attention."""
    if not bool(cmask.any()):
        return attn
    idx = int(attn[0].argmax()) if choice is None else choice
    if not 0 <= idx < cmask.shape[1] or not bool(cmask[0, idx]):
        raise InvalidInputError(
            f"choice {idx} is not a candidate; candidates are slots "
            f"{torch.nonzero(cmask[0]).flatten().tolist()}"
        )
    return F.one_hot(torch.tensor([idx]), cmask.shape[1]).to(attn)
