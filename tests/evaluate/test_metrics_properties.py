"""Rules of the metrics that hold for every input (hypothesis, derandomized)."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from langpolicy.evaluate.metrics import quantity_matches, rate, summarize, wilson

from .test_metrics import episode

fractions = st.floats(0.0, 1.0, allow_nan=False, allow_subnormal=False)

PROPERTY = settings(max_examples=60, deadline=None, derandomize=True, database=None)

outcomes = st.lists(
    st.tuples(st.booleans(), st.booleans(), st.integers(0, 24), st.sampled_from(["some", "all"])),
    min_size=1,
    max_size=12,
)
"""(pick, pour, particles left in the cup, quantity) per episode."""


def _episodes(rows: list[tuple[bool, bool, int, str]]) -> list[dict]:
    return [
        episode(p, q, in_cup=c, in_target=24 - c, quantity=k, grasp="cup-red" if p else None)
        for p, q, c, k in rows
    ]


@PROPERTY
@given(outcomes)
def test_rates_are_shares_and_seq_never_exceeds_pick_or_pour(
    rows: list[tuple[bool, bool, int, str]],
) -> None:
    m = summarize(_episodes(rows))
    n = len(rows)
    picks = sum(p for p, _, _, _ in rows)
    both = sum(p and q for p, q, _, _ in rows)
    for key in ("pick", "pour", "seq", "pour_given_pick", "qdif"):
        r = m[key]
        assert 0.0 <= r["rate"] <= 1.0, key
        assert 0.0 <= r["ci95"][0] <= r["ci95"][1] <= 1.0, key
    assert m["seq"]["rate"] <= min(m["pick"]["rate"], m["pour"]["rate"])
    assert m["seq"]["rate"] == both / n and m["pick"]["rate"] == picks / n
    assert m["pour_given_pick"]["n"] == picks
    assert m["pour_given_pick"]["rate"] == (both / picks if picks else 0.0)
    assert m["n"] == m["pick"]["n"] == m["seq"]["n"] == m["qdif"]["n"] == n
    for sub in ("pick", "pour"):
        assert 0.0 <= m["dtc"][sub] <= 1.0 and 0.0 <= m["attention_accuracy"][sub] <= 1.0


@PROPERTY
@given(st.integers(0, 400), st.integers(1, 400))
def test_wilson_bounds_contain_the_rate_and_shrink_with_n(k: int, n: int) -> None:
    k = min(k, n)
    lo, hi = wilson(k, n)
    p = k / n
    assert 0.0 <= lo <= p + 1e-12 and p - 1e-12 <= hi <= 1.0
    lo4, hi4 = wilson(4 * k, 4 * n)  # the same share from four times the episodes
    assert hi4 - lo4 < hi - lo
    assert lo4 <= p + 1e-12 <= hi4 + 2e-12
    # an independent form: the roots of (p - x)^2 = z^2 x (1 - x) / n
    z = 1.959964
    a, b, c = 1 + z * z / n, -(2 * p + z * z / n), p * p
    disc = math.sqrt(max(b * b - 4 * a * c, 0.0))
    assert abs(lo - max(0.0, (-b - disc) / (2 * a))) < 1e-9
    assert abs(hi - min(1.0, (-b + disc) / (2 * a))) < 1e-9


@PROPERTY
@given(st.lists(st.booleans(), max_size=30))
def test_rate_counts_the_true_flags(flags: list[bool]) -> None:
    r = rate(flags)
    assert r["n"] == len(flags)
    assert r["rate"] == (flags.count(True) / len(flags) if flags else 0.0)


@PROPERTY
# no subnormals: a library loaded by other tests may switch them off (flush-to-zero)
@given(st.sampled_from(["some", "all"]), fractions)
def test_quantity_rule_is_the_documented_interval(quantity: str, fraction: float) -> None:
    want = 0.125 <= fraction <= 0.70 if quantity == "some" else fraction >= 0.90
    assert quantity_matches(quantity, fraction) is want
