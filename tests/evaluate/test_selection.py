"""Which seeds an evaluation runs and keeps (evaluate/selection.py): the first `episodes` test
seeds whose expert demonstration succeeds; a seed the expert fails is skipped, counted, and
replaced by the next one, the same whatever order the episodes finished in. Expected seeds are
written out by hand; the last test runs `evaluate_seeds` with a fake expert and episode."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.evaluate import evaluate_seeds
from langpolicy.evaluate.outcome import EpisodeOutcome, SubtaskOutcome
from langpolicy.evaluate.selection import check_seed, next_seeds, select
from langpolicy.evaluate.tasks import TaskSpec

S = 1_000_000  # the first test seed (README: "seeds from 1,000,000")


def _ok(i: int) -> dict[str, Any]:
    return {"index": i, "seed": S + i}


def _skip(i: int) -> dict[str, Any]:
    return {"index": i, "seed": S + i, "skipped": True}


def test_a_fresh_evaluation_runs_the_first_seeds() -> None:
    assert next_seeds({}, S, 3, speculate=False) == [S, S + 1, S + 2]


def test_a_skipped_seed_is_replaced_by_the_next_one() -> None:
    done = {0: _ok(0), 1: _skip(1), 2: _ok(2)}
    assert next_seeds(done, S, 3, speculate=False) == [S + 3]
    done[3] = _skip(3)
    assert next_seeds(done, S, 3, speculate=False) == [S + 4]
    done[4] = _ok(4)
    assert next_seeds(done, S, 3, speculate=False) == []


def test_a_missing_seed_before_finished_ones_is_run_again() -> None:
    done = {0: _ok(0), 2: _ok(2)}  # seed S + 1 was interrupted
    assert next_seeds(done, S, 3, speculate=False) == [S + 1]


@pytest.mark.parametrize(("episodes", "extra"), [(1, 1), (19, 1), (20, 2), (39, 2), (40, 3)])
def test_workers_get_one_seed_more_per_20_missing(episodes: int, extra: int) -> None:
    got = next_seeds({}, S, episodes, speculate=True)
    assert got == list(range(S, S + episodes + extra))


def test_the_seeds_run_ahead_are_not_run_again() -> None:
    done = {0: _ok(0), 2: _ok(2)}  # S + 2 ran ahead, speculatively
    assert next_seeds(done, S, 2, speculate=True) == [S + 1, S + 3]


def test_kept_episodes_are_the_first_ones_and_skips_before_the_last_count() -> None:
    done = {0: _ok(0), 1: _skip(1), 2: _ok(2), 3: _ok(3), 4: _skip(4), 5: _ok(5)}
    kept, skipped = select(done, S, 3, None)
    assert [r["seed"] for r in kept] == [S, S + 2, S + 3] and skipped == [S + 1]
    kept, skipped = select(done, S, 4, None)
    assert [r["seed"] for r in kept] == [S, S + 2, S + 3, S + 5] and skipped == [S + 1, S + 4]


def test_the_selection_does_not_depend_on_the_order_things_finished() -> None:
    records = [_ok(0), _skip(1), _ok(2), _ok(3), _ok(4)]
    forward = {r["index"]: r for r in records}
    backward = {r["index"]: r for r in reversed(records)}
    assert select(forward, S, 3, None) == select(backward, S, 3, None)
    assert select(backward, S, 3, None, partial=True)[0] == [_ok(4), _ok(3), _ok(2)]
    assert select(forward, S, 3, None, partial=True) == ([_ok(0), _ok(2), _ok(3)], [])


def test_tasks_keep_their_order_and_skips_count_wherever_they_are() -> None:
    tasks = [TaskSpec(S + 7), TaskSpec(S + 3), TaskSpec(S + 9)]
    done = {0: {"index": 0, "seed": S + 7}, 1: {**_skip(1), "seed": S + 3}, 2: _ok(2)}
    kept, skipped = select(done, S, 3, tasks)
    assert [r["index"] for r in kept] == [0, 2] and skipped == [S + 3]
    del done[2]
    assert select(done, S, 3, tasks, partial=True) == ([done[0]], [S + 3])


@pytest.mark.parametrize(
    ("seed", "validation", "ok"),
    [
        (999_999, False, False),
        (1_000_000, False, True),
        (899_999, True, False),
        (900_000, True, True),
        (999_999, True, True),
    ],
)
def test_evaluation_seeds_are_test_seeds_or_with_validation_validation_ones(
    seed: int, validation: bool, ok: bool
) -> None:
    if ok:
        check_seed(seed, validation)
        return
    with pytest.raises(InvalidInputError, match="training data comes from lower seeds") as err:
        check_seed(seed, validation)
    assert (">= 900000" if validation else ">= 1000000 (test; --validation admits") in str(
        err.value
    )


def test_a_seed_the_expert_fails_is_skipped_and_the_next_one_runs(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """Through evaluate_seeds, with the expert failing on S + 1 and an episode faked."""
    import langpolicy.evaluate.runner as runner
    import langpolicy.expert.rollout as rollout

    episodes: list[int] = []

    def expert(scene: Any, record_images: bool = False) -> Any:
        states = SimpleNamespace(states=np.zeros((3, 7)))
        return SimpleNamespace(success=scene.seed != S + 1, pick=states, pour=states)

    def episode(policy: Any, scene: Any, perception: Any, **kw: Any) -> EpisodeOutcome:
        episodes.append(scene.seed)
        sub = SubtaskOutcome("t", (), {}, "", 2, False, [[0.1] * 7] * 3, [[0.0] * 3] * 2)
        task = scene.task
        return EpisodeOutcome(
            scene.seed, task.cup, task.bowl, task.quantity, sub, sub, True, scene.seed == S,
            {}, "ok",
        )  # fmt: skip

    monkeypatch.setattr(rollout, "run_expert", expert)
    monkeypatch.setattr(runner, "run_episode", episode)
    args: dict[str, Any] = {
        "policy": "evaluate.fakes:FakePolicy",
        "policy_args": {"done_at": {"pick": 1, "pour": 1}},
        "grounding": "off",
        "progress": False,
        "out": tmp_path,
    }
    result = evaluate_seeds(None, S, 3, **args)
    assert episodes == [S, S + 2, S + 3]  # no episode on the skipped seed
    m = result["metrics"]
    assert m["n"] == 3 and m["n_skipped"] == 1 and m["seeds"] == {"start": S, "skipped": [S + 1]}
    assert m["pour"]["rate"] == pytest.approx(1 / 3) and m["pick"]["rate"] == 1.0
    assert [e["seed"] for e in result["episodes"]] == [S, S + 2, S + 3]
    assert result["episodes"][0]["mae"] == {"pick": pytest.approx(0.1), "pour": pytest.approx(0.1)}
    assert (tmp_path / "skipped.jsonl").read_text().count("\n") == 1
    again = evaluate_seeds(None, S, 3, **args)  # resumed: nothing runs again
    assert episodes == [S, S + 2, S + 3] and again["metrics"]["n_skipped"] == 1
    without = evaluate_seeds(None, S, 2, **(args | {"out": None}), expert_filter=False)
    assert episodes[3:] == [S, S + 1] and without["metrics"]["n_skipped"] == 0
