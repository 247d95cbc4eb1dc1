"""`langpolicy ground`: one JSON object per sentence, with the schema the docs give."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from langpolicy.cli import main
from langpolicy.policy.checkpoint import save_policy
from policy.conftest import make_policy

KEYS = {"status", "target", "matches", "attention", "quantity", "message"}
SEED = 1000005  # cup-green, cup-red and four bowls: two pink ones (small square, small round)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("model") / "tiny.safetensors"
    save_policy(make_policy(), path, {"max_pick_steps": 4, "max_pour_steps": 4})
    return path


def test_one_sentence_gives_one_object_with_the_attention_over_the_candidates(
    tiny: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["ground", "--seed", str(SEED), "--subtask", "pick", "grab the green mug"]
    assert main([*argv, "--perception", "oracle", "--model", str(tiny)]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert set(obj) >= KEYS
    assert (obj["status"], obj["target"], obj["matches"]) == ("ok", "cup-green", ["cup-green"])
    assert obj["quantity"] is None
    assert set(obj["attention"]) == {
        "cup-green", "cup-red", "bowl-small-square-pink", "bowl-large-square-yellow",
        "bowl-small-square-red", "bowl-small-round-pink",
    }  # fmt: skip
    assert sum(obj["attention"].values()) == pytest.approx(1.0, abs=1e-3)


def test_a_tasks_file_gives_one_line_per_query_in_order(tmp_path: Path) -> None:
    tasks = tmp_path / "q.jsonl"
    queries = [
        {"seed": SEED, "subtask": "pour", "text": "pour a little into the pink bowl", "x": 1},
        {"seed": SEED, "subtask": "pour", "text": "empty it into the big yellow dish"},
        {"seed": SEED, "subtask": "pick", "text": "pick up the blue cup"},
    ]
    tasks.write_text("".join(json.dumps(q) + "\n" for q in queries))
    out = tmp_path / "g.jsonl"
    argv = ["ground", "--tasks", str(tasks), "--perception", "oracle", "--no-attention"]
    assert main([*argv, "--out", str(out)]) == 0
    got = [json.loads(line) for line in out.read_text().splitlines()]
    assert [g["status"] for g in got] == ["ambiguous", "ok", "no_match"]
    assert set(got[0]["matches"]) == {"bowl-small-square-pink", "bowl-small-round-pink"}
    assert got[0]["quantity"] == "some" and got[1]["quantity"] == "all"
    assert got[1]["target"] == "bowl-large-square-yellow"
    assert got[2]["message"].startswith("I see no blue cup.")
    assert all(set(g) >= KEYS and g["attention"] == {} for g in got)


def test_bad_queries_name_the_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tasks = tmp_path / "bad.jsonl"
    tasks.write_text(json.dumps({"seed": SEED, "subtask": "pick", "text": "!!!"}) + "\n")
    assert main(["ground", "--tasks", str(tasks), "--no-attention"]) == 2
    assert f"{tasks}:1: the sentence '!!!' holds no English word" in capsys.readouterr().err
    tasks.write_text(json.dumps({"seed": SEED, "subtask": "push", "text": "grab it"}) + "\n")
    assert main(["ground", "--tasks", str(tasks), "--no-attention"]) == 2
    assert "unknown sub-task 'push'" in capsys.readouterr().err


def test_another_grounder_file_is_used_and_a_missing_one_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from langpolicy.shipped import SHIPPED_GROUNDER

    argv = ["ground", "--seed", str(SEED), "--subtask", "pick", "grab the green mug",
            "--perception", "oracle", "--no-attention"]  # fmt: skip
    assert main([*argv, "--grounder", str(SHIPPED_GROUNDER)]) == 0
    assert json.loads(capsys.readouterr().out)["target"] == "cup-green"
    missing = tmp_path / "nope.safetensors"
    assert main([*argv, "--grounder", str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err


def test_a_sentence_for_the_whole_task_is_read_for_the_sub_task_asked(
    capsys: pytest.CaptureFixture[str],
) -> None:
    text = "pick up the red cup and pour some into the small round pink bowl"
    got = {}
    for subtask in ("pick", "pour"):
        argv = ["ground", "--seed", str(SEED), "--subtask", subtask, text]
        assert main([*argv, "--perception", "oracle", "--no-attention"]) == 0
        got[subtask] = json.loads(capsys.readouterr().out)
    assert (got["pick"]["status"], got["pick"]["target"]) == ("ok", "cup-red")
    assert (got["pour"]["status"], got["pour"]["target"]) == ("ok", "bowl-small-round-pink")
    assert got["pour"]["quantity"] == "some"
    # a sentence of one sub-task is read whole: the pick of a pour sentence is refused
    argv = ["ground", "--seed", str(SEED), "--subtask", "pick", "pour some into the red bowl"]
    assert main([*argv, "--perception", "oracle", "--no-attention"]) == 0
    assert json.loads(capsys.readouterr().out)["status"] == "no_match"
