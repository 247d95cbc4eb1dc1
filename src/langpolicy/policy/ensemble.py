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
        # sub-task state of the batched path (reset builds it when every member is ours)
        self._stacked: StackedControllers | None = None
        self._attention = np.zeros(0)
        self._e = self._hidden = self._delta = torch.zeros(0)
        self._phi: torch.Tensor | None = None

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
            # stacked afresh per sub-task (cheap), so it always holds the members' weights
            ours = [m for m in members if isinstance(m, LanguagePolicy)]
            e, hidden = [], []
            for m in ours:  # each member's reset just set its e and hidden state
                assert m._e is not None and m._hidden is not None
                e.append(m._e)
                hidden.append(m._hidden[0])
            with torch.no_grad():
                self._stacked = StackedControllers(ours)
                self._e = torch.cat(e)  # (M, E)
                self._hidden = torch.cat(hidden)  # (M, H)
                pairs = zip(ours, e, strict=True)
                self._delta = torch.cat([m.controller.delta_phi(x) for m, x in pairs])  # (M,)
            self._phi = None
        return self._attention.copy()

    def act(self, state: np.ndarray, horizon: int = 20) -> ActOutput:
        """One step of every member; the mean target (7,), phase, attention, trajectory."""
        if self._stacked is not None:  # all members are ours: one batched step
            targets, phi, traj, self._hidden = self._stacked.step(
                torch.as_tensor(check_state(state)),
                self._hidden,
                self._e,
                self._delta,
                self._phi,
                horizon,
            )
            self._phi = phi
            return ActOutput(
                target=targets.mean(0).numpy().astype(np.float64),
                attention=self._attention.copy(),
                phi=float(phi.mean()),
                trajectory=traj.mean(0).numpy().astype(np.float64),
            )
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
