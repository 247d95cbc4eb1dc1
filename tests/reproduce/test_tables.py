"""`reproduce tableN` at a tiny fake scale: every row trained once per training seed (the
seed in the run's key and passed to the trainer), runs cached by the hash of their config,
seed and data, finished runs skipped, a killed table or evaluation continued, budgets in
steps only, the shipped policy's rows; the paper's figures; the CLI."""

from __future__ import annotations

import json
import re
import statistics
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import langpolicy.evaluate.evaluate as evaluate_module
import langpolicy.train as train_module
from langpolicy.cli import build_parser, main
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.variants import VARIANTS
from langpolicy.reproduce import runs, tables
from langpolicy.reproduce.paper import PAPER_FIGURES
from langpolicy.reproduce.rows import TABLES, Row, check_tables
from langpolicy.reproduce.scale import ReproduceError, ReproduceScale

from .fakes import metrics

PAPER_TABLES = Path(__file__).parent / "data" / "paper_tables.tex"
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


def test_a_run_in_use_by_another_process_is_waited_for(tmp_path: Path) -> None:
    """Single-threaded and clock-free: the other holder lets go when it is told that we wait
    (the log line comes before the blocking call), and the lock is ours inside the block."""
    import fcntl

    run = tmp_path / "runs" / "abc"
    run.mkdir(parents=True)
    said: list[str] = []

    def held() -> bool:
        """Whether anyone holds the run's lock (probed through a file of our own)."""
        with open(run / ".lock", "a") as probe:
            try:
                fcntl.flock(probe, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return True
            fcntl.flock(probe, fcntl.LOCK_UN)
            return False

    with open(run / ".lock", "a") as other:  # another process's open file holds the run
        fcntl.flock(other, fcntl.LOCK_EX)

        def log(line: str) -> None:
            said.append(line)
            assert held()  # still the other's when we are told to wait
            fcntl.flock(other, fcntl.LOCK_UN)  # the other finishes

        with runs.run_lock(run, log):
            assert said == ["  run abc is busy in another process; waiting for it"]
            assert held()  # ours now
        assert not held()  # released on leaving the block
    with runs.run_lock(run, said.append):  # a free run is taken without a word
        assert held()
    assert len(said) == 1 and not held()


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


def test_a_run_has_no_wall_clock_budget_and_old_runs_are_not_reused() -> None:
    """Version 2 of a run's payload: the steps are the whole budget. A version-1 key (the
    same config under a 12-minute budget, langpolicy 19b207f) no longer matches."""
    from langpolicy.reproduce.scale import SHIPPED_RECIPE

    spec = runs.TrainSpec(SHIPPED_RECIPE, 12000)
    payload = spec.payload("abc")
    assert payload["version"] == 2 and "budget_minutes" not in payload
    assert payload["train"]["budget_minutes"] == 0.0 and payload["train"]["seed"] == 0
    assert spec.key("abc") != "a86ca817143ecacc"  # that config's version-1 key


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


def test_the_tables_cover_every_variant_and_the_papers_rows() -> None:
    check_tables()
    used = {r.variant for t in TABLES.values() for r in t.rows}
    assert used == set(VARIANTS)
    assert [r.evaluation.mode for r in TABLES["table1"].rows] == ["gt", "cl"] * 4
    conditions = [r.evaluation.condition for r in TABLES["table3"].rows]
    assert conditions == ["normal", "illumination", "heldout_words"] * 2
    for name in ("table1", "table3"):  # ours twice: the table's recipe, the shipped file
        shipped = [r for r in TABLES[name].rows if r.shipped]
        ours = [r for r in TABLES[name].rows if r.variant == "ours" and not r.shipped]
        assert [r.evaluation for r in shipped] == [r.evaluation for r in ours]
    assert not any(r.shipped for r in TABLES["table2"].rows)
    bad = replace(TABLES["table1"], rows=(Row("x", "x", "full-rnn", shipped=True),))
    with pytest.raises(ValueError, match="a shipped row trains nothing"):
        check_tables({"table1": bad})
    for name, table in TABLES.items():
        for r in table.rows:
            assert (r.key in PAPER_FIGURES[name]) == r.paper, (name, r.key)
            if r.paper:
                assert set(PAPER_FIGURES[name][r.key]) == set(table.columns)


def _tex_rows(tex: str, label: str) -> list[list[float]]:
    body = tex[: tex.index(f"\\label{{{label}}}")]
    body = body[body.rindex("\\begin{tabular") :]
    rows = []
    for line in body.split("\\\\"):
        cells = [c.strip() for c in line.split("&")]
        numbers = [re.sub(r"\\textbf\{([^}]*)\}", r"\1", c) for c in cells]
        values = [float(c) for c in numbers if re.fullmatch(r"[0-9]+\.[0-9]+", c)]
        if len(values) >= 6:
            rows.append(values)
    return rows


def test_the_papers_figures_are_the_ones_in_its_latex_source() -> None:
    tex = PAPER_TABLES.read_text()
    for name, label in (("table1", "tab:baselines"), ("table2", "tab:results")):
        figures = PAPER_FIGURES[name]
        keys = [r.key for r in TABLES[name].rows if r.paper]
        ours = [[figures[k][c] for c in TABLES[name].columns] for k in keys]
        assert _tex_rows(tex, label) == ours, name
    generalization = _tex_rows(tex, "tab:generalization")
    t3 = [[PAPER_FIGURES["table3"][k][c] for c in TABLES["table3"].columns] for k in
          ("illumination", "heldout_words", "normal")]  # fmt: skip
    assert generalization == t3


def test_the_cli_takes_a_table_seeds_and_a_results_directory(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = build_parser().parse_args(["reproduce", "table2", "--scale", "paper", "--out", "d"])
    assert (args.table, args.seeds, args.results) == ("table2", None, "docs/results")
    seen: dict[str, Any] = {}
    monkeypatch.setattr(tables, "reproduce_table", lambda *a, **kw: seen.update(a=a, kw=kw))
    argv = ["reproduce", "table1", "--scale", "small", "--out", str(tmp_path / "o")]
    assert main([*argv, "--results", str(tmp_path / "r")]) == 0
    assert seen["a"] == ("table1", str(tmp_path / "o"), "small")
    assert "seeds" not in seen["kw"] and seen["kw"]["results_dir"] == str(tmp_path / "r")
    assert main([*argv, "--seeds", "0-1,5"]) == 0 and seen["kw"]["seeds"] == [0, 1, 5]
    with pytest.raises(SystemExit):
        main([*argv, "--seeds", "-1"])
    assert "training seeds from 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # no wall-clock budget any more
        main([*argv, "--budget-minutes", "90"])
    assert "unrecognized arguments: --budget-minutes" in capsys.readouterr().err
    assert main(["reproduce", "--scale", "small", "--out", "o", "--seeds", "0"]) == 2
    assert "--seeds applies to table1|table2|table3" in capsys.readouterr().err
    assert main([*argv, "--data", "tr", "va", "--detector", "d.safetensors"]) == 0
    assert seen["kw"]["data"] == ["tr", "va"] and seen["kw"]["detector"] == "d.safetensors"
    assert main(["reproduce", "--scale", "small", "--out", "o", "--detector", "d"]) == 2
    assert "--detector applies to table1|table2|table3" in capsys.readouterr().err


def test_an_unknown_table_or_bad_seeds_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown table 'table9'"):
        tables.reproduce_table("table9", tmp_path, TINY)
    for seeds in ((), (0, 0), (-1,)):
        with pytest.raises(ValueError, match="seeds must be distinct integers >= 0"):
            tables.reproduce_table("table1", tmp_path, TINY, seeds=seeds)
    assert not any(tmp_path.iterdir())
