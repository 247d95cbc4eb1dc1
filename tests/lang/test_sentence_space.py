"""The sentence space of the generator: how many descriptions are reachable, counted by the
formula and by exhaustive enumeration, and every generated sentence among the enumerated."""

from __future__ import annotations

from lang.describe_cases import all_pick_sentences, draws, pick_owner, rng
from langpolicy.lang.describe import bowl_phrases, count_reachable, pick_fills, pour_fills
from langpolicy.lang.templates import PICK_TEMPLATES, count_fills, pour_templates, render_all


def test_at_least_100000_distinct_descriptions_are_reachable() -> None:
    assert count_reachable() >= 100_000
    assert count_reachable() == count_reachable("pick") + count_reachable("pour")
    assert count_reachable(include_heldout=True) > count_reachable()


def test_pick_count_equals_exhaustive_enumeration() -> None:
    fills = pick_fills()
    total = sum(len(list(render_all(t, fills))) for t in PICK_TEMPLATES)
    assert count_reachable("pick") == len(pick_owner()) == total


def test_generated_pick_sentences_are_among_the_enumerated_ones() -> None:
    for d in draws(seed=61, n=400, heldout=False):
        if d.quantity is None:
            assert d.text in all_pick_sentences(), d.text


def test_pour_count_is_exact_on_a_sample_of_bowl_phrases() -> None:
    """Rendering is injective: sampled enumeration matches the counting formula."""
    g = rng(7)
    phrases = sorted(bowl_phrases(include_heldout=True))
    listed = [p for p in phrases if " and " in p]  # the riskiest: "... that is small and red"
    others = [p for p in phrases if " and " not in p]
    sample = [listed[int(i)] for i in g.choice(len(listed), 40, replace=False)]
    sample += [others[int(i)] for i in g.choice(len(others), 30, replace=False)]
    for quantity in ("some", "all"):
        fills = {**pour_fills(quantity, include_heldout=True), "bowl_phrase": frozenset(sample)}
        templates = pour_templates(quantity)
        texts = {s for t in templates for s in render_all(t, fills)}
        assert len(texts) == sum(count_fills(t, fills) for t in templates)


def test_generated_pour_sentences_use_enumerated_bowl_phrases() -> None:
    phrases = bowl_phrases()
    for d in draws(seed=71, n=300, heldout=False):
        if d.quantity is not None:
            words = d.text.split()
            spans = {
                " ".join(words[i:j])
                for i in range(len(words))
                for j in range(i + 1, len(words) + 1)
            }
            assert spans & phrases, d.text
