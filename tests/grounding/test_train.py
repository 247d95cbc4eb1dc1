"""Training the slot parser: the config refuses what cannot train, the corpus alternates pick
and pour, the encoded corpus pads and labels as documented whatever its chunking, accuracy is
the share of rows a fake net gets right, and a tiny training run writes a grounder that loads
back with the epoch of the best validation accuracy."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from langpolicy.errors import InvalidInputError
from langpolicy.grounding.parser import ENCODER_LAYER, load_grounder
from langpolicy.grounding.train import (
    VALIDATION_SEED_OFFSET,
    Encoded,
    GrounderTrainConfig,
    accuracy,
    corpus,
    encode,
    train_grounder,
)
from langpolicy.lang.encoders import minilm_token_states
from langpolicy.lang.slots import SLOT_VALUES, SLOTS, Reference

INT_FIELDS = ("sentences", "val_sentences", "epochs", "batch", "hidden", "members")


@pytest.mark.parametrize("field", INT_FIELDS)
def test_each_count_must_be_a_positive_int(field: str) -> None:
    assert getattr(GrounderTrainConfig(**{field: 1}), field) == 1  # the edge is allowed
    for bad in (0, -1, True, 2.0):
        with pytest.raises(InvalidInputError, match=f"{field} must be a positive int"):
            GrounderTrainConfig(**{field: bad})


def test_the_learning_rate_must_be_positive() -> None:
    assert GrounderTrainConfig(lr=1e-9).lr == 1e-9
    for bad in (0.0, -1e-3, float("nan")):
        with pytest.raises(InvalidInputError, match="lr must be > 0"):
            GrounderTrainConfig(lr=bad)


def test_the_defaults_are_the_documented_recipe() -> None:
    cfg = GrounderTrainConfig()
    assert (cfg.sentences, cfg.val_sentences, cfg.epochs, cfg.batch) == (24_000, 2_000, 6, 64)
    assert (cfg.lr, cfg.hidden, cfg.seed, cfg.members) == (2e-3, 64, 0, 4)


def test_the_corpus_alternates_pick_and_pour_and_is_the_generators() -> None:
    refs = corpus(5, np.random.default_rng(4))
    assert [r.subtask for r in refs] == ["pick", "pour", "pick", "pour", "pick"]
    assert [r.text for r in refs] == [r.text for r in corpus(5, np.random.default_rng(4))]
    assert VALIDATION_SEED_OFFSET == 900_000


def _refs() -> list[Reference]:
    labels = {k: "none" for k in SLOTS}
    return [
        Reference("pick up the red cup", "pick", labels | {"kind": "cup", "color": "red"}),
        Reference("pour all of it", "pour", labels | {"quantity": "all"}),
        Reference(
            "pour some into the small square yellow bowl on the left",
            "pour",
            {"kind": "bowl", "color": "yellow", "size": "small", "shape": "square"}
            | {"quantity": "some", "position": "left", "negated": "none"},
        ),
        Reference(
            "grab the cup that is not blue",
            "pick",
            labels | {"kind": "cup", "color": "blue", "negated": "color"},
        ),
    ]


def test_encoding_masks_and_labels_each_sentence_as_alone_whatever_the_chunks() -> None:
    refs = _refs()
    whole = encode(refs, progress=False)
    chunked = encode(refs, chunk=2, progress=False)  # the longest sentence in the 2nd chunk
    first_width = minilm_token_states([r.text for r in refs[:2]], ENCODER_LAYER)[0].shape[1]
    assert first_width < chunked.states.shape[1] == whole.states.shape[1]
    # a chunk narrower than the corpus is padded with zeros and masked out
    assert not chunked.states[:2, first_width:].any() and not chunked.mask[:2, first_width:].any()
    for enc in (whole, chunked):
        assert enc.states.dtype == torch.float16 and enc.mask.dtype == torch.bool
        assert enc.labels.tolist() == [
            [0, 0, 2, 2, 2, 3, 3],  # cup, red, no size/shape/quantity/position/negation
            [3, 6, 2, 2, 1, 3, 3],  # no kind, no colour, ..., all, no position, none
            [1, 3, 1, 1, 0, 0, 3],  # bowl, yellow, small, square, some, on the left, none
            [0, 2, 2, 2, 2, 3, 0],  # cup, blue, ..., the colour negated
        ]
        for i, ref in enumerate(refs):
            states, mask = minilm_token_states([ref.text], ENCODER_LAYER)
            n = states.shape[1]
            assert enc.mask[i, :n].tolist() == mask[0].tolist() and not enc.mask[i, n:].any()
            np.testing.assert_allclose(
                enc.states[i, 1 : n - 1].float().numpy(), states[0, 1:-1], atol=2e-2, rtol=1e-2
            )


class _Fixed(nn.Module):
    """A stand-in parser whose logits pick, per row and slot, the value index it is told."""

    def __init__(self, answers: list[list[int]]) -> None:
        super().__init__()
        self.answers = torch.tensor(answers)
        self.rows: list[int] = []

    def forward(
        self, states: torch.Tensor, mask: torch.Tensor
    ) -> tuple[list[torch.Tensor], torch.Tensor]:
        row = int(states[0, 0, 0])  # each row's states hold its index
        n = len(states)
        self.rows.append(n)
        picked = self.answers[row : row + n]
        logits = [nn.functional.one_hot(picked[:, k], len(v)).float() for k, v in
                  enumerate(SLOT_VALUES.values())]  # fmt: skip
        return logits, torch.zeros(n, len(SLOTS), 1)


def test_accuracy_is_the_share_right_per_slot_and_with_every_slot_right() -> None:
    labels = [[0, 0, 0, 0, 0, 0, 0], [1, 1, 1, 1, 1, 1, 1], [2, 2, 2, 0, 0, 2, 2],
              [3, 3, 0, 1, 2, 3, 3]]  # fmt: skip
    answers = [[0, 0, 0, 0, 0, 1, 0], [1, 0, 1, 1, 1, 1, 1], [2, 2, 2, 0, 0, 2, 3],
               [0, 3, 0, 1, 1, 3, 3]]  # fmt: skip
    states = torch.arange(4, dtype=torch.float16)[:, None, None].expand(4, 1, 2).clone()
    data = Encoded(states, torch.ones(4, 1, dtype=torch.bool), torch.tensor(labels))
    net = _Fixed(answers)
    net.train()
    acc = accuracy(net, data, batch=3)  # type: ignore[arg-type]
    assert acc == {
        "kind": 0.75, "color": 0.75, "size": 1.0, "shape": 1.0, "quantity": 0.75,
        "position": 0.75, "negated": 0.75, "all": 0.0,
    }  # fmt: skip
    assert net.rows == [3, 1] and not net.training  # in batches, in eval mode


def test_a_tiny_training_run_writes_the_best_epoch_and_loads_back(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = GrounderTrainConfig(
        sentences=12, val_sentences=6, epochs=3, batch=5, hidden=4, seed=1, members=1
    )
    out = tmp_path / "g.safetensors"
    record = train_grounder(cfg, out, progress=False)
    quiet = capsys.readouterr()
    assert quiet.out == "" and quiet.err == ""  # no bar, no epoch line
    (member,) = record["members"]
    assert member["seed"] == 1 and member["encode_s"] >= 0 and member["train_s"] >= 0
    history = member["history"]
    assert [h["epoch"] for h in history] == [1, 2, 3]
    val_all = [h["val"]["all"] for h in history]
    best = 1 + val_all.index(max(val_all))  # the first epoch with the best accuracy
    assert member["best_epoch"] == best and member["val_accuracy"] == history[best - 1]["val"]
    assert record["val_accuracy"] == pytest.approx(member["val_accuracy"])  # a mean of one
    assert all(h["loss"] > 0 for h in history)
    assert record["config"]["sentences"] == 12 and f"layer {ENCODER_LAYER}" in record["encoder"]
    grounder = load_grounder(out)
    assert grounder.net.hidden == 4 and grounder.info["members"][0]["best_epoch"] == best
    texts = [r.text for r in corpus(12, np.random.default_rng(1))]
    assert grounder.vocabulary == {w for t in texts for w in re.findall("[a-z]+", t.lower())}
    # the weights written are the best epoch's: its validation accuracy is what they give
    val = encode(corpus(6, np.random.default_rng(1 + VALIDATION_SEED_OFFSET)), progress=False)
    assert accuracy(grounder.net, val) == pytest.approx(member["val_accuracy"])
    again = train_grounder(cfg, tmp_path / "h.safetensors")  # with the bars, by default
    assert again["members"][0]["history"] == history  # seeded: the same run again
    shown = capsys.readouterr()
    assert "encode" in shown.err and "epoch 3: loss" in shown.out + shown.err
