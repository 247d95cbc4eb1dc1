"""EnsemblePolicy: several trained policies acting as one (the mean of their next targets)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from langpolicy.errors import InvalidInputError
from langpolicy.policy.base import ActOutput, PolicyModule, check_state
from langpolicy.policy.language import WordTable
from langpolicy.policy.model import LanguagePolicy
from langpolicy.policy.normalize import Normalizer
from langpolicy.policy.runtime import RecurrentRuntime, Subtask
from langpolicy.policy.sentence_bank import SentenceBank
from langpolicy.policy.stacked import StackedControllers

MIN_MEMBERS = 2


class EnsemblePolicy(PolicyModule):
    """Members trained by the same recipe on the same data, differing in their random
    streams (beyond the paper). Runs of one recipe reach the same validation loss and yet
    differ a lot in closed-loop success (docs/policy.md); their mean is steadier than any.

    Each member keeps its own sub-task state (its attention, e and recurrent state, its
    monotone phase). Per control step the ensemble sends the mean of the members' next
    targets, reports their mean phase (so the stop rule phi >= 0.95 sees the mean) and their
    mean attention, and draws their mean predicted trajectory. ``config``, ``words`` and
    ``normalizer`` are the first member's (for callers that read them); every member uses its
    own. Training goes member by member (`langpolicy policy train`); ``forward`` gives the
    members' mean loss, for validation only.
    """

    def __init__(self, members: Sequence[PolicyModule]) -> None:
        super().__init__()
        if len(members) < MIN_MEMBERS:
            raise InvalidInputError(
                f"an ensemble needs at least {MIN_MEMBERS} policies, got {len(members)}"
            )
        nested = [i for i, m in enumerate(members) if isinstance(m, EnsemblePolicy)]
        if nested:
            raise InvalidInputError(
                f"members {nested} are ensembles themselves; list their members instead"
            )
        self.members = nn.ModuleList(members)
        self.config = members[0].config
        self.has_attention = all(m.has_attention for m in members)
        # the batched path (reset builds it when every member is ours) and its sub-task
        self._stacked: StackedControllers | None = None
        self.runtime = RecurrentRuntime()
        self._attention = np.zeros(0)

    # properties, not attributes: as submodules they would be saved twice
    @property
    def words(self) -> WordTable:  # type: ignore[override]
        return self.policies()[0].words

    @property
    def normalizer(self) -> Normalizer:  # type: ignore[override]
        return self.policies()[0].normalizer

    @property
    def variant(self) -> str:
        return "ensemble"

    @property
    def bank(self) -> SentenceBank:  # type: ignore[override]
        return self.policies()[0].bank

    def set_sentence_bank(self, sentences: Sequence[str]) -> None:
        for m in self.policies():
            m.set_sentence_bank(sentences)

    def policies(self) -> list[PolicyModule]:
        """The members, typed."""
        return [m for m in self.members if isinstance(m, PolicyModule)]

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """The members' mean loss and the mean of each info value they all report."""
        results = [m(batch) for m in self.policies()]
        loss = torch.stack([loss for loss, _ in results]).mean()
        shared = set.intersection(*(set(info) for _, info in results))
        info = {k: float(np.mean([info[k] for _, info in results])) for k in sorted(shared)}
        info["loss"] = float(loss.detach())
        return loss, info

    def reset(
        self, features: np.ndarray, candidate_mask: np.ndarray, sentence: str, state: np.ndarray
    ) -> np.ndarray:
        """Start a sub-task in every member; returns their mean attention (C,)."""
        members = self.policies()
        attention = [m.reset(features, candidate_mask, sentence, state) for m in members]
        self._attention = np.mean(attention, axis=0)
        if self._attention.any() and all(
            m.semantic_runtime and m.config.commit_attention for m in members
        ):
            # every member commits to the candidate of the mean attention, so that no two
            # members head for different objects (each committed to its own at reset)
            choice = int(np.argmax(self._attention))
            for m, a in zip(members, attention, strict=True):
                if int(np.argmax(a)) != choice:
                    m.reset(features, candidate_mask, sentence, state, choice=choice)  # type: ignore[call-arg]
        self._stacked = None
        if all(type(m) is LanguagePolicy for m in members):
            self._stack([m for m in members if isinstance(m, LanguagePolicy)])
        return self._attention.copy()

    def _stack(self, ours: list[LanguagePolicy]) -> None:
        """The batched path's sub-task from the members' (each one's reset just set it);
        stacked afresh per sub-task (cheap), so that it always holds the members' weights."""
        subs = [m.runtime.current() for m in ours]
        with torch.no_grad():
            self._stacked = StackedControllers(ours)
        e = torch.cat([s.e for s in subs])  # (M, E)
        hidden = torch.cat([s.hidden[0] for s in subs])  # (M, H)
        delta = torch.cat([s.delta for s in subs])  # (M,)
        self.runtime.start(Subtask(e, hidden, delta, self._attention, self._stacked.bounds))

    def act(self, state: np.ndarray, horizon: int = 20) -> ActOutput:
        """One step of every member; the mean target (7,), phase, attention, trajectory."""
        if self._stacked is not None:  # all members are ours: one batched step
            return self._stacked_act(state, horizon)
        outs = [m.act(state, horizon) for m in self.policies()]
        rows = {len(o.trajectory) for o in outs}
        if len(rows) != 1:  # members with and without a look-ahead: keep the next targets
            trajectory = np.mean([o.target for o in outs], axis=0)[None]
        else:
            trajectory = np.mean([o.trajectory for o in outs], axis=0)
        return ActOutput(
            target=np.mean([o.target for o in outs], axis=0),
            attention=np.mean([o.attention for o in outs], axis=0),
            phi=float(np.mean([o.phi for o in outs])),
            trajectory=trajectory,
        )

    @torch.no_grad()
    def _stacked_act(self, state: np.ndarray, horizon: int) -> ActOutput:
        assert self._stacked is not None
        norm = self._stacked.normalizer  # each member's, (M, D)
        r = norm(torch.as_tensor(check_state(state)))  # (M, D)
        step = self.runtime.step(r, self._stacked.cell, self._stacked.primitive, horizon)
        trajectory = norm.inverse(step.trajectory.transpose(0, 1)).transpose(0, 1)  # (M, Q, D)
        return ActOutput(
            target=norm.inverse(step.target).mean(0).numpy().astype(np.float64),
            attention=self._attention.copy(),
            phi=float(step.phi.mean()),
            trajectory=trajectory.mean(0).numpy().astype(np.float64),
        )
