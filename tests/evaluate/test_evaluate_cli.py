"""Smoke runs of `langpolicy evaluate` with a tiny policy: every metric and record key."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from langpolicy.cli import main
from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.perception import make_perception
from langpolicy.lang.vocabulary import HELDOUT_WORDS
from langpolicy.policy.checkpoint import save_policy
from policy.conftest import make_policy

METRIC_KEYS = (
    "n", "pick", "pour", "seq", "pour_given_pick", "dtc", "attention_accuracy", "mae", "dst",
    "pin", "qdif", "by_features", "n_skipped", "n_blowup", "n_timeout", "success_constants",
)  # fmt: skip
EPISODE_KEYS = (
    "seed", "pick_text", "pour_text", "cup", "bowl", "quantity", "pick_success",
    "pour_success", "pick_attended", "pour_attended", "pick_attention", "pour_attention",
    "particles_in_target", "particles_elsewhere", "particles_in_cup", "grasp", "pour_event",
    "mae", "pour_features", "status",
)  # fmt: skip


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("model") / "tiny.safetensors"
    save_policy(make_policy(), path, {"max_pick_steps": 6, "max_pour_steps": 6})
    return path


def evaluate(model: Path, out: Path, *extra: str) -> int:
    args = ["evaluate", "--model", str(model), "--workers", "1", "--out", str(out)]
    return main([*args, "--perception", "oracle", *extra])


def test_evaluate_writes_every_metric_and_every_episode_key(
    tiny_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert evaluate(tiny_model, tmp_path, "--episodes", "2", "--seed", "1000000") == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for key in METRIC_KEYS:
        assert key in metrics, key
    prov = metrics["provenance"]  # the machine and versions that made these figures
    assert isinstance(prov["threads"], int) and isinstance(prov["torch"], str)
    lines = [json.loads(x) for x in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    assert [e["seed"] for e in lines] == [1_000_000, 1_000_001]  # both experts succeed
    for key in EPISODE_KEYS:
        assert key in lines[0], key
    # Six steps per sub-task cannot grasp or pour: every value is known without the policy.
    assert metrics["n"] == 2 and metrics["n_skipped"] == 0
    zero_of_two = [0.0, 3.841459 / 5.841459]  # Wilson at 0/2 by hand: z^2 / (n + z^2)
    for key in ("pick", "pour", "seq"):
        assert metrics[key]["rate"] == 0.0 and metrics[key]["n"] == 2, key
        assert metrics[key]["ci95"] == pytest.approx(zero_of_two, abs=1e-6), key
    assert metrics["pour_given_pick"] == {"rate": 0.0, "ci95": [0.0, 1.0], "n": 0}
    assert metrics["dtc"] == {"pick": 0.0, "pour": 0.0}  # no grasp, no pour: wrong
    assert metrics["dst"]["n"] == {"pick": 0, "pour": 0} and metrics["dst"]["pick"] is None
    assert metrics["pin"] == {"mean": None, "n": 0}
    assert metrics["qdif"]["rate"] == 0.0 and metrics["qdif"]["n"] == 2
    assert (metrics["n_blowup"], metrics["n_timeout"]) == (0, 2)  # both ran out of steps
    for e in lines:
        assert e["pick_success"] is False and e["pour_success"] is False
        assert e["grasp"] is None and e["pour_event"] is None
        assert e["particles_in_cup"] == e["particles_total"] == 24
        assert e["particles_in_target"] == e["particles_elsewhere"] == 0
        assert e["status"] == "timeout"
        assert e["mae"]["pick"] > 0  # against the expert, who moved
        assert set(e["pick_attention"]) == set(e["pick"]["candidate_ids"])
        assert sum(e["pick_attention"].values()) == pytest.approx(1.0, abs=1e-5)
    attended = [e["pick_attended"] == e["cup"] for e in lines]
    assert metrics["attention_accuracy"]["pick"] == sum(attended) / 2
    assert metrics["mae"]["pick"] == pytest.approx(sum(e["mae"]["pick"] for e in lines) / 2)
    assert metrics["mae"]["n"] == {"pick": 2, "pour": 2}
    features = [e["pour_features"] for e in lines]
    assert {k: v["n"] for k, v in metrics["by_features"].items() if v["n"]} == {
        f: features.count(f) for f in set(features)
    }
    assert metrics["qdif"]["thresholds"] == {"some": [0.125, 0.7], "all": [0.9, 1.0]}
    out = capsys.readouterr().out
    assert "Dtc" in out and "QDif" in out and "pour_given_pick" in out
    assert "time-outs 2" in out


def test_a_seed_whose_expert_fails_is_skipped_and_replaced(
    tiny_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from types import SimpleNamespace

    import langpolicy.expert.rollout as rollout

    failing = {1_000_001, 1_000_002}
    ran: list[int] = []

    def expert(scene: Any, **kw: Any) -> Any:
        ran.append(scene.seed)
        states = np.zeros((5, 7))
        sub = SimpleNamespace(states=states)
        return SimpleNamespace(success=scene.seed not in failing, pick=sub, pour=sub)

    monkeypatch.setattr(rollout, "run_expert", expert)
    assert evaluate(tiny_model, tmp_path, "--episodes", "2", "--seed", "1000000") == 0
    lines = [json.loads(x) for x in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    assert [e["seed"] for e in lines] == [1_000_000, 1_000_003]  # the next good seed
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["n"] == 2 and metrics["n_skipped"] == 2
    assert metrics["seeds"]["skipped"] == [1_000_001, 1_000_002]
    assert metrics["pick"]["n"] == 2  # skipped seeds are in no denominator
    assert set(ran) >= {1_000_000, 1_000_001, 1_000_002, 1_000_003}
    # without the filter the failing seeds are evaluated like any other
    assert evaluate(tiny_model, tmp_path / "all", "--episodes", "2", "--seed", "1000001",
                    "--no-expert-filter") == 0  # fmt: skip
    lines = [json.loads(x) for x in (tmp_path / "all" / "episodes.jsonl").read_text().splitlines()]
    assert [e["seed"] for e in lines] == [1_000_001, 1_000_002]
    assert json.loads((tmp_path / "all" / "metrics.json").read_text())["n_skipped"] == 0


def test_tasks_in_gt_mode_with_every_variation_and_videos(tiny_model: Path, tmp_path: Path) -> None:
    tasks = tmp_path / "tasks.jsonl"
    rows = [
        {"seed": 1_000_000, "cup": "cup-green", "bowl": "bowl-small-round-red",
         "quantity": "all", "pick_text": "lift the green mug"},
        {"seed": 1_000_000, "pour_text": "empty it into the blue one"},
    ]  # fmt: skip
    tasks.write_text("".join(json.dumps(r) + "\n" for r in rows))
    out = tmp_path / "eval"
    code = evaluate(
        tiny_model, out, "--tasks", str(tasks), "--mode", "gt", "--push", "--illumination",
        "--heldout-words", "--video",
    )  # fmt: skip
    assert code == 0
    lines = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    first, second = lines
    assert (first["cup"], first["bowl"], first["quantity"]) == (
        "cup-green",
        "bowl-small-round-red",
        "all",
    )
    assert first["pick_text"] == "lift the green mug" and first["pour_text"]
    assert second["cup"] == "cup-red" and second["pour_text"] == "empty it into the blue one"
    assert first["mode"] == "gt" and first["mae"]["pick"] > 0  # the tiny policy is no expert
    assert first["expert_success"] is True and first["pick_success"] is False
    # --heldout-words: the generated pour sentence uses at least one held-out word
    assert any(f" {w} " in f" {first['pour_text']} " for w in HELDOUT_WORDS), first["pour_text"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["config"]["mode"] == "gt" and metrics["config"]["push"]
    assert metrics["config"]["illumination"] and metrics["config"]["tasks"]
    assert metrics["config"]["heldout_words"] and metrics["config"]["perception"] == "oracle"
    assert metrics["n"] == 2 and metrics["n_skipped"] == 0
    videos = sorted(p.name for p in (out / "videos").iterdir())
    assert videos == ["1000000-line1.mp4", "1000000-line2.mp4"]
    assert all((out / "videos" / v).stat().st_size > 0 for v in videos)


def test_a_task_whose_target_is_not_in_the_scene_is_refused(
    tiny_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tasks = tmp_path / "tasks.jsonl"
    tasks.write_text(json.dumps({"seed": 1_000_000, "bowl": "bowl-large-round-pink"}) + "\n")
    assert evaluate(tiny_model, tmp_path / "eval", "--tasks", str(tasks)) == 2
    err = capsys.readouterr().err
    assert "'bowl-large-round-pink' is not in the scene of seed 1000000" in err
    assert "cup-red, cup-green, bowl-small-round-red, bowl-large-square-blue" in err


def test_gt_mode_needs_the_expert_filter(
    tiny_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert evaluate(tiny_model, tmp_path, "--mode", "gt", "--no-expert-filter") == 2
    assert "drop --no-expert-filter" in capsys.readouterr().err


def test_a_missing_detector_says_to_use_the_oracle(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "langpolicy.perception.detector", None)  # import fails
    with pytest.raises(InvalidInputError, match="use --perception oracle"):
        make_perception("detector", np.random.default_rng(0))
    with pytest.raises(InvalidInputError, match="unknown perception 'camera'"):
        make_perception("camera", np.random.default_rng(0))
    assert make_perception("oracle", np.random.default_rng(0)).name == "oracle"
