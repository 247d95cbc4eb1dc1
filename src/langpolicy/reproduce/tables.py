"""`langpolicy reproduce tableN`: train what is missing, evaluate every row, write the table."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from langpolicy.errors import InvalidInputError, unknown
from langpolicy.policy.config import PolicyConfig
from langpolicy.reproduce import runs
from langpolicy.reproduce.paper import PAPER_FIGURES
from langpolicy.reproduce.render import format_results, plot_seq, row_values
from langpolicy.reproduce.rows import Row, TableSpec, table_spec
from langpolicy.reproduce.scale import EVAL_SEED, SCALES, ReproduceScale, check_scale
from langpolicy.reproduce.stages import Stages, log_line, stage_data, stage_detector, wall

RESULTS_DIR: Final[str] = "docs/results"
TABLE_STAGES: Final[tuple[str, ...]] = ("data", "detector", "rows")
NOTES: Final[dict[str, tuple[str, ...]]] = {
    "table1": ("Ours (GT) is not in the paper's table; it shows what GT mode does to ours.",),
    "table2": (
        "Rows marked 'beyond the paper' have no figures to compare with: a trained word table "
        "instead of the frozen MiniLM vectors, and oracle candidates instead of the detector.",
    ),
    "table3": (
        "The paper's 'Language' row used 160 sentences of four new users; ours uses the "
        "generator's sentences with every synonym class's held-out word.",
    ),
}


@dataclass(frozen=True)
class TableResult:
    """The table as written, where, and what each row did ("trained" / "cached")."""

    results: dict[str, Any]
    markdown: str
    paths: dict[str, Path]
    rows: dict[str, str]


def _skeleton(spec: TableSpec, scale: ReproduceScale, budget: float) -> dict[str, Any]:
    from langpolicy.train import TrainConfig

    train = TrainConfig(steps=scale.policy_steps)
    figures = PAPER_FIGURES[spec.name]
    return {
        "table": spec.name,
        "title": spec.title,
        "paper_label": spec.paper_label,
        "columns": list(spec.columns),
        "scale": scale.to_dict(),
        "budget": {
            "steps": scale.policy_steps,
            "minutes": budget,
            "batch_size": train.batch_size,
            "lr": train.lr,
        },
        "evaluation": {"episodes": scale.eval_episodes, "seed": EVAL_SEED},
        "notes": list(NOTES.get(spec.name, ())),
        "rows": [
            {
                "key": r.key,
                "label": r.label,
                "variant": r.variant,
                "evaluation": r.evaluation.name,
                "status": "pending",
                "paper": figures.get(r.key) if r.paper else None,
            }
            for r in spec.rows
        ],
    }


def write_table(results: dict[str, Any], directory: str | Path) -> dict[str, Path]:
    """DIR/tableN.json, tableN.md and tableN.png (seq success per row), written atomically."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    name = results["table"]
    paths = {ext: d / f"{name}.{ext}" for ext in ("json", "md", "png")}
    for ext, text in (
        ("json", json.dumps(results, indent=2) + "\n"),
        ("md", format_results(results)),
    ):
        tmp = paths[ext].with_name(paths[ext].name + ".tmp")
        tmp.write_text(text)
        tmp.replace(paths[ext])
    tmp = d / f".{name}.tmp.png"
    plot_seq(results, tmp)
    tmp.replace(paths["png"])
    return paths


def _row_run(row: Row, scale: ReproduceScale, budget: float, episodes: int) -> runs.TrainSpec:
    base = scale.policy if scale.policy is not None else PolicyConfig()
    return runs.TrainSpec(
        row.policy_config(base), scale.policy_steps, row.episodes(episodes), budget
    )


def _given(
    data: Sequence[str | Path] | None, detector: str | Path | None
) -> tuple[tuple[list[Path], list[Path]] | None, Path | None]:
    """Check --data TRAIN VAL and --detector PATH, the user's own data and detector."""
    dirs = None
    if data is not None:
        if len(data) != 2:
            raise InvalidInputError(f"data must be two directories (train, val), got {data!r}")
        for d in data:
            if not (Path(d) / "manifest.json").is_file():
                raise InvalidInputError(f"--data {d} is not a dataset (no manifest.json)")
        dirs = [Path(data[0])], [Path(data[1])]
    if detector is not None and not Path(detector).is_file():
        raise InvalidInputError(f"--detector {detector} is not a file")
    return dirs, None if detector is None else Path(detector)


def _fill(entry: dict[str, Any], key: str, done: dict[str, Any], metrics: dict[str, Any]) -> None:
    """Mark a table row finished with its run's training record and metrics."""
    entry.update(status="done", run=key, train=done, n=metrics["n"], values=row_values(metrics))


def _selected_rows(spec: TableSpec, rows: Sequence[int] | None) -> set[int]:
    """The row numbers (from 1) to train and evaluate; all when `rows` is None."""
    every = set(range(1, len(spec.rows) + 1))
    if rows is None:
        return every
    bad = [r for r in rows if isinstance(r, bool) or not isinstance(r, int) or r not in every]
    if bad or not rows:
        raise InvalidInputError(
            f"rows must be numbers from 1 to {len(spec.rows)} ({spec.name} has "
            f"{len(spec.rows)} rows), got {list(rows)!r}"
        )
    return set(rows)


def reproduce_table(
    table: str,
    out: str | Path,
    scale: str | ReproduceScale,
    *,
    budget_minutes: float = 0.0,
    results_dir: str | Path = RESULTS_DIR,
    workers: int = 2,
    progress: bool = True,
    log: runs.Log = log_line,
    data: Sequence[str | Path] | None = None,
    detector: str | Path | None = None,
    rows: Sequence[int] | None = None,
) -> TableResult:
    """Run (or continue) one table into `out` (sharing its data and detector with the
    pipeline); every row is trained under the same budget (`scale.policy_steps` steps and,
    if > 0, `budget_minutes` of wall clock) and evaluated on the same test seeds. The table
    is rewritten to `results_dir` after every row, so it lands as it fills.

    `data` (train and validation dataset directories) and `detector` (a checkpoint) replace
    the scale's own generated data and trained detector: the scale then sets the training
    steps and the evaluation only. Runs are keyed by the data's digest, evaluations by the
    detector's, so nothing trained on other data is reused.

    `rows` (numbers from 1) limits what this call trains and evaluates; the other rows are
    filled in from the cache where they are finished and left pending otherwise, so
    processes given disjoint rows share the machine and the last to finish writes them all
    (a row in training is locked: langpolicy.reproduce.runs.run_lock).
    """
    spec = table_spec(table)
    selected = _selected_rows(spec, rows)
    if isinstance(scale, str):
        if scale not in SCALES:
            raise unknown("scale", scale, SCALES)
        scale = SCALES[scale]
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInputError(f"workers must be an integer >= 1, got {workers!r}")
    if not (math.isfinite(budget_minutes) and budget_minutes >= 0):
        raise InvalidInputError(f"budget_minutes must be >= 0 (0: none), got {budget_minutes!r}")
    root = Path(out)
    if root.exists() and not root.is_dir():
        raise InvalidInputError(f"--out {root} exists and is not a directory")
    given_dirs, given_detector = _given(data, detector)  # before anything is written
    check_scale(root, scale)
    t0 = time.perf_counter()
    log(f"reproduce {table}: scale {scale.name!r} into {root}, {len(spec.rows)} rows")
    st = Stages(log, TABLE_STAGES)
    if given_dirs is None:
        stage_data(root, scale, workers, progress, st)
        dirs = [root / "data" / "train"], [root / "data" / "val"]
    else:
        st.skip("data", f"given: {given_dirs[0][0]} and {given_dirs[1][0]}")
        dirs = given_dirs
    needs_detector = any(r.evaluation.perception == "detector" for r in spec.rows)
    use_detector = given_detector
    if given_detector is not None:
        st.skip("detector", f"given: {given_detector}")
    elif needs_detector:
        use_detector = stage_detector(root, scale, workers, st)
    digest = runs.data_digest([*dirs[0], *dirs[1]])
    n_train = runs.dataset_episodes(dirs[0])
    results = _skeleton(spec, scale, budget_minutes)
    results["data"] = {"train": [str(d) for d in dirs[0]], "val": [str(d) for d in dirs[1]]}
    results["detector"] = None if use_detector is None else str(use_detector)
    status: dict[str, str] = {}
    paths = write_table(results, results_dir)  # every row pending
    with st.run("rows", f"{len(spec.rows)} rows"):
        for i, row in enumerate(spec.rows):
            tspec = _row_run(row, scale, budget_minutes, n_train)
            key = tspec.key(digest)
            run = root / "runs" / key
            tag = f"  {table} [{i + 1}/{len(spec.rows)}] {row.label}"
            if i + 1 not in selected:
                found = runs.cached_row(run, row.evaluation, scale.eval_episodes, use_detector)
                if found is None:
                    log(f"{tag}: not selected, not finished (run {key})")
                    continue
                done, metrics = found
                status[row.key] = "cached"
            else:
                with runs.run_lock(run, log):
                    cached = runs.trained(run) is not None
                    log(f"{tag}: {'trained already' if cached else 'training'} (run {key})")
                    done = runs.train_run(run, tspec, digest, *dirs, log, progress=progress)
                    metrics, was = runs.evaluate_run(
                        run, row.evaluation, scale.eval_episodes, use_detector, workers, progress
                    )
                status[row.key] = (
                    "cached" if cached and was else "trained" if not cached else "evaluated"
                )
            _fill(results["rows"][i], key, done, metrics)
            log(f"{tag}: seq {metrics['seq']['rate']:.2f} (n {metrics['n']}, {status[row.key]})")
            paths = write_table(results, results_dir)
        # rows another process finished after this one passed them
        for i, row in enumerate(spec.rows):
            if results["rows"][i]["status"] == "done":
                continue
            key = _row_run(row, scale, budget_minutes, n_train).key(digest)
            found = runs.cached_row(
                root / "runs" / key, row.evaluation, scale.eval_episodes, use_detector
            )
            if found is not None:
                _fill(results["rows"][i], key, *found)
                status[row.key] = "cached"
                paths = write_table(results, results_dir)
    text = paths["md"].read_text()
    log(f"reproduce {table}: finished in {wall(time.perf_counter() - t0)}; {paths['md']}:\n")
    log(text)
    return TableResult(results, text, paths, status)
