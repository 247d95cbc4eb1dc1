"""`reproduce tableN` at a tiny fake scale: every row trained once per training seed (the
seed in the run's key and passed to the trainer), runs cached by the hash of their config,
seed and data, finished runs skipped, a killed table or evaluation continued, budgets in
steps only, the shipped policy's rows (the paper's figures: test_paper.py; the CLI:
test_tables_cli.py; the run lock and payload: test_runs.py)."""

from __future__ import annotations

import json
import statistics
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import langpolicy.evaluate.evaluate as evaluate_module
import langpolicy.train as train_module
from langpolicy.cli import build_parser
from langpolicy.policy.config import PolicyConfig
from langpolicy.reproduce import runs, tables
from langpolicy.reproduce.rows import TABLES, Row
from langpolicy.reproduce.scale import ReproduceError, ReproduceScale

from .fakes import metrics

"""The paper's three tabular environments, copied from its LaTeX source."""

TINY = ReproduceScale(
    name="tiny",
    episodes=4,
    val_episodes=2,
    detector_scenes=1,
    detector_steps=1,
    policy_steps=2,
    eval_episodes=3,
    conditions=("normal",),
    policy=PolicyConfig(encoder="trainable", trajectory_points=2),
)


def _samples(split: str) -> list[dict[str, Any]]:
    rng = np.random.default_rng(0 if split == "train" else 1)
    out = []
    for e in range(TINY.episodes if split == "train" else TINY.val_episodes):
        for sub in ("pick", "pour"):
            t = int(rng.integers(8, 13))
            states = np.zeros((t, 7), dtype=np.float32)
            states[:, :6] = np.sin(np.linspace(0, 1, t)[:, None] * (1 + rng.random(6)))
            features = np.zeros((6, 5), dtype=np.float32)
            features[:3] = rng.random((3, 5))
            out.append(
                {
                    "states": states,
                    "sentence": "pick up the red cup" if sub == "pick" else "pour it all",
                    "F": features,
                    "candidate_mask": np.array([True] * 3 + [False] * 3),
                    "attention_label": e % 3,
                    "seed": (0 if split == "train" else 900_000) + e,
                    "subtask": sub,
                }
            )
    return out


class Fakes:
    """Data, detector and evaluation stand-ins; counts what was trained and evaluated."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
        self.digest = "data-1"
        self.trained: list[str] = []
        self.seeds: list[int] = []
        self.evaluated: list[tuple[str, str]] = []
        self.fail_at: int | None = None
        detector = tmp_path / "detector.safetensors"
        detector.write_bytes(b"a detector")
        monkeypatch.setattr(tables, "stage_data", lambda *a: None)
        monkeypatch.setattr(tables, "stage_detector", lambda *a: detector)
        monkeypatch.setattr(runs, "data_digest", lambda roots: self.digest)
        monkeypatch.setattr(runs, "dataset_episodes", lambda roots: TINY.episodes)
        monkeypatch.setattr(train_module, "load_samples", lambda dirs, split, c: _samples(split))
        monkeypatch.setattr(evaluate_module, "evaluate_seeds", self.evaluate)
        original = train_module.Trainer.__init__

        def counting_init(trainer: Any, cfg: Any, *a: Any, **kw: Any) -> None:
            self.trained.append(cfg.policy.variant)
            self.seeds.append(cfg.seed)
            original(trainer, cfg, *a, **kw)

        monkeypatch.setattr(train_module.Trainer, "__init__", counting_init)

    def evaluate(self, model: Path, start: int, episodes: int, **kw: Any) -> dict[str, Any]:
        if self.fail_at is not None and len(self.evaluated) == self.fail_at:
            raise KeyboardInterrupt  # the run is killed here
        self.evaluated.append((Path(model).parents[1].name, kw["mode"]))
        m = metrics(episodes, seq_share=0.5, seed=len(self.evaluated))
        m["config"] = {"mode": kw["mode"], "perception": kw["perception"]}
        return {"metrics": m, "episodes": []}


@pytest.fixture
def fakes(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Fakes:
    return Fakes(monkeypatch, tmp_path)


def _run(
    table: str, tmp_path: Path, seeds: tuple[int, ...] = (0,), **kw: Any
) -> tables.TableResult:
    return tables.reproduce_table(
        table,
        tmp_path / "out",
        TINY,
        seeds=seeds,
        results_dir=tmp_path / "results",
        workers=1,
        progress=False,
        log=lambda _: None,
        **kw,
    )


def test_table3_trains_ours_once_per_seed_and_evaluates_each_condition(
    fakes: Fakes, tmp_path: Path
) -> None:
    result = _run("table3", tmp_path, seeds=(0, 1))
    assert fakes.trained == ["ours", "ours"] and fakes.seeds == [0, 1]
    runs_used = {run for run, _ in fakes.evaluated}
    assert len(fakes.evaluated) == 3 * 2 + 3 and len(runs_used) == 3  # 2 seeds + the shipped
    assert result.rows["normal@0"] == "trained" and result.rows["illumination@1"] == "evaluated"
    assert result.rows["shipped-heldout_words@shipped"] == "evaluated"
    saved = json.loads((tmp_path / "results" / "table3.json").read_text())
    assert [r["status"] for r in saved["rows"]] == ["done"] * 6
    row = saved["rows"][1]
    assert row["paper"]["Seq"] == 0.62 and [s["n"] for s in row["seeds"]] == [3, 3]
    seq = [s["values"]["Seq"]["rate"] for s in row["seeds"]]
    assert row["values"]["Seq"]["mean"] == pytest.approx(statistics.mean(seq))
    assert row["values"]["Seq"]["sd"] == pytest.approx(statistics.stdev(seq))
    a, b = (tmp_path / "out" / "runs" / s["run"] for s in saved["rows"][0]["seeds"])
    assert a != b and [
        json.loads((r / "spec.json").read_text())["train"]["seed"] for r in (a, b)
    ] == [0, 1]
    assert json.loads((a / "spec.json").read_text())["data"] == "data-1"
    assert (a / "eval" / "cl-illumination-detector" / "metrics.json").is_file()
    md = (tmp_path / "results" / "table3.md").read_text()
    assert md == result.markdown and "Language (held-out words)" in md
    assert md.count("| 2 of 2 seeds |") == 3 and md.count("| shipped file |") == 3
    assert (
        saved["command"] == f"langpolicy reproduce table3 --scale tiny --out {tmp_path / 'out'} "
        f"--results {tmp_path / 'results'} --seeds 0,1"
    )
    assert (tmp_path / "results" / "table3.png").is_file()


def test_seeds_fill_the_table_one_seed_at_a_time(fakes: Fakes, tmp_path: Path) -> None:
    order = tables.work_order(TABLES["table1"], (0, 1))
    assert [(i, seed) for i, _, seed in order] == [
        (0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (5, 0), (6, None), (7, None),
        (0, 1), (1, 1), (2, 1), (3, 1), (4, 1), (5, 1),
    ]  # fmt: skip
    fakes.fail_at = 8  # killed after the first seed of every row and the shipped rows
    with pytest.raises(KeyboardInterrupt):
        _run("table1", tmp_path, seeds=(0, 1))
    saved = json.loads((tmp_path / "results" / "table1.json").read_text())
    assert [r["status"] for r in saved["rows"]] == ["partial"] * 6 + ["done"] * 2
    md = (tmp_path / "results" / "table1.md").read_text()
    assert md.count("| 1 of 2 seeds |") == 6


def test_a_row_with_no_finished_seed_is_pending_without_a_figure(
    fakes: Fakes, tmp_path: Path
) -> None:
    fakes.fail_at = 0
    with pytest.raises(KeyboardInterrupt):
        _run("table3", tmp_path, seeds=(0, 1, 2))
    saved = json.loads((tmp_path / "results" / "table3.json").read_text())
    assert all(r["status"] == "pending" and "values" not in r for r in saved["rows"])
    md = (tmp_path / "results" / "table3.md").read_text()
    assert md.count("| pending (0 of 3 seeds) |") == 3 and "no seed finished yet" in md


def test_a_second_call_redoes_nothing(fakes: Fakes, tmp_path: Path) -> None:
    _run("table3", tmp_path)
    before = (len(fakes.trained), len(fakes.evaluated))
    again = _run("table3", tmp_path)
    assert (len(fakes.trained), len(fakes.evaluated)) == before
    assert set(again.rows.values()) == {"cached"}


def test_rows_that_train_the_same_model_share_its_run_across_tables(
    fakes: Fakes, tmp_path: Path
) -> None:
    _run("table3", tmp_path)
    _run("table1", tmp_path)
    assert fakes.trained == ["ours", "full-rnn", "pay-attention"]  # ours: table3's run
    modes = [m for _, m in fakes.evaluated[6:]]
    # ours CL and the shipped policy's CL normal were evaluated for table3 already
    assert modes == ["gt", "cl", "gt", "cl", "gt", "gt"]
    assert len(list((tmp_path / "out" / "runs").iterdir())) == 3


def test_a_killed_table_continues_where_it_stopped(fakes: Fakes, tmp_path: Path) -> None:
    fakes.fail_at = 3  # killed while evaluating the 4th row
    with pytest.raises(KeyboardInterrupt):
        _run("table1", tmp_path)
    saved = json.loads((tmp_path / "results" / "table1.json").read_text())
    assert [r["status"] for r in saved["rows"]] == ["done"] * 3 + ["pending"] * 5
    trained_before = list(fakes.trained)
    fakes.fail_at = None
    result = _run("table1", tmp_path)
    assert fakes.trained == [*trained_before, "ours"]  # pay-attention's run was finished
    assert list(result.rows.values()) == [
        "cached", "cached", "cached", "evaluated", "trained", "evaluated", "evaluated",
        "evaluated",
    ]  # fmt: skip


def test_selected_rows_train_alone_and_finished_rows_come_from_the_cache(
    fakes: Fakes, tmp_path: Path
) -> None:
    first = _run("table1", tmp_path, rows=[3, 4])  # PayAttention! (GT, CL): one run
    assert fakes.trained == ["pay-attention"] and len(fakes.evaluated) == 2
    assert list(first.rows) == ["pay-attention-gt@0", "pay-attention-cl@0"]
    saved = json.loads((tmp_path / "results" / "table1.json").read_text())
    assert [r["status"] for r in saved["rows"]] == ["pending"] * 2 + ["done"] * 2 + ["pending"] * 4
    second = _run("table1", tmp_path, rows=[1, 2])  # another process's share of the table
    assert fakes.trained == ["pay-attention", "full-rnn"]
    assert second.rows["pay-attention-cl@0"] == "cached"  # filled in, not redone
    saved = json.loads((tmp_path / "results" / "table1.json").read_text())
    assert [r["status"] for r in saved["rows"]] == ["done"] * 4 + ["pending"] * 4


def test_cached_only_writes_what_is_finished_and_runs_nothing(fakes: Fakes, tmp_path: Path) -> None:
    empty = _run("table1", tmp_path, cached_only=True)
    assert fakes.trained == [] and fakes.evaluated == [] and empty.rows == {}
    assert [r["status"] for r in empty.results["rows"]] == ["pending"] * 8
    _run("table1", tmp_path, rows=[3, 4])
    before = (list(fakes.trained), list(fakes.evaluated))
    seen = _run("table1", tmp_path, cached_only=True)
    assert (fakes.trained, fakes.evaluated) == before
    assert seen.rows == {"pay-attention-gt@0": "cached", "pay-attention-cl@0": "cached"}
    argv = ["reproduce", "table1", "--scale", "small", "--out", "d", "--cached-only"]
    assert build_parser().parse_args(argv).cached_only


def test_rows_out_of_range_are_refused_and_the_cli_parses_ranges(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"rows must be numbers from 1 to 8 \(table1 has 8"):
        tables.reproduce_table("table1", tmp_path / "o", TINY, rows=[9])
    assert not (tmp_path / "o").exists()
    args = build_parser().parse_args(
        ["reproduce", "table2", "--scale", "small", "--out", "d", "--rows", "7-9,13"]
    )
    assert args.rows == [7, 8, 9, 13]
    with pytest.raises(SystemExit):
        build_parser().parse_args(["reproduce", "table2", "--scale", "small", "--out", "d",
                                   "--rows", "9-7"])  # fmt: skip


def test_other_data_another_seed_or_another_config_is_another_run(
    fakes: Fakes, tmp_path: Path
) -> None:
    _run("table3", tmp_path)
    fakes.digest = "data-2"
    _run("table3", tmp_path)
    assert fakes.trained == ["ours", "ours"]
    keys = {p.name for p in (tmp_path / "out" / "runs").iterdir()}
    assert len(keys) == 2
    spec = runs.TrainSpec(PolicyConfig(), 10)
    assert spec.key("a") == spec.key("a") != spec.key("b")
    assert spec.key("a") != replace(spec, seed=1).key("a")
    assert spec.key("a") != replace(spec, steps=11).key("a")
    assert spec.key("a") != replace(spec, episodes=3).key("a")
    assert spec.key("a") != replace(spec, policy=PolicyConfig(variant="ff-step")).key("a")
    assert replace(spec, seed=4).train_config().seed == 4
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        runs.TrainSpec(PolicyConfig(), 10, seed=-1)
    with pytest.raises(ValueError, match="steps must be an integer >= 1"):
        runs.TrainSpec(PolicyConfig(), 0)


def test_given_data_and_detector_replace_the_generated_ones(
    fakes: Fakes, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def must_not_run(*a: Any) -> None:
        raise AssertionError("a stage ran although its output was given")

    monkeypatch.setattr(tables, "stage_data", must_not_run)
    monkeypatch.setattr(tables, "stage_detector", must_not_run)
    train, val = tmp_path / "mine" / "train", tmp_path / "mine" / "val"
    for d in (train, val):
        d.mkdir(parents=True)
        (d / "manifest.json").write_text("{}")
    detector = tmp_path / "mine" / "detector.safetensors"
    detector.write_bytes(b"my detector")
    result = _run("table3", tmp_path, data=[train, val], detector=detector)
    assert result.results["data"] == {"train": [str(train)], "val": [str(val)], "train_episodes": 4}
    assert f"given datasets {train} (training, 4 episodes)" in result.markdown
    assert result.results["detector"] == str(detector)
    assert "given datasets" in result.markdown and f"Detector: {detector}" in result.markdown
    with pytest.raises(ValueError, match="is not a dataset"):
        _run("table3", tmp_path, data=[train, tmp_path / "nowhere"], detector=detector)
    with pytest.raises(ValueError, match="is not a file"):
        _run("table3", tmp_path, data=[train, val], detector=tmp_path / "none.safetensors")


def test_a_dataset_size_row_trains_on_the_first_episodes(fakes: Fakes, tmp_path: Path) -> None:
    row = Row("data-20000", "Dataset size 20,000", samples=20_000)
    assert row.episodes(TINY.episodes) == 2 and row.episodes(20_000) == 10_000
    assert Row("ours", "Our model").episodes(TINY.episodes) is None
    spec = runs.TrainSpec(
        row.policy_config(TINY.policy or PolicyConfig()), 2, episodes=row.episodes(TINY.episodes)
    )
    done = runs.train_run(tmp_path / "run", spec, "d", [], [], log=lambda _: None)
    assert done["episodes"] == 2 and done["samples"] == 4
    assert done["step"] == 2 and done["seed"] == 0


def test_a_run_that_stops_short_of_its_steps_is_not_called_done(
    fakes: Fakes, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = runs.TrainSpec(TINY.policy or PolicyConfig(), 3)
    original = train_module.Trainer.run
    monkeypatch.setattr(train_module.Trainer, "run", lambda self: original(self, until=2))
    with pytest.raises(ReproduceError, match="stopped at step 2 of 3"):
        runs.train_run(tmp_path / "run", spec, "d", [], [], log=lambda _: None)
    assert runs.trained(tmp_path / "run") is None
    monkeypatch.setattr(train_module.Trainer, "run", original)
    done = runs.train_run(tmp_path / "run", spec, "d", [], [], log=lambda _: None)
    assert done["step"] == 3 and runs.trained(tmp_path / "run") == done


def test_a_killed_evaluation_resumes_and_one_with_other_arguments_is_set_aside(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from langpolicy.reproduce.rows import EvalSpec

    model, detector = tmp_path / "m.safetensors", tmp_path / "d.safetensors"
    model.write_bytes(b"model")
    detector.write_bytes(b"detector 1")
    seen: list[list[str]] = []

    def evaluate_seeds(model: Path, start: int, episodes: int, **kw: Any) -> dict[str, Any]:
        out = Path(kw["out"])
        seen.append(sorted(p.name for p in out.iterdir()))
        with open(out / "episodes.jsonl", "a") as fh:
            fh.write("{}\n")
        if len(seen) == 1:
            raise KeyboardInterrupt  # killed after one episode
        return {"metrics": metrics(episodes), "episodes": []}

    monkeypatch.setattr(evaluate_module, "evaluate_seeds", evaluate_seeds)
    where, ev = tmp_path / "eval", EvalSpec()
    with pytest.raises(KeyboardInterrupt):
        runs.evaluate_model(model, where, ev, 3, detector, 1, False)
    got, was = runs.evaluate_model(model, where, ev, 3, detector, 1, False)
    assert seen[1] == ["episodes.jsonl", "pending.json"] and not was  # resumed in place
    assert runs.evaluate_model(model, where, ev, 3, detector, 1, False) == (got, True)
    detector.write_bytes(b"detector 2")  # another detector: the old episodes are kept aside
    runs.evaluate_model(model, where, ev, 3, detector, 1, False)
    assert seen[2] == ["pending.json"]
    old = tmp_path / "eval.old-1"
    assert (old / "episodes.jsonl").read_text() == "{}\n{}\n" and (old / "stamp.json").is_file()


def test_an_interrupted_run_resumes_from_its_last_checkpoint(
    fakes: Fakes, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = runs.TrainSpec(TINY.policy or PolicyConfig(), 4)
    trainer = train_module.Trainer(
        spec.train_config(), _samples("train"), None, tmp_path / "run" / "train", log=print
    )
    trainer.run(until=1)  # killed after one step: "last" holds step 1
    resumed: list[int] = []
    original = train_module.Trainer.resume

    def recording_resume(self: Any) -> None:
        original(self)
        resumed.append(self.step)

    monkeypatch.setattr(train_module.Trainer, "resume", recording_resume)
    done = runs.train_run(tmp_path / "run", spec, "d", [], [], log=lambda _: None)
    assert resumed == [1] and done["step"] == 4


def test_an_unknown_table_or_bad_seeds_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown table 'table9'"):
        tables.reproduce_table("table9", tmp_path, TINY)
    for seeds in ((), (0, 0), (-1,)):
        with pytest.raises(ValueError, match="seeds must be distinct integers >= 0"):
            tables.reproduce_table("table1", tmp_path, TINY, seeds=seeds)
    assert not any(tmp_path.iterdir())
