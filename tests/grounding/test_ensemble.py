"""The parser ensemble: its slot distributions are the members' averaged, by hand-computed
cases; it saves and loads with its members; an empty one is refused."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch
from torch import nn

from langpolicy.errors import InvalidInputError
from langpolicy.grounding.parser import ParserEnsemble, load_grounder, save_grounder
from langpolicy.lang.encoders import MINILM_DIM
from langpolicy.lang.slots import SLOT_VALUES, SLOTS


class Fixed(nn.Module):
    """A member that answers the same logits and attention for any input."""

    def __init__(self, logits: list[list[float]], alpha: float) -> None:
        super().__init__()
        self.logits = [torch.tensor([row]) for row in logits]
        self.alpha = alpha

    def forward(
        self, states: torch.Tensor, mask: torch.Tensor
    ) -> tuple[list[torch.Tensor], torch.Tensor]:
        return self.logits, torch.full((1, len(SLOTS), states.shape[1]), self.alpha)


def test_the_ensemble_averages_probabilities_not_logits() -> None:
    # kind has 4 values: member A is sure of "cup" (logits 0 / -inf-ish), member B splits
    # cup and bowl evenly, so the average is cup 0.75, bowl 0.25
    sure = [[0.0, -1e4, -1e4, -1e4]] + [[0.0] * len(SLOT_VALUES[k]) for k in SLOTS[1:]]
    split = [[0.0, 0.0, -1e4, -1e4]] + [[0.0] * len(SLOT_VALUES[k]) for k in SLOTS[1:]]
    ens = ParserEnsemble(2)
    ens.members = nn.ModuleList([Fixed(sure, 0.2), Fixed(split, 0.6)])
    logits, alpha = ens(torch.zeros(1, 3, MINILM_DIM), torch.ones(1, 3, dtype=torch.bool))
    p_kind = torch.softmax(logits[0], -1)[0]
    assert p_kind.tolist() == pytest.approx([0.75, 0.25, 0.0, 0.0], abs=1e-6)
    # a slot both members leave uniform stays uniform
    n = len(SLOT_VALUES["color"])
    assert torch.softmax(logits[1], -1)[0].tolist() == pytest.approx([1 / n] * n)
    assert alpha.shape == (1, len(SLOTS), 3) and float(alpha[0, 0, 0]) == pytest.approx(0.4)
    # logit averaging would give softmax(0, -5000, ...) = cup ~1.0: not what is computed
    assert not math.isclose(float(p_kind[0]), 1.0, abs_tol=1e-3)


def test_one_member_is_that_parser(tmp_path: Path) -> None:
    torch.manual_seed(0)
    ens = ParserEnsemble(1, hidden=8)
    states, mask = torch.randn(2, 5, MINILM_DIM), torch.ones(2, 5, dtype=torch.bool)
    got, _ = ens(states, mask)
    want, _ = ens.members[0](states, mask)
    for g, w in zip(got, want, strict=True):
        assert torch.allclose(torch.softmax(g, -1), torch.softmax(w, -1), atol=1e-6)


def test_an_ensemble_saves_and_loads_with_every_member(tmp_path: Path) -> None:
    torch.manual_seed(1)
    ens = ParserEnsemble(3, hidden=8)
    path = tmp_path / "g.safetensors"
    save_grounder(ens, path, {"note": "test"}, frozenset({"cup"}))
    loaded = load_grounder(path)
    assert isinstance(loaded.net, ParserEnsemble) and len(loaded.net.members) == 3
    states, mask = torch.randn(1, 4, MINILM_DIM), torch.ones(1, 4, dtype=torch.bool)
    with torch.no_grad():
        for a, b in zip(ens(states, mask)[0], loaded.net(states, mask)[0], strict=True):
            assert torch.equal(a, b)


def test_an_ensemble_without_members_is_refused() -> None:
    with pytest.raises(InvalidInputError, match="at least one member"):
        ParserEnsemble(0)


def test_training_makes_one_member_per_seed(tmp_path: Path) -> None:
    from langpolicy.grounding.train import GrounderTrainConfig, train_grounder

    cfg = GrounderTrainConfig(sentences=24, val_sentences=8, epochs=1, hidden=8, seed=5, members=2)
    record = train_grounder(cfg, tmp_path / "g.safetensors", progress=False)
    assert [m["seed"] for m in record["members"]] == [5, 6]
    loaded = load_grounder(tmp_path / "g.safetensors")
    assert len(loaded.net.members) == 2
    # the members drew different corpora and initial weights, so they differ
    a, b = (dict(m.named_parameters())["key.weight"] for m in loaded.net.members)
    assert not torch.equal(a, b)
    with pytest.raises(InvalidInputError, match="members"):
        GrounderTrainConfig(members=0)
