"""Seeds: validation, the train / validation / test split and independent streams."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from langpolicy.constants import MAX_SEED, TEST_SEED_START, VALIDATION_SEED_START
from langpolicy.errors import InvalidInputError
from langpolicy.sim.seeds import SPLIT_RANGES, split_of, stream, validate_seed


@pytest.mark.parametrize("seed", [0, 1, 123_456, MAX_SEED, np.int64(42), np.uint32(7)])
def test_validate_seed_accepts_integers_in_range_and_returns_python_int(seed: object) -> None:
    value = validate_seed(seed)
    assert type(value) is int
    assert value == int(seed)  # type: ignore[call-overload]


@pytest.mark.parametrize(
    "seed",
    [True, False, 3.0, 1.5, "3", None, [1], -1, -(2**40), MAX_SEED + 1, 2**64, np.int64(-5)],
)
def test_validate_seed_rejects_non_integers_and_out_of_range(seed: object) -> None:
    with pytest.raises(ValueError, match="seed must be an integer") as info:
        validate_seed(seed)
    assert isinstance(info.value, InvalidInputError)
    assert str(MAX_SEED) in str(info.value)  # the message says what is allowed


def test_validate_seed_message_names_the_bad_value_and_type() -> None:
    with pytest.raises(InvalidInputError, match=r"'7' \(str\)"):
        validate_seed("7")
    with pytest.raises(InvalidInputError, match=r"True \(bool\)"):
        validate_seed(True)


@pytest.mark.parametrize(
    ("seed", "split"),
    [
        (0, "train"),
        (899_999, "train"),
        (900_000, "validation"),
        (999_999, "validation"),
        (1_000_000, "test"),
        (MAX_SEED, "test"),
    ],
)
def test_split_of_boundaries(seed: int, split: str) -> None:
    assert split_of(seed) == split


def test_split_boundaries_match_the_constants() -> None:
    assert VALIDATION_SEED_START == 900_000
    assert TEST_SEED_START == 1_000_000
    assert split_of(VALIDATION_SEED_START - 1) == "train"
    assert split_of(TEST_SEED_START - 1) == "validation"


def test_split_ranges_partition_all_seeds_and_agree_with_split_of() -> None:
    ranges = sorted(SPLIT_RANGES.values())
    assert ranges[0][0] == 0
    assert ranges[-1][1] == MAX_SEED + 1
    for (_, hi), (lo, _) in itertools.pairwise(ranges):
        assert hi == lo  # contiguous, no gap and no overlap
    for name, (lo, hi) in SPLIT_RANGES.items():
        assert split_of(lo) == name
        assert split_of(hi - 1) == name


@pytest.mark.parametrize("seed", [-1, 1.0, "5", True])
def test_split_of_rejects_invalid_seeds(seed: object) -> None:
    with pytest.raises(ValueError):
        split_of(seed)  # type: ignore[arg-type]


def test_stream_is_reproducible_for_the_same_seed_and_purpose() -> None:
    a = stream(17, 1).random(8)
    b = stream(17, 1).random(8)
    np.testing.assert_array_equal(a, b)


def test_streams_of_different_purposes_or_seeds_differ() -> None:
    base = stream(17, 0).random(8)
    assert not np.array_equal(base, stream(17, 1).random(8))
    assert not np.array_equal(base, stream(18, 0).random(8))


def test_stream_validates_the_seed() -> None:
    with pytest.raises(InvalidInputError):
        stream(-3, 0)
