"""`grounding.noun_kind`: the fit is the textbook balanced L2 logistic regression (checked
against scikit-learn's), the threshold splits on both sides, bad examples are refused, the
shipped threshold is the largest that keeps every validation container, and the grounder
refuses a noun the classifier calls another thing."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest
from tests.grounding.test_resolve import THREE_CUPS

from langpolicy.errors import InvalidInputError
from langpolicy.grounding.noun_kind import (
    REGULARISATION,
    THRESHOLD,
    NounKinds,
    default_noun_kinds,
    examples,
)
from langpolicy.grounding.parser import load_grounder
from langpolicy.grounding.resolve import ground
from langpolicy.lang.noun_words import NOUN_KIND_VALIDATION

# 2-d word vectors: containers along +x, things along -x, every vector of unit length
VECTORS = {
    "c1": (1.0, 0.0),
    "c2": (0.8, 0.6),
    "c3": (0.6, -0.8),
    "t1": (-1.0, 0.0),
    "t2": (-0.8, 0.6),
    "t3": (-0.6, -0.8),
    "t4": (-0.6, 0.8),
    "up": (0.0, 1.0),
    "odd_thing": (0.96, 0.28),  # labelled a thing, among the containers
    "odd_cup": (-0.96, -0.28),  # labelled a container, among the things
}


def embed(words: Sequence[str]) -> np.ndarray:
    return np.array([VECTORS[w] for w in words])


def test_fit_equals_scikit_learns_balanced_l2_logistic_regression() -> None:
    linear_model = pytest.importorskip("sklearn.linear_model")
    containers, things = ["c1", "c2", "c3"], ["t1", "t2", "t3", "t4"]
    for c in (0.5, 10.0):
        ours = NounKinds.fit(containers, things, embed=embed, c=c)
        ref = linear_model.LogisticRegression(C=c, class_weight="balanced", tol=1e-10)
        ref.fit(embed([*containers, *things]), [1, 1, 1, 0, 0, 0, 0])
        np.testing.assert_allclose(ours.weights, ref.coef_[0], atol=1e-4)
        assert ours.bias == pytest.approx(ref.intercept_[0], abs=1e-4)


def test_symmetric_examples_put_the_boundary_through_the_origin() -> None:
    # containers and things mirror each other across x = 0 and the classes weigh the same,
    # so a word on the mirror line is as likely one as the other
    kinds = NounKinds.fit(["c1", "c2", "c3"], ["t1", "t2", "t3"], embed=embed)
    assert kinds.bias == pytest.approx(0.0, abs=1e-6)
    assert kinds.container_probability(["up"])[0] == pytest.approx(0.5, abs=1e-6)
    p = kinds.container_probability(["c1", "t1"])
    assert p[0] > 0.5 > p[1]
    assert p[0] == pytest.approx(1.0 - p[1], abs=1e-9)


def test_the_threshold_on_both_sides() -> None:
    kinds = NounKinds.fit(["c1", "c2", "c3"], ["t1", "t2", "t3"], embed=embed)
    p_up = float(kinds.container_probability(["up"])[0])
    above = NounKinds(kinds.weights, kinds.bias, p_up + 1e-3, embed)
    below = NounKinds(kinds.weights, kinds.bias, p_up - 1e-3, embed)
    assert [r.thing for r in above.read(["up"])] == [True]
    assert [r.thing for r in below.read(["up"])] == [False]
    assert kinds.container_probability([]).shape == (0,)
    at = NounKinds(kinds.weights, kinds.bias, p_up, embed)  # exactly at the threshold: kept
    assert [r.thing for r in at.read(["up"])] == [False]


def test_word_vectors_are_read_by_direction_not_length() -> None:
    kinds = NounKinds.fit(["c1", "c2", "c3"], ["t1", "t2", "t3"], embed=embed)
    halved = NounKinds(kinds.weights, kinds.bias, kinds.threshold, lambda ws: 0.5 * embed(ws))
    words = ["c1", "t2", "up"]
    np.testing.assert_allclose(
        halved.container_probability(words), kinds.container_probability(words)
    )
    refit = NounKinds.fit(["c1", "c2", "c3"], ["t1", "t2", "t3"], embed=lambda ws: 3 * embed(ws))
    np.testing.assert_allclose(refit.weights, kinds.weights, atol=1e-8)


def test_a_word_fit_on_keeps_its_label_over_the_lines_reading() -> None:
    containers, things = ["c1", "c2", "c3", "odd_cup"], ["t1", "t2", "t3", "odd_thing"]
    kinds = NounKinds.fit(containers, things, embed=embed, c=0.5, threshold=0.5)
    p = kinds.container_probability(["odd_thing", "odd_cup"])
    assert p[0] > 0.5 > p[1]  # the line cannot fit the two outliers
    assert [r.thing for r in kinds.read(["odd_thing", "odd_cup"])] == [True, False]
    # words it was not fit on are read by the line alone
    assert [r.thing for r in kinds.read(["c1", "t1"])] == [False, True]


def test_bad_examples_are_refused_by_name() -> None:
    with pytest.raises(InvalidInputError, match="container and thing examples"):
        NounKinds.fit([], ["t1"], embed=embed)
    with pytest.raises(InvalidInputError, match=r"labelled both ways: \['c1'\]"):
        NounKinds.fit(["c1", "c2"], ["c1", "t1"], embed=embed)


def test_shipped_threshold_is_the_largest_step_keeping_every_validation_container() -> None:
    kinds = default_noun_kinds()
    assert kinds.threshold == THRESHOLD
    containers = [*NOUN_KIND_VALIDATION["cup"], *NOUN_KIND_VALIDATION["bowl"]]
    p = kinds.container_probability(containers)
    assert (p >= THRESHOLD).all(), dict(zip(containers, p.round(3), strict=True))
    assert (p < THRESHOLD + 0.05).any()  # the next step would refuse one
    refit = NounKinds.fit(*examples(), c=REGULARISATION)
    np.testing.assert_allclose(refit.weights, kinds.weights)  # the fit is deterministic


class _Stub(NounKinds):
    """A classifier that calls "zorbel" a thing and "quiblet" a container."""

    def __init__(self) -> None:
        super().__init__(np.array([1.0]), 0.0, 0.5, lambda ws: np.array([[1.0]] * len(ws)))

    def container_probability(self, words: Sequence[str]) -> np.ndarray:
        return np.array([0.2 if w == "zorbel" else 0.8 for w in words])


def test_the_grounder_refuses_a_noun_the_classifier_calls_a_thing() -> None:
    grounder = load_grounder().with_nouns(_Stub())
    thing = grounder.parse("pick up the zorbel")
    assert thing.words["kind"] == "zorbel" and thing.kind_word_unknown
    assert thing.kind_word_container == pytest.approx(0.2)
    assert thing.value("kind") == "other"
    g = ground(thing, "pick", THREE_CUPS)
    assert g.status == "no_match"
    assert g.message.startswith("I can only pick up a cup, not a zorbel.")
    container = grounder.parse("pick up the red quiblet")
    assert container.kind_word_container == pytest.approx(0.8)
    assert ground(container, "pick", THREE_CUPS).status == "ok"


def test_a_known_noun_is_not_classified() -> None:
    belief = load_grounder().parse("pick up the red cup")
    assert not belief.kind_word_unknown and belief.kind_word_container is None


def test_an_unseen_noun_is_not_read_as_its_own_colour() -> None:
    grounder = load_grounder()
    alone = grounder.parse("grab the stein")  # the colour slot attends the noun itself
    assert alone.words["color"] == alone.words["kind"] == "stein"
    assert alone.value("color") == "none"
    said = grounder.parse("grab the red stein")  # a colour said is still read
    assert said.words["color"] == "red" and said.value("color") == "red"
