"""Smoke runs of `langpolicy run` and `langpolicy evaluate` write every file they promise."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from langpolicy.cli import main
from langpolicy.policy.checkpoint import save_policy
from policy.conftest import make_policy


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("model") / "tiny.safetensors"
    save_policy(make_policy(), path, {"max_pick_steps": 6, "max_pour_steps": 6})
    return path


PICK_GREEN = "pick up the green cup"
"""Seed 1000005's scene holds a green and a red cup, and its own task is the red one, so the
sentence is not the seed's task."""
POUR_YELLOW = "pour it all into the large yellow bowl"


def test_run_writes_film_plots_and_summary(
    tiny_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", PICK_GREEN, "--then", POUR_YELLOW, "--seed", "1000005"]
    assert main([*argv, "--out", str(tmp_path), "--model", str(tiny_model)]) == 0
    for name in ("episode.mp4", "attention.png", "trajectories.png", "summary.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert (summary["pick_text"], summary["pour_text"]) == (PICK_GREEN, POUR_YELLOW)
    assert summary["seed"] == 1000005
    assert summary["scene"] == [
        "cup-green", "cup-red", "bowl-small-square-pink", "bowl-large-square-yellow",
        "bowl-small-square-red", "bowl-small-round-pink",
    ]  # fmt: skip
    assert summary["intended_by_seed"] == {"cup": "cup-red", "bowl": "bowl-small-square-pink"}
    assert summary["perception"] == "detector"
    assert set(summary["attended"]) == {"pick", "pour"}
    episode = summary["episode"]
    for sub in ("pick", "pour"):
        attention = episode[f"{sub}_attention"]
        assert sum(attention.values()) == pytest.approx(1.0, abs=1e-5)
        top = max(attention, key=attention.__getitem__)
        assert summary["attended"][sub] == top == episode[f"{sub}_attended"]
    # six steps a sub-task: nothing is grasped or poured, whatever the target
    assert episode["pick_success"] is False and episode["pour_success"] is False
    assert episode["grasp"] is None and episode["pour_event"] is None
    assert episode["particles_in_cup"] == episode["particles_total"] == 24
    out = capsys.readouterr().out.splitlines()
    pick_line = next(line for line in out if line.startswith("pick:"))
    assert summary["attended"]["pick"] in pick_line
    assert any(line.startswith("pour:") for line in out)
    # judged against the sentences: the green cup and the large yellow bowl they name
    assert "pick failed: cup-green not held" in out
    assert (
        "pour failed: 0/24 particles into bowl-large-square-yellow; poured 0% of the cup "
        "('all' asked: does not fit)"
    ) in out
    assert out[-1].startswith("wrote ")
    assert str(tmp_path / "attention.png") in out[-1] and str(tmp_path / "episode.mp4") in out[-1]


def test_evaluate_writes_metrics_and_one_line_per_episode(tiny_model: Path, tmp_path: Path) -> None:
    code = main(
        [
            "evaluate",
            "--model",
            str(tiny_model),
            "--episodes",
            "2",
            "--seed",
            "1000000",
            "--workers",
            "1",
            "--no-expert-filter",
            "--perception",
            "oracle",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for key in (
        "n",
        "pick",
        "pour",
        "seq",
        "pour_given_pick",
        "attention_accuracy",
        "n_skipped",
        "n_blowup",
        "n_timeout",
        "success_constants",
    ):
        assert key in metrics, key
    assert metrics["n"] == 2 and metrics["n_skipped"] == 0
    assert metrics["seq"]["rate"] == 0.0 and metrics["seq"]["n"] == 2  # 6 steps: no pick
    lines = (tmp_path / "episodes.jsonl").read_text().splitlines()
    assert [json.loads(x)["seed"] for x in lines] == [1000000, 1000001]
    assert {"pick_success", "pour_success", "cup", "bowl", "quantity"} <= set(json.loads(lines[0]))


def test_evaluate_refuses_training_seeds(
    tiny_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        main(["evaluate", "--model", str(tiny_model), "--seed", "5", "--out", str(tmp_path)]) == 2
    )
    assert "must be >= 1000000" in capsys.readouterr().err


def test_run_without_a_model_says_how_to_get_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(
        [
            "run",
            "pick up the cup",
            "--seed",
            "1000000",
            "--out",
            str(tmp_path),
            "--model",
            str(tmp_path / "missing.safetensors"),
        ]
    )
    assert code == 2
    assert "policy train" in capsys.readouterr().err


def test_demo_runs_a_policy_on_a_new_scene_and_writes_its_files(
    tiny_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        main(["demo", "--seed", "1000007", "--model", str(tiny_model), "--out", str(tmp_path)]) == 0
    )
    assert (tmp_path / "episode.mp4").is_file() and (tmp_path / "summary.json").is_file()
    assert "scene 1000007" in capsys.readouterr().out


def test_policy_export_sets_the_phase_floor(tmp_path: Path) -> None:
    from langpolicy.policy.checkpoint import load_policy

    src, out = tmp_path / "trained.safetensors", tmp_path / "shipped.safetensors"
    save_policy(make_policy(), src)
    assert main(["policy", "export", str(src), "--out", str(out), "--phase-floor", "0.7"]) == 0
    assert load_policy(out).config.phase_floor == 0.7


def test_policy_export_sets_the_phase_ceiling_and_refuses_a_snap_without_sentences(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from langpolicy.policy.checkpoint import load_policy

    src, out = tmp_path / "trained.safetensors", tmp_path / "shipped.safetensors"
    save_policy(make_policy(), src)
    assert main(["policy", "export", str(src), "--out", str(out), "--phase-ceiling", "2.5"]) == 0
    assert load_policy(out).config.phase_ceiling == 2.5
    assert main(["policy", "export", str(src), "--out", str(out), "--snap-sentence"]) != 0
    assert "--sentence-bank" in capsys.readouterr().err
