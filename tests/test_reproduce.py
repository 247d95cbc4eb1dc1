"""`langpolicy reproduce`: a tiny scale end to end, skipped stages on a rerun, refused scales."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import pytest

from langpolicy.cli import build_parser, main
from langpolicy.errors import InvalidInputError
from langpolicy.perception.network import NetworkConfig
from langpolicy.policy.model import PolicyConfig
from langpolicy.reproduce import (
    CONDITIONS,
    PAPER,
    SCALES,
    SMALL,
    TABLE_COLUMNS,
    ReproduceError,
    ReproduceResult,
    ReproduceScale,
    reproduce,
)

TINY = ReproduceScale(
    name="tiny",
    episodes=3,
    val_episodes=2,
    detector_scenes=2,
    detector_val_scenes=2,
    detector_steps=3,
    policy_steps=3,
    eval_episodes=1,
    detector_network=NetworkConfig(widths=(4, 4, 8, 8), head=4),
    policy=PolicyConfig(encoder="trainable", trajectory_points=4),
)
STAGES = ("data", "detector", "policy", "evaluate", "table")


def _run(out: Path, scale: ReproduceScale) -> tuple[ReproduceResult, list[str]]:
    lines: list[str] = []
    result = reproduce(out, scale, workers=1, progress=False, log=lines.append)
    return result, lines


def _stage_lines(lines: list[str], word: str) -> list[str]:
    return [s for s in STAGES if any(f"] {s}: {word}" in line for line in lines)]


@pytest.fixture(scope="module")
def first_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, ReproduceResult, list[str]]:
    out = tmp_path_factory.mktemp("reproduce") / "run"
    result, lines = _run(out, TINY)
    return out, result, lines


def test_a_tiny_scale_runs_every_stage_and_writes_the_table(
    first_run: tuple[Path, ReproduceResult, list[str]],
) -> None:
    out, result, lines = first_run
    assert result.stages == {s: "done" for s in STAGES}
    assert _stage_lines(lines, "started") == list(STAGES)
    assert _stage_lines(lines, "done in") == list(STAGES)
    saved = json.loads((out / "reproduce.json").read_text())
    assert saved["scale"] == TINY.to_dict()
    for d in ("train", "val"):
        assert json.loads((out / "data" / d / "manifest.json").read_text())["status"] == "complete"
    assert (out / "detector" / "best.safetensors").is_file()
    assert (out / "policy" / "best.safetensors").is_file()
    for condition in CONDITIONS:
        metrics = json.loads((out / "eval" / condition / "metrics.json").read_text())
        assert metrics["n"] == 1 and metrics["config"]["perception"] == "detector"
        for key, value in CONDITIONS[condition].items():
            assert metrics["config"][key] is value
        assert (out / "eval" / condition / "episodes.jsonl").is_file()
    table = json.loads((out / "table.json").read_text())
    assert list(table["rows"]) == list(CONDITIONS)
    assert table["columns"] == list(TABLE_COLUMNS)
    row = table["rows"]["normal"]
    assert {"Pick", "Pour", "Seq", "pour_given_pick", "Dtc", "PIn", "QDif", "MAE"} <= set(row)
    assert set(row["Dtc"]) == set(row["MAE"]) == {"pick", "pour"}
    md = (out / "table.md").read_text()
    assert md == result.table_md
    header = md.splitlines()[0]
    for column in TABLE_COLUMNS:
        assert f" {column} " in header
    body = [line for line in md.splitlines() if line.startswith("| ")][1:]
    assert [line.split(" | ")[0].lstrip("| ") for line in body] == list(CONDITIONS)
    assert md in "\n".join(lines) + "\n"  # printed at the end


def test_a_second_call_skips_every_stage(
    first_run: tuple[Path, ReproduceResult, list[str]],
) -> None:
    out, _, _ = first_run
    mtimes = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    result, lines = _run(out, TINY)
    assert result.stages == {s: "skipped" for s in STAGES}
    assert _stage_lines(lines, "skipped") == list(STAGES)
    assert not _stage_lines(lines, "started")
    changed = [p for p in out.rglob("*") if p.is_file() and mtimes.get(p) != p.stat().st_mtime_ns]
    assert [p for p in changed if ".lock" not in p.name] == []


def test_a_missing_evaluation_is_redone_alone(
    first_run: tuple[Path, ReproduceResult, list[str]], tmp_path: Path
) -> None:
    out = tmp_path / "run"
    shutil.copytree(first_run[0], out)
    shutil.rmtree(out / "eval" / "push")
    result, lines = _run(out, TINY)
    assert result.stages["evaluate"] == "done"
    assert [line.split(":")[0].strip() for line in lines if line.startswith("  ")] == ["push"]
    assert (out / "eval" / "push" / "metrics.json").is_file()


def test_another_scale_in_the_same_directory_is_refused(
    first_run: tuple[Path, ReproduceResult, list[str]],
) -> None:
    out, _, _ = first_run
    before = (out / "reproduce.json").read_text()
    with pytest.raises(ReproduceError, match=r"made with scale 'tiny', not 'small'"):
        _run(out, SMALL)
    with pytest.raises(ReproduceError, match=r"'tiny', not 'tiny'.*policy_steps"):
        _run(out, replace(TINY, policy_steps=4))
    assert (out / "reproduce.json").read_text() == before


def test_the_cli_refuses_another_scale_naming_both(
    first_run: tuple[Path, ReproduceResult, list[str]], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["reproduce", "--scale", "paper", "--out", str(first_run[0])]) == 2
    err = capsys.readouterr().err
    assert "'tiny'" in err and "'paper'" in err


def test_the_shipped_scales() -> None:
    assert set(SCALES) == {"small", "medium", "paper"}
    medium = SCALES["medium"]
    assert (medium.episodes, medium.policy_steps, medium.eval_episodes) == (4000, 12000, 100)
    assert (SMALL.episodes, SMALL.val_episodes, SMALL.eval_episodes) == (600, 60, 50)
    assert (SMALL.detector_scenes, SMALL.detector_steps, SMALL.policy_steps) == (1500, 1200, 3000)
    assert SMALL.conditions == ("normal",)
    assert (PAPER.episodes, PAPER.val_episodes, PAPER.eval_episodes) == (5000, 150, 200)
    assert (PAPER.detector_scenes, PAPER.detector_steps, PAPER.policy_steps) == (6000, 3500, 20000)
    assert PAPER.conditions == tuple(CONDITIONS)
    assert tuple(CONDITIONS) == ("normal", "illumination", "heldout_words", "push")
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices["reproduce"]  # type: ignore[union-attr]
    scale = next(a for a in sub._actions if a.dest == "scale")
    assert tuple(scale.choices) == tuple(SCALES)


@pytest.mark.parametrize(
    "change",
    [{"episodes": 0}, {"eval_episodes": True}, {"conditions": ()}, {"conditions": ("rain",)}],
)
def test_a_bad_scale_is_refused(change: dict[str, object]) -> None:
    with pytest.raises(InvalidInputError):
        replace(TINY, **change)  # type: ignore[arg-type]


def test_an_unknown_scale_name_or_bad_workers_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="unknown scale 'huge'"):
        reproduce(tmp_path, "huge")
    with pytest.raises(InvalidInputError, match="workers"):
        reproduce(tmp_path, TINY, workers=0)
    assert not any(tmp_path.iterdir())


def test_a_directory_holding_something_else_is_refused(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ReproduceError, match=r"not empty and holds no reproduce\.json"):
        _run(tmp_path, TINY)
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_the_cli_rejects_an_unknown_scale(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["reproduce", "--scale", "bogus", "--out", "unused"])
    assert exc.value.code == 2
    assert "invalid choice: 'bogus'" in capsys.readouterr().err
