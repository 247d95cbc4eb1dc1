"""The slot parser: its forward pass is the documented attention-then-classify (checked against
an independent numpy implementation), an attended word piece is read as its whole word, a
colour word the parser never saw is read by how the colour looks, and a saved grounder loads
back as it was (versions and slot values checked)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from langpolicy.errors import CheckpointError, InvalidInputError
from langpolicy.grounding.parser import (
    GROUNDER_VERSION,
    Grounder,
    ParserEnsemble,
    SlotBelief,
    SlotParser,
    load_grounder,
    save_grounder,
)
from langpolicy.lang.slots import SLOT_VALUES, SLOTS
from langpolicy.weights import save_weights


def _net(hidden: int = 5, seed: int = 0) -> SlotParser:
    torch.manual_seed(seed)
    net = SlotParser(hidden)
    with torch.no_grad():  # a bias that matters, so a dropped term shows
        for p in net.parameters():
            p.add_(torch.randn_like(p) * 0.3)
    return net.eval()


def _ensemble(hidden: int = 5, seed: int = 0) -> ParserEnsemble:
    """One-member ensemble holding `_net(hidden, seed)` (what a grounder file holds)."""
    ens = ParserEnsemble(1, hidden)
    ens.members[0].load_state_dict(_net(hidden, seed).state_dict())
    return ens.eval()


def _reference_forward(
    net: SlotParser, states: np.ndarray, mask: np.ndarray
) -> tuple[list[np.ndarray], np.ndarray]:
    """The module docstring's equations in numpy, from the module's weights."""
    a = net.key.weight.detach().numpy().astype(np.float64)
    b = net.key.bias.detach().numpy().astype(np.float64)
    q = net.query.detach().numpy().astype(np.float64)
    u = np.tanh(states @ a.T + b)  # (B, L, H)
    scores = np.einsum("blh,kh->bkl", u, q)
    scores = np.where(mask[:, None, :], scores, -np.inf)
    alpha = np.exp(scores - scores.max(axis=-1, keepdims=True))
    alpha /= alpha.sum(axis=-1, keepdims=True)
    pooled = np.einsum("bkl,bld->bkd", alpha, states)
    logits = []
    for k, head in enumerate(net.heads):
        v_w, v_b = (head[0].weight.detach().numpy(), head[0].bias.detach().numpy())
        w_w, w_b = (head[2].weight.detach().numpy(), head[2].bias.detach().numpy())
        hidden = np.maximum(pooled[:, k] @ v_w.T + v_b, 0.0)
        logits.append(hidden @ w_w.T + w_b)
    return logits, alpha


def test_the_forward_pass_is_attention_over_tokens_then_a_classifier_per_slot() -> None:
    net = _net()
    rng = np.random.default_rng(3)
    states = rng.normal(size=(2, 4, 384))
    mask = np.array([[True, True, True, False], [False, True, True, True]])
    logits, alpha = net(torch.from_numpy(states).float(), torch.from_numpy(mask))
    want_logits, want_alpha = _reference_forward(net, states, mask)
    assert alpha.shape == (2, len(SLOTS), 4)
    np.testing.assert_allclose(alpha.detach().numpy(), want_alpha, atol=1e-5)
    assert [lg.shape for lg in logits] == [(2, len(v)) for v in SLOT_VALUES.values()]
    for got, want in zip(logits, want_logits, strict=True):
        np.testing.assert_allclose(got.detach().numpy(), want, atol=1e-4)
    assert float(alpha[0, :, 3].abs().max().detach()) == 0.0
    assert float(alpha[1, :, 0].abs().max().detach()) == 0.0


@pytest.mark.parametrize(
    ("states", "mask"),
    [((2, 4, 384), (2, 4)), ((4, 384), (4,)), ((2, 4, 383), (2, 4)), ((2, 4, 384), (2, 5))],
)
def test_states_and_mask_of_the_wrong_shape_are_refused(
    states: tuple[int, ...], mask: tuple[int, ...]
) -> None:
    net = _net()
    call = lambda: net(torch.zeros(states), torch.ones(mask, dtype=torch.bool))  # noqa: E731
    if states == (2, 4, 384) and mask == (2, 4):
        logits, _ = call()  # the shape that fits
        assert logits[0].shape == (2, len(SLOT_VALUES[SLOTS[0]]))
        return
    with pytest.raises(InvalidInputError, match=r"\(B, L, 384\) with mask \(B, L\)"):
        call()


def test_slot_belief_value_and_json() -> None:
    probs = {k: {v: 0.0 for v in SLOT_VALUES[k]} for k in SLOTS}
    probs["kind"] |= {"cup": 0.123456, "bowl": 0.876544}
    for k in SLOTS[1:]:
        probs[k]["none"] = 1.0
    belief = SlotBelief("pour into the bowl", probs, {k: "bowl" for k in SLOTS})
    assert belief.value("kind") == "bowl"
    out = belief.to_json()
    assert out["slots"] == {"kind": "bowl", **{k: "none" for k in SLOTS[1:]}}
    assert out["probs"]["kind"]["cup"] == 0.1235 and out["probs"]["kind"]["bowl"] == 0.8765
    assert set(out) == {"slots", "probs"} and belief.color_word is None


@pytest.fixture(scope="module")
def shipped() -> Grounder:
    return load_grounder()


def test_the_shipped_grounder_reads_plain_sentences(shipped: Grounder) -> None:
    pick, pour = shipped.parse_batch(["pick up the red cup", "pour all of it into the green bowl"])
    read = [tuple(b.value(k) for k in ("kind", "color", "quantity")) for b in (pick, pour)]
    assert read == [("cup", "red", "none"), ("bowl", "green", "all")]
    assert pick.words["color"] == "red" and pour.words["kind"] == "bowl"
    for belief in (pick, pour):
        for k in SLOTS:
            assert abs(sum(belief.probs[k].values()) - 1.0) < 1e-5
    assert pick.text == "pick up the red cup"
    alone = shipped.parse("pick up the red cup")  # no padding: equal to float rounding
    for k in SLOTS:
        assert alone.probs[k] == pytest.approx(pick.probs[k], abs=1e-5)


@pytest.mark.parametrize(
    ("text", "name", "values"),
    [
        ("grab the salmon cup", "salmon", ("red", "pink")),  # xkcd salmon (1.0, 0.47, 0.42)
        # the pair with the word before ("dark" is known): xkcd dark taupe is pinkish,
        # taupe alone yellowish
        ("grab the dark taupe cup", "dark taupe", ("pink",)),
        # the pair with the word after ("cloudy" alone is no colour): a greyish blue
        ("grab the cloudy blue cup", "cloudy blue", ("other",)),
    ],
)
def test_a_colour_word_the_parser_never_saw_is_read_by_how_it_looks(
    shipped: Grounder, text: str, name: str, values: tuple[str, ...]
) -> None:
    assert not {"salmon", "taupe", "cloudy"} & shipped.vocabulary  # unseen in training
    belief = shipped.parse(text)
    assert belief.color_word == name and belief.words["color"] == name
    assert belief.color_values == values  # every tabletop colour the name names, spread evenly
    share = 1.0 / len(values)
    assert belief.probs["color"] == {v: share * (v in values) for v in SLOT_VALUES["color"]}


def test_a_known_colour_word_is_left_to_the_parser(shipped: Grounder) -> None:
    assert "red" in shipped.vocabulary
    belief = shipped.parse("grab the red cup")
    assert belief.color_word is None and 0.0 < belief.probs["color"]["red"] < 1.0


def test_without_a_vocabulary_no_word_is_unknown(shipped: Grounder) -> None:
    bare = Grounder(shipped.net, shipped.info)
    belief = bare.parse("grab the salmon cup")
    assert belief.color_word is None and belief.probs["color"] != {
        v: float(v == "red") for v in SLOT_VALUES["color"]
    }
    assert not bare.parse("pour some into the vessel").kind_word_unknown


def test_the_noun_the_kind_slot_reads_is_flagged_when_the_parser_never_saw_it(
    shipped: Grounder,
) -> None:
    assert "vessel" not in shipped.vocabulary and "bowl" in shipped.vocabulary
    unknown = shipped.parse("pour some into the vessel")
    assert unknown.words["kind"] == "vessel" and unknown.kind_word_unknown
    known = shipped.parse("pour some into the bowl")
    assert known.words["kind"] == "bowl" and not known.kind_word_unknown


def test_an_unknown_word_that_is_no_colour_leaves_the_colour_to_the_parser(
    shipped: Grounder,
) -> None:
    belief = shipped.parse("grab the zorblax cup")
    assert belief.color_word is None


def test_an_unknown_colour_first_in_the_sentence_is_read_alone(shipped: Grounder) -> None:
    # no word before it: the pair before is empty and skipped, the pair after is no colour
    belief = shipped.parse("salmon cup please")
    assert belief.color_word == "salmon" and belief.probs["color"]["red"] == 0.5


def test_a_sentence_with_no_word_kept_is_refused(shipped: Grounder) -> None:
    with pytest.raises(InvalidInputError):
        shipped.parse("!!! ???")


def test_a_saved_grounder_loads_back_with_its_weights_info_and_vocabulary(tmp_path: Path) -> None:
    net = _ensemble(hidden=6, seed=1)
    path = tmp_path / "g.safetensors"
    save_grounder(net, path, {"epochs": 2}, frozenset({"mug", "cup"}))
    g = load_grounder(path)
    assert g.net.hidden == 6 and g.info == {"epochs": 2} and g.vocabulary == {"cup", "mug"}
    for (name, a), (_, b) in zip(net.state_dict().items(), g.net.state_dict().items(), strict=True):
        assert torch.equal(a, b), name
    assert not g.net.training
    assert load_grounder(path) is g  # cached while the file is unchanged
    save_grounder(_ensemble(hidden=6, seed=2), path, {"epochs": 3}, frozenset({"cup"}))
    os.utime(path, ns=(1, 1))  # another mtime, whatever the clock's resolution
    again = load_grounder(path)
    assert again is not g and again.info == {"epochs": 3} and again.vocabulary == {"cup"}


def _meta(version: str, slots: dict[str, list[str]] | None = None) -> dict[str, str]:
    return {
        "vocabulary": "[]",
        "grounder_version": version,
        "hidden": "5",
        "slots": json.dumps(slots or {k: list(v) for k, v in SLOT_VALUES.items()}),
        "info": "{}",
    }


@pytest.mark.parametrize("delta", [-1, 1])
def test_a_grounder_of_another_version_is_refused(tmp_path: Path, delta: int) -> None:
    path = tmp_path / "g.safetensors"
    save_weights(path, _ensemble(), _meta(str(GROUNDER_VERSION + delta)))
    with pytest.raises(CheckpointError, match=f"grounder version '{GROUNDER_VERSION + delta}'"):
        load_grounder(path)
    save_weights(path, _ensemble(), _meta(str(GROUNDER_VERSION)))
    os.utime(path, ns=(2, 2))
    assert load_grounder(path).info == {}  # the same file with this version loads


def test_a_grounder_trained_for_other_slot_values_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "g.safetensors"
    slots = {k: list(v) for k, v in SLOT_VALUES.items()} | {"size": ["large", "none"]}
    save_weights(path, _ensemble(), _meta(str(GROUNDER_VERSION), slots))
    with pytest.raises(CheckpointError, match="other slot values"):
        load_grounder(path)


def test_weights_that_do_not_fit_the_header_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "g.safetensors"
    save_weights(path, _ensemble(hidden=5), _meta(str(GROUNDER_VERSION)) | {"hidden": "7"})
    with pytest.raises(CheckpointError, match="grounder weights do not load"):
        load_grounder(path)


def test_a_new_parsers_queries_start_small() -> None:
    torch.manual_seed(0)
    q = SlotParser(64).query.detach()
    assert q.shape == (len(SLOTS), 64)
    assert 0.07 < float(q.std()) < 0.13  # N(0, 1) draws times 0.1


def test_an_unknown_colour_word_is_found_at_the_end_of_a_long_sentence(shipped: Grounder) -> None:
    text = " ".join(["please"] * 66 + ["grab", "the", "salmon", "cup"])  # 70 words
    belief = shipped.parse(text)  # past the policy's 15 words and the 60 of 10 * 6
    assert belief.color_word == "salmon" and belief.probs["color"]["red"] == 0.5


def test_a_missing_grounder_file_is_a_checkpoint_error(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="not found"):
        load_grounder(tmp_path / "none.safetensors")


def test_two_grounder_files_of_the_same_time_are_told_apart(tmp_path: Path) -> None:
    a, b = tmp_path / "a.safetensors", tmp_path / "b.safetensors"
    save_grounder(_ensemble(), a, {"name": "a"}, frozenset())
    save_grounder(_ensemble(), b, {"name": "b"}, frozenset())
    for p in (a, b):
        os.utime(p, ns=(5, 5))
    assert load_grounder(a).info == {"name": "a"} and load_grounder(b).info == {"name": "b"}


def test_a_header_without_slots_is_refused_and_without_vocabulary_or_info_loads(
    tmp_path: Path,
) -> None:
    path = tmp_path / "g.safetensors"
    meta = _meta(str(GROUNDER_VERSION))
    save_weights(path, _ensemble(), {k: v for k, v in meta.items() if k != "slots"})
    with pytest.raises(CheckpointError, match="other slot values"):
        load_grounder(path)
    save_weights(
        path, _ensemble(), {k: v for k, v in meta.items() if k not in ("vocabulary", "info")}
    )
    os.utime(path, ns=(3, 3))
    g = load_grounder(path)
    assert g.vocabulary == frozenset() and g.info == {}


def _context_net(hidden: int = 6, seed: int = 1) -> SlotParser:
    torch.manual_seed(seed)
    return SlotParser(hidden, context=True).eval()


def test_a_context_parser_reads_each_sentence_as_if_it_were_alone() -> None:
    """The BiGRU runs over a sentence's own tokens: padding, and the other sentences of the
    batch, change nothing (the backward direction starts at the last real token)."""
    net = _context_net()
    rng = np.random.default_rng(4)
    short = torch.from_numpy(rng.normal(size=(1, 3, 384))).float()
    alone, alpha_alone = net(short, torch.ones(1, 3, dtype=torch.bool))
    padded = torch.cat([short, torch.from_numpy(rng.normal(size=(1, 2, 384))).float()], dim=1)
    other = torch.from_numpy(rng.normal(size=(1, 5, 384))).float()
    mask = torch.tensor([[True, True, True, False, False], [True] * 5])
    batched, alpha = net(torch.cat([padded, other]), mask)
    for a, b in zip(alone, batched, strict=True):
        np.testing.assert_allclose(b[0].detach().numpy(), a[0].detach().numpy(), atol=1e-5)
    got = alpha[0].detach().numpy()
    np.testing.assert_allclose(got[:, :3], alpha_alone[0].detach().numpy(), atol=1e-6)
    assert float(np.abs(got[:, 3:]).max()) < 1e-6


def test_the_context_reads_word_order_and_the_plain_parser_does_not() -> None:
    """Attention pooling alone is blind to order; the BiGRU is not: the same tokens
    reversed give the plain parser the same logits and the context parser others."""
    rng = np.random.default_rng(5)
    states = torch.from_numpy(rng.normal(size=(1, 4, 384))).float()
    mask = torch.ones(1, 4, dtype=torch.bool)
    flipped = states.flip(1)
    for net, same in ((_net(6), True), (_context_net(6), False)):
        a, _ = net(states, mask)
        b, _ = net(flipped, mask)
        close = all(torch.allclose(x, y, atol=1e-5) for x, y in zip(a, b, strict=True))
        assert close is same


def test_a_context_parser_needs_an_even_hidden_size() -> None:
    with pytest.raises(InvalidInputError, match="even hidden size, got 5"):
        SlotParser(5, context=True)
    assert SlotParser(6, context=True).context is not None


def test_a_saved_context_grounder_loads_back_with_its_context(tmp_path: Path) -> None:
    ens = ParserEnsemble(1, 6, context=True)
    ens.members[0].load_state_dict(_context_net().state_dict())
    path = tmp_path / "g.safetensors"
    save_grounder(ens.eval(), path, {}, frozenset())
    loaded = load_grounder(path)
    assert isinstance(loaded.net, ParserEnsemble) and loaded.net.context
    x = torch.from_numpy(np.random.default_rng(6).normal(size=(1, 3, 384))).float()
    m = torch.ones(1, 3, dtype=torch.bool)
    for a, b in zip(ens(x, m)[0], loaded.net(x, m)[0], strict=True):
        np.testing.assert_allclose(a.detach().numpy(), b.detach().numpy(), atol=1e-6)


def test_an_unknown_context_in_the_header_is_refused_and_none_recorded_means_none(
    tmp_path: Path,
) -> None:
    path = tmp_path / "g.safetensors"
    save_weights(path, _ensemble(), _meta(str(GROUNDER_VERSION)) | {"context": "lstm"})
    with pytest.raises(CheckpointError, match="context 'lstm'; valid: 'none', 'bigru'"):
        load_grounder(path)
    save_weights(path, _ensemble(), _meta(str(GROUNDER_VERSION)))  # as files before it
    os.utime(path, ns=(4, 4))
    loaded = load_grounder(path)
    assert isinstance(loaded.net, ParserEnsemble) and not loaded.net.context
