"""The sentence bank: a sentence with a word never trained on makes the controller read the
nearest training sentence's s; it is saved with the policy and set on export."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from langpolicy.errors import InvalidInputError
from langpolicy.policy.checkpoint import export_policy, load_policy, read_header, save_policy
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.ensemble import EnsemblePolicy
from langpolicy.policy.model import LanguagePolicy, start_subtask
from langpolicy.policy.sentence_bank import SNAP_NEIGHBOURS, SentenceBank

from .conftest import make_policy

BANK = ["pick up the red cup", "pick up the green cup", "pour all into the bowl"]
FEATURES = np.random.default_rng(0).random((6, 5)).astype(np.float32)
MASK = np.array([True, True, True, False, False, False])


def snapping(seed: int = 0) -> LanguagePolicy:
    policy = make_policy(seed, snap_sentence=True)
    policy.set_sentence_bank(BANK)
    return policy.eval()


def test_only_a_sentence_with_a_new_word_is_snapped_to_its_nearest_training_sentences() -> None:
    policy = snapping()
    bank = policy.bank
    assert not bank.has_new_words("pick up the red cup")
    assert bank.has_new_words("pick up the maroon cup")
    with torch.no_grad():
        s_bank = bank.embeddings(policy)  # (3, S)
        ids, mask = policy.words.ids(["pick up the maroon cup"])
        s = policy.semantic.sentence(policy.words(ids), mask)
    assert torch.equal(bank.snap(policy, "pick up the red cup", s), s)  # no new word: itself
    got = bank.snap(policy, "pick up the maroon cup", s)
    sim = torch.nn.functional.cosine_similarity(s_bank, s, dim=-1)
    nearest = sim.argsort(descending=True)[:SNAP_NEIGHBOURS]  # all 3 here (fewer than 4)
    torch.testing.assert_close(got, s_bank[nearest].mean(0, keepdim=True))


def test_the_snap_averages_the_nearest_few_of_a_larger_bank() -> None:
    policy = make_policy(0, snap_sentence=True)
    many = (
        [f"pick up the {c} cup" for c in ("red", "green")]
        + [f"pour {q} into the bowl" for q in ("all", "some")]
        + ["pick up the cup", "pour into the bowl"]
    )
    policy.set_sentence_bank(many)
    policy.eval()
    with torch.no_grad():
        ids, mask = policy.words.ids(["pour all into the maroon bowl"])
        s = policy.semantic.sentence(policy.words(ids), mask)
        bank = policy.bank.embeddings(policy)
        got = policy.bank.snap(policy, "pour all into the maroon bowl", s)
    top = torch.nn.functional.cosine_similarity(bank, s, dim=-1).topk(SNAP_NEIGHBOURS).indices
    torch.testing.assert_close(got, bank[top].mean(0, keepdim=True))
    assert len(many) > SNAP_NEIGHBOURS


@torch.no_grad()  # as reset() calls it
def test_the_controller_reads_the_snapped_s_and_the_attention_keeps_its_own() -> None:
    on, off = snapping(), make_policy(0).eval()
    for sentence, changed in (("pick up the red cup", False), ("pick up the maroon cup", True)):
        e_on, h_on, a_on = start_subtask(on, FEATURES, MASK, sentence, np.zeros(7))
        e_off, h_off, a_off = start_subtask(off, FEATURES, MASK, sentence, np.zeros(7))
        np.testing.assert_array_equal(a_on, a_off)
        assert torch.equal(h_on, h_off)
        assert torch.equal(e_on, e_off) != changed
    # and the changed e is the bank sentence's s with this attention
    ids, mask = on.words.ids(["pick up the maroon cup"])
    s = on.semantic.sentence(on.words(ids), mask)
    feats = on.encode_features(torch.as_tensor(FEATURES).unsqueeze(0))
    want = on.semantic.task_embedding(
        feats, torch.as_tensor(a_on).unsqueeze(0), on.bank.snap(on, "maroon", s)
    )
    e_on, _, _ = start_subtask(on, FEATURES, MASK, "pick up the maroon cup", np.zeros(7))
    torch.testing.assert_close(e_on, want)


def test_snapping_without_training_sentences_is_a_clear_error() -> None:
    policy = make_policy(0, snap_sentence=True).eval()
    with pytest.raises(InvalidInputError, match="--sentence-bank"):
        policy.reset(FEATURES, MASK, "pick up the maroon cup", np.zeros(7))


def test_the_bank_round_trips_once_per_file_and_export_sets_it(tmp_path: Path) -> None:
    single = make_policy(1)
    single.set_sentence_bank(BANK)
    save_policy(single, tmp_path / "one.safetensors")
    assert load_policy(tmp_path / "one.safetensors").bank.sentences == tuple(BANK)
    members = [make_policy(s) for s in (2, 3)]
    for m in members:
        m.set_sentence_bank(BANK)
    save_policy(EnsemblePolicy(members), tmp_path / "ens.safetensors")
    ens = load_policy(tmp_path / "ens.safetensors")
    assert isinstance(ens, EnsemblePolicy)
    assert all(m.bank.sentences == tuple(BANK) for m in ens.policies())
    assert read_header(tmp_path / "ens.safetensors")["ensemble"].count("pour all") == 0  # once
    plain = make_policy(4)  # trained before the bank existed: none
    save_policy(plain, tmp_path / "plain.safetensors")
    with pytest.raises(InvalidInputError, match="--sentence-bank"):
        export_policy(
            tmp_path / "plain.safetensors", tmp_path / "x.safetensors", {"snap_sentence": True}
        )
    out = export_policy(
        tmp_path / "plain.safetensors", tmp_path / "snap.safetensors", {"snap_sentence": True}, BANK
    )
    back = load_policy(tmp_path / "snap.safetensors")
    assert out.config.snap_sentence and back.config.snap_sentence
    assert back.bank.sentences == tuple(BANK)


def test_members_with_different_banks_are_refused(tmp_path: Path) -> None:
    a, b = make_policy(5), make_policy(6)
    a.set_sentence_bank(BANK)
    b.set_sentence_bank(BANK[:1])
    with pytest.raises(InvalidInputError, match="same sentence bank"):
        save_policy(EnsemblePolicy([a, b]), tmp_path / "e.safetensors")


def test_a_bank_keeps_distinct_sentences_in_order_and_forgets_its_embeddings() -> None:
    bank = SentenceBank(["b a", "a b", "b a"])
    assert bank.sentences == ("b a", "a b") and bank.words == frozenset({"a", "b"})
    policy = snapping()
    s1 = policy.bank.embeddings(policy)
    policy.train()  # weights may change from here: the cache goes
    assert policy.bank._s is None
    policy.eval()
    assert torch.equal(policy.bank.embeddings(policy), s1)
    assert PolicyConfig().snap_sentence is False
