"""A row over its training seeds: mean and sample standard deviation, checked against the
statistics module (an independent implementation) and hand-computed cases."""

from __future__ import annotations

import statistics

import pytest

from langpolicy.reproduce.render import row_values
from langpolicy.reproduce.spread import mean_sd, over_seeds

from .fakes import metrics


def test_mean_and_sample_sd_match_the_statistics_module() -> None:
    xs = [0.62, 0.7, 0.55]
    got = mean_sd(xs)
    assert got is not None and got["n"] == 3
    assert got["mean"] == pytest.approx(statistics.mean(xs), abs=1e-12)
    assert got["sd"] == pytest.approx(statistics.stdev(xs), abs=1e-12)
    # by hand: mean 0.3, deviations +-0.1, sd = sqrt((0.01 + 0.01) / (2 - 1)) = 0.1414...
    assert mean_sd([0.2, 0.4]) == pytest.approx({"mean": 0.3, "sd": 0.14142135623730951, "n": 2})


def test_one_value_has_no_spread_and_none_is_no_figure() -> None:
    assert mean_sd([0.5]) == {"mean": 0.5, "sd": None, "n": 1}
    assert mean_sd([None, 0.5, float("nan")]) == {"mean": 0.5, "sd": None, "n": 1}
    assert mean_sd([]) is None and mean_sd([None]) is None


def test_a_row_over_three_seeds() -> None:
    per_seed = [row_values(metrics(20, seq_share=s, seed=i)) for i, s in enumerate((0.2, 0.5, 0.8))]
    row = over_seeds(per_seed)
    seq = [v["Seq"]["rate"] for v in per_seed]
    assert row["Seq"]["mean"] == pytest.approx(statistics.mean(seq))
    assert row["Seq"]["sd"] == pytest.approx(statistics.stdev(seq))
    assert row["PIn"]["mean"] == pytest.approx(statistics.mean(v["PIn"] for v in per_seed))
    dtc = [v["Dtc"]["pour"] for v in per_seed]
    assert row["Dtc"]["pour"] == pytest.approx(statistics.mean(dtc))
    assert row["C"] == {"rate": pytest.approx(statistics.mean(v["C"]["rate"] for v in per_seed)),
                        "n": 20}  # fmt: skip
    assert row["S"] == {"rate": None, "n": 0}  # no episode of that kind: no figure
    with pytest.raises(ValueError, match="at least one"):
        over_seeds([])
