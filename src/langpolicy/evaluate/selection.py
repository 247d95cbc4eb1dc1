"""Which seeds an evaluation runs and keeps: the first `episodes` test seeds whose expert
demonstration succeeds, the same whatever order the episodes finish in."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from langpolicy.constants import TEST_SEED_START, VALIDATION_SEED_START
from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.run_dir import EvaluationError
from langpolicy.evaluate.tasks import TaskSpec


def next_seeds(
    done: dict[int, dict[str, Any]], start: int, episodes: int, speculate: bool
) -> list[int]:
    """The seeds still to run: those that may be among the first `episodes` kept ones (and,
    with `speculate`, a few more in case some are skipped, for idle workers); [] once the
    first `episodes` kept seeds and every seed before them are done."""
    missing: list[int] = []
    kept, seed = 0, start
    while kept + len(missing) < episodes:
        rec = done.get(seed - start)
        if rec is None:
            missing.append(seed)
        elif not rec.get("skipped"):
            kept += 1
        seed += 1
    if not missing:
        return []
    extra = len(missing) // 20 + 1 if speculate else 0
    more: list[int] = []
    while len(more) < extra:
        if seed - start not in done:
            more.append(seed)
        seed += 1
    return missing + more


def select(
    done: dict[int, dict[str, Any]],
    start: int,
    episodes: int,
    tasks: Sequence[TaskSpec] | None,
    partial: bool = False,
) -> tuple[list[dict[str, Any]], list[int]]:
    """The kept episodes in order and the skipped seeds before the last of them (the same
    whatever order the records finished in, and after any number of resumes)."""
    kept: list[dict[str, Any]] = []
    skipped: list[int] = []
    if tasks is not None:
        for i in range(len(tasks)):
            rec = done.get(i)
            if rec is None:
                if partial:
                    continue
                raise EvaluationError(f"task {i + 1} has no result")  # pragma: no cover
            (skipped.append(int(rec["seed"])) if rec.get("skipped") else kept.append(rec))
        return kept, skipped
    if partial:
        return [r for r in done.values() if not r.get("skipped")][:episodes], []
    seed = start
    while len(kept) < episodes:
        rec = done[seed - start]
        if rec.get("skipped"):
            skipped.append(seed)
        else:
            kept.append(rec)
        seed += 1
    return kept, skipped


def check_seed(seed: int, allow_validation: bool) -> None:
    floor = VALIDATION_SEED_START if allow_validation else TEST_SEED_START
    if seed < floor:
        raise InvalidInputError(
            f"evaluation seeds must be >= {floor} ("
            + (
                "validation or test"
                if allow_validation
                else f"test; --validation admits {VALIDATION_SEED_START}..{TEST_SEED_START - 1}"
            )
            + f"), got {seed}: training data comes from lower seeds"
        )
