"""MiniLM word vectors: the layer is a setting, the tables built and extended from it agree."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from langpolicy.errors import InvalidInputError
from langpolicy.lang.encoders import ENCODERS, MINILM_LAYERS, minilm_word_vectors
from langpolicy.policy.language import WordTable


def test_minilm_layers_give_different_vectors_and_bad_layers_are_refused() -> None:
    last = minilm_word_vectors(["maroon", "red"])
    first = minilm_word_vectors(["maroon", "red"], layer=1)
    assert last.shape == first.shape == (2, 384)
    assert not np.allclose(last, first, atol=1e-3)
    np.testing.assert_allclose(minilm_word_vectors(["red"], layer=6)[0], last[1], atol=1e-5)
    with pytest.raises(InvalidInputError, match=r"layer must be in 1\.\.6"):
        minilm_word_vectors(["red"], layer=0)
    assert set(MINILM_LAYERS) <= set(ENCODERS)


def test_a_layer_one_table_extends_with_layer_one_vectors() -> None:
    table = WordTable.build("minilm-l1", ["pick", "red", "cup"])
    _, mask = table.ids(["pick the maroon cup"], extend=True)
    assert "maroon" in table.vocab and bool(mask[0, :4].all())
    maroon = table(torch.tensor([[table.index["maroon"]]]))[0, 0].numpy()
    np.testing.assert_allclose(maroon, minilm_word_vectors(["maroon"], layer=1)[0], atol=1e-5)


def test_cached_word_vectors_equal_a_fresh_encoding_and_keep_the_order() -> None:
    from langpolicy.lang.encoders import cached_word_vectors, minilm_word_vectors

    words = ["cup", "vessel", "cup"]
    first = cached_word_vectors(words, 6)
    again = cached_word_vectors(list(reversed(words)), 6)
    np.testing.assert_allclose(first, minilm_word_vectors(words, layer=6), atol=1e-5)
    np.testing.assert_array_equal(again, first[::-1])
