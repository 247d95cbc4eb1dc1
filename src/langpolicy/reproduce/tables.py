"""`langpolicy reproduce tableN`: train what is missing, evaluate every row, write the table."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from langpolicy.errors import InvalidInputError, unknown
from langpolicy.policy.config import PolicyConfig
from langpolicy.provenance import provenance
from langpolicy.reproduce import runs
from langpolicy.reproduce.paper import PAPER_FIGURES
from langpolicy.reproduce.render import format_results, plot_seq, row_values
from langpolicy.reproduce.rows import Row, TableSpec, table_spec
from langpolicy.reproduce.scale import EVAL_SEED, SCALES, ReproduceScale, check_scale
from langpolicy.reproduce.spread import over_seeds
from langpolicy.reproduce.stages import Stages, log_line, stage_data, stage_detector, wall
from langpolicy.shipped import SHIPPED_POLICY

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
    """The table as written, where, and what each (row, seed) did ("trained" / "evaluated"
    / "cached"), keyed "row@seed" ("row@shipped" for a shipped row)."""

    results: dict[str, Any]
    markdown: str
    paths: dict[str, Path]
    rows: dict[str, str]


@dataclass(frozen=True)
class _Job:
    """What every (row, seed) of one table call shares."""

    root: Path
    scale: ReproduceScale
    digest: str
    n_train: int
    dirs: tuple[list[Path], list[Path]]
    detector: Path | None
    workers: int
    progress: bool
    log: runs.Log

    def spec(self, row: Row, seed: int) -> runs.TrainSpec:
        base = self.scale.policy if self.scale.policy is not None else PolicyConfig()
        return runs.TrainSpec(
            row.policy_config(base),
            self.scale.policy_steps,
            seed=seed,
            episodes=row.episodes(self.n_train),
        )

    def place(self, row: Row, seed: int | None) -> tuple[str, Path]:
        """(run key, directory) of a row's seed; a shipped row's is keyed by its file."""
        if row.shipped:
            key = "shipped-" + (runs.file_digest(SHIPPED_POLICY) or "")[:16]
            return key, self.root / "shipped" / key
        assert seed is not None
        key = self.spec(row, seed).key(self.digest)
        return key, self.root / "runs" / key

    def cached(self, row: Row, seed: int | None) -> tuple[dict[str, Any], dict[str, Any]] | None:
        """(training record, metrics) of a finished (row, seed), running nothing."""
        _, run = self.place(row, seed)
        episodes = self.scale.eval_episodes
        if not row.shipped:
            return runs.cached_row(run, row.evaluation, episodes, self.detector)
        stamp = runs.eval_stamp(SHIPPED_POLICY, row.evaluation, episodes, self.detector)
        metrics = runs.evaluated(run / "eval" / row.evaluation.name, stamp)
        return None if metrics is None else (_SHIPPED_TRAIN, metrics)

    def run(self, row: Row, seed: int | None) -> tuple[dict[str, Any], dict[str, Any], str]:
        """Train (unless cached) and evaluate one (row, seed): (training record, metrics,
        "trained" / "evaluated" / "cached")."""
        key, run = self.place(row, seed)
        ev, episodes = row.evaluation, self.scale.eval_episodes
        with runs.run_lock(run, self.log):
            if row.shipped:
                metrics, was = runs.evaluate_model(
                    SHIPPED_POLICY, run / "eval" / ev.name, ev, episodes, self.detector,
                    self.workers, self.progress,
                )  # fmt: skip
                return _SHIPPED_TRAIN, metrics, "cached" if was else "evaluated"
            assert seed is not None
            fresh = runs.trained(run) is None
            self.log(f"    {'training' if fresh else 'trained already'} (run {key})")
            done = runs.train_run(run, self.spec(row, seed), self.digest, *self.dirs, self.log,
                                  progress=self.progress)  # fmt: skip
            metrics, was = runs.evaluate_model(
                runs.run_model(run), run / "eval" / ev.name, ev, episodes, self.detector,
                self.workers, self.progress,
            )  # fmt: skip
        return done, metrics, "trained" if fresh else "cached" if was else "evaluated"


_SHIPPED_TRAIN: Final[dict[str, Any]] = {"shipped": str(SHIPPED_POLICY)}


def _skeleton(spec: TableSpec, scale: ReproduceScale, seeds: Sequence[int]) -> dict[str, Any]:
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
            "seeds": list(seeds),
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
                "shipped": r.shipped,
                "status": "pending",
                "paper": figures.get(r.key) if r.paper else None,
                "seeds": [
                    {"seed": s, "status": "pending"} for s in ((None,) if r.shipped else seeds)
                ],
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


def _fill(entry: dict[str, Any], seed: int | None, key: str, done: dict[str, Any],
          metrics: dict[str, Any]) -> None:  # fmt: skip
    """Mark one seed of a table row finished, and summarize the row over its done seeds."""
    for s in entry["seeds"]:
        if s["seed"] == seed:
            s.update(status="done", run=key, train=done, n=metrics["n"],
                     values=row_values(metrics))  # fmt: skip
    finished = [s for s in entry["seeds"] if s["status"] == "done"]
    entry["values"] = over_seeds([s["values"] for s in finished])
    entry["status"] = "done" if len(finished) == len(entry["seeds"]) else "partial"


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


def _check_seeds(seeds: Sequence[int]) -> tuple[int, ...]:
    bad = [s for s in seeds if isinstance(s, bool) or not isinstance(s, int) or s < 0]
    if bad or not seeds or len(set(seeds)) != len(seeds):
        raise InvalidInputError(
            f"seeds must be distinct integers >= 0, at least one, got {list(seeds)!r}"
        )
    return tuple(seeds)


def work_order(spec: TableSpec, seeds: Sequence[int]) -> list[tuple[int, Row, int | None]]:
    """(row index, row, seed) in the order a table is filled: seed by seed, so that every
    row gets its first seed before any row its second; a shipped row once (seed None),
    with the first seed."""
    order: list[tuple[int, Row, int | None]] = []
    for k, seed in enumerate(seeds):
        for i, row in enumerate(spec.rows):
            if row.shipped and k == 0:
                order.append((i, row, None))
            elif not row.shipped:
                order.append((i, row, seed))
    return order


def _command(table: str, root: Path, scale: ReproduceScale, seeds: Sequence[int],
             data: Sequence[str | Path] | None, detector: Path | None,
             results_dir: str | Path) -> str:  # fmt: skip
    """The command line that (re)makes this table: rerun it to resume."""
    parts = ["langpolicy reproduce", table, "--scale", scale.name, "--out", str(root)]
    if str(results_dir) != RESULTS_DIR:
        parts += ["--results", str(results_dir)]
    if tuple(seeds) != runs.TRAIN_SEEDS:
        parts += ["--seeds", ",".join(str(s) for s in seeds)]
    if data is not None:
        parts += ["--data", *(str(d) for d in data)]
    if detector is not None:
        parts += ["--detector", str(detector)]
    return " ".join(parts)


def reproduce_table(
    table: str,
    out: str | Path,
    scale: str | ReproduceScale,
    *,
    seeds: Sequence[int] = runs.TRAIN_SEEDS,
    results_dir: str | Path = RESULTS_DIR,
    workers: int = 2,
    progress: bool = True,
    log: runs.Log = log_line,
    data: Sequence[str | Path] | None = None,
    detector: str | Path | None = None,
    rows: Sequence[int] | None = None,
    cached_only: bool = False,
) -> TableResult:
    """Run (or continue) one table into `out` (sharing its data and detector with the
    pipeline). Every row trains once per training seed in `seeds`, for exactly
    `scale.policy_steps` steps (no wall-clock limit: a loaded CPU changes how long a row
    takes, never what it is), and every run is evaluated on the same test seeds; a shipped
    row evaluates the shipped policy file instead. The table (mean ± sd over the finished
    seeds, and each seed's figures) is rewritten to `results_dir` after every (row, seed),
    so it lands as it fills; a killed call loses no finished run and a rerun continues.

    `data` (train and validation dataset directories) and `detector` (a checkpoint) replace
    the scale's own generated data and trained detector: the scale then sets the training
    steps and the evaluation only. Runs are keyed by the data's digest and the seed,
    evaluations by the checkpoint's and the detector's digests.

    `rows` (numbers from 1) limits what this call trains and evaluates; the other rows are
    filled in from the cache where they are finished and left pending otherwise, so
    processes given disjoint rows share the machine and the last to finish writes them all
    (a row in training is locked: langpolicy.reproduce.runs.run_lock).

    `cached_only` trains and evaluates nothing: the table is written from what is finished
    (to see how far a running job is, or to land its table elsewhere).
    """
    spec = table_spec(table)
    selected = set() if cached_only else _selected_rows(spec, rows)
    seeds = _check_seeds(seeds)
    if isinstance(scale, str):
        if scale not in SCALES:
            raise unknown("scale", scale, SCALES)
        scale = SCALES[scale]
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInputError(f"workers must be an integer >= 1, got {workers!r}")
    root = Path(out)
    if root.exists() and not root.is_dir():
        raise InvalidInputError(f"--out {root} exists and is not a directory")
    given_dirs, given_detector = _given(data, detector)  # before anything is written
    check_scale(root, scale)
    t0 = time.perf_counter()
    log(f"reproduce {table}: scale {scale.name!r} into {root}, {len(spec.rows)} rows, "
        f"seeds {list(seeds)}")  # fmt: skip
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
    digest, n_train = runs.data_digest([*dirs[0], *dirs[1]]), runs.dataset_episodes(dirs[0])
    job = _Job(root, scale, digest, n_train, dirs, use_detector, workers, progress, log)
    results = _skeleton(spec, scale, seeds)
    results["data"] = {
        "train": [str(d) for d in dirs[0]],
        "val": [str(d) for d in dirs[1]],
        "train_episodes": n_train,
    }
    results["detector"] = None if use_detector is None else str(use_detector)
    results["command"] = _command(table, root, scale, seeds, data, given_detector, results_dir)
    results["provenance"] = {k: provenance()[k] for k in ("cpu", "cpu_count", "date")}
    status = _fill_rows(job, spec, seeds, selected, results, results_dir, st)
    paths = write_table(results, results_dir)
    text = paths["md"].read_text()
    log(f"reproduce {table}: finished in {wall(time.perf_counter() - t0)}; {paths['md']}:\n")
    log(text)
    return TableResult(results, text, paths, status)


def _name(row: Row, seed: int | None) -> str:
    """ "ours@1": a row's key and its training seed ("@shipped" for a shipped row)."""
    return f"{row.key}@{'shipped' if seed is None else seed}"


def _fill_rows(
    job: _Job,
    spec: TableSpec,
    seeds: Sequence[int],
    selected: set[int],
    results: dict[str, Any],
    results_dir: str | Path,
    st: Stages,
) -> dict[str, str]:
    """Every (row, seed) in work_order: run the selected ones, take the others from the
    cache; then fill in what another process finished meanwhile."""
    status: dict[str, str] = {}
    order = work_order(spec, seeds)
    write_table(results, results_dir)  # every row pending
    with st.run("rows", f"{len(spec.rows)} rows x {len(seeds)} seeds: {len(order)} runs"):
        for k, (i, row, seed) in enumerate(order, 1):
            name = _name(row, seed)
            tag = f"  {spec.name} [{k}/{len(order)}] {name} ({row.label})"
            if i + 1 in selected:
                job.log(f"{tag}: started")
                done, metrics, status[name] = job.run(row, seed)
            else:
                found = job.cached(row, seed)
                if found is None:
                    job.log(f"{tag}: not selected, not finished")
                    continue
                (done, metrics), status[name] = found, "cached"
            _fill(results["rows"][i], seed, job.place(row, seed)[0], done, metrics)
            finished = sum(s["status"] == "done" for r in results["rows"] for s in r["seeds"])
            job.log(f"{tag}: seq {metrics['seq']['rate']:.2f} (n {metrics['n']}, "
                    f"{status[name]}); {finished} of {len(order)} finished")  # fmt: skip
            write_table(results, results_dir)
        for i, row, seed in order:  # what another process finished after this one passed it
            entry = next(s for s in results["rows"][i]["seeds"] if s["seed"] == seed)
            found = None if entry["status"] == "done" else job.cached(row, seed)
            if found is not None:
                _fill(results["rows"][i], seed, job.place(row, seed)[0], *found)
                status[_name(row, seed)] = "cached"
                write_table(results, results_dir)
    return status
