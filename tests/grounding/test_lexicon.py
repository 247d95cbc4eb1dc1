"""Size and shape words outside the parser's vocabulary: read by their nearest known word,
only when that word is a size or shape word of the corpus and the cosine reaches
`MIN_COSINE` (checked on both sides with hand-made vectors); through the shipped grounder,
the thesaurus's synonyms of "tiny" and "round" are read as such, while a word that lies
nearest a verb changes nothing."""

from __future__ import annotations

import numpy as np
import pytest

from langpolicy.grounding.lexicon import Lexicon, lexicon_labels
from langpolicy.grounding.parser import Grounder, load_grounder
from langpolicy.lang.slots import SLOT_VALUES


@pytest.fixture(scope="module")
def shipped() -> Grounder:
    return load_grounder()


def test_labels_are_the_corpus_single_size_and_shape_words() -> None:
    labels = lexicon_labels()
    assert labels["huge"] == ("size", "large") and labels["teeny"] == ("size", "small")
    assert labels["circular"] == ("shape", "round") and labels["boxy"] == ("shape", "square")
    # held-out words stay out; phrases ("great big", "four sided") are no single word
    assert not {"enormous", "miniature", "cylindrical", "rectangular"} & set(labels)
    assert all(" " not in w for w in labels) and "great big" not in labels
    assert "red" not in labels and "cup" not in labels  # colours and nouns are not read here


def _at(cosine: float) -> np.ndarray:
    """A 2-d unit vector at `cosine` to (1, 0)."""
    return np.array([cosine, np.sqrt(1.0 - cosine**2)])


def _lexicon(vectors: dict[str, np.ndarray], min_cosine: float) -> Lexicon:
    vocab = frozenset(w for w in vectors if w in ("huge", "grab"))
    return Lexicon(vocab, min_cosine, embed=lambda ws: np.stack([vectors[w] for w in ws]))


@pytest.mark.parametrize("min_cosine, fires", [(0.59, True), (0.60, True), (0.61, False)])
def test_a_word_says_its_nearest_known_words_value_from_min_cosine_on(
    min_cosine: float, fires: bool
) -> None:
    vectors = {"huge": np.array([1.0, 0.0]), "grab": np.array([-1.0, 0.0]), "vast": _at(0.60)}
    readings = _lexicon(vectors, min_cosine).read(["vast"])
    if fires:
        (r,) = readings
        assert (r.word, r.slot, r.value, r.nearest) == ("vast", "size", "large", "huge")
        assert r.cosine == pytest.approx(0.60)
    else:
        assert readings == []


def test_a_word_nearest_an_unlabelled_word_says_nothing_however_near() -> None:
    # "grab" (a verb) is nearer than "huge"
    vectors = {"huge": _at(0.5), "grab": np.array([1.0, 0.0]), "yank": _at(0.99)}
    assert _lexicon(vectors, 0.0).read(["yank"]) == []


def test_nothing_to_read_without_words() -> None:
    vectors = {"huge": np.array([1.0, 0.0]), "grab": np.array([0.0, 1.0])}
    assert _lexicon(vectors, 0.0).read([]) == []


@pytest.mark.parametrize(
    "text, slot, value",
    [
        # synonyms by any thesaurus, none in the parser's corpus
        ("pick up the miniature cup", "size", "small"),
        ("pour some into the enormous bowl", "size", "large"),
        ("pour all of it into the cylindrical bowl", "shape", "round"),
        ("pour some into the rectangular bowl", "shape", "square"),
    ],
)
def test_the_shipped_grounder_reads_unknown_size_and_shape_words(
    shipped: Grounder, text: str, slot: str, value: str
) -> None:
    belief = shipped.parse(text)
    word = text.split()[-2]
    assert word not in shipped.vocabulary
    assert belief.value(slot) == value and belief.words[slot] == word
    assert belief.probs[slot] == {v: float(v == value) for v in SLOT_VALUES[slot]}
    assert [r.word for r in belief.lexicon] == [word]


def test_an_unknown_word_near_no_size_or_shape_word_leaves_the_parser_alone(
    shipped: Grounder,
) -> None:
    belief = shipped.parse("yank the cup")  # "yank" lies nearest a verb, not a size
    plain = shipped.parse("grab the cup")
    assert "yank" not in shipped.vocabulary and belief.lexicon == ()
    assert belief.value("size") == plain.value("size") == "none"
    assert belief.value("shape") == plain.value("shape") == "none"


def test_the_colour_word_is_left_to_the_colour_survey(shipped: Grounder) -> None:
    belief = shipped.parse("pour some into the salmon bowl")
    assert belief.color_word == "salmon" and all(r.word != "salmon" for r in belief.lexicon)


def test_a_known_word_is_never_looked_up(shipped: Grounder) -> None:
    # "little" is a size word of the corpus, and here a quantity: the parsers read it in
    # context, and only words outside the vocabulary go to the lexicon
    belief = shipped.parse("pour a little into the large bowl")
    assert "little" in shipped.vocabulary and belief.lexicon == ()
    assert belief.value("size") == "large" and belief.value("quantity") == "some"


def test_each_slot_takes_its_first_unknown_word_and_slots_read_apart(shipped: Grounder) -> None:
    both = shipped.parse("pour some into the enormous cylindrical bowl")
    assert [(r.word, r.slot, r.value) for r in both.lexicon] == [
        ("enormous", "size", "large"),
        ("cylindrical", "shape", "round"),
    ]
    first = shipped.parse("pick up the miniature enormous cup")
    assert first.value("size") == "small" and [r.word for r in first.lexicon] == ["miniature"]


def test_a_grounder_reads_unknown_words_with_the_lexicon_it_is_given(shipped: Grounder) -> None:
    vocab = frozenset({"huge", "grab"} | shipped.vocabulary)
    vectors = {w: np.array([0.0, 1.0]) for w in vocab}
    vectors["huge"] = np.array([1.0, 0.0])
    vectors["vast"] = _at(0.9)  # nearest "huge"
    lexicon = Lexicon(vocab, 0.5, embed=lambda ws: np.stack([vectors[w] for w in ws]))
    grounder = Grounder(shipped.net, shipped.info, shipped.vocabulary, lexicon)
    assert grounder.lexicon is lexicon
    assert grounder.parse("grab the vast cup").value("size") == "large"
