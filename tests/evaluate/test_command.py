"""The lines `langpolicy run` prints about where the attention went."""

from __future__ import annotations

from langpolicy.evaluate.command import CLEAR_ATTENTION, attention_line


def test_a_clear_attention_names_its_object() -> None:
    top, line = attention_line("pick", {"cup-red": 0.9, "cup-blue": 0.1})
    assert top == "cup-red" and line == "pick: attended to cup-red (0.90)"


def test_a_spread_attention_is_reported_and_a_committing_policy_says_where_it_went() -> None:
    spread = {"cup-blue": 0.40, "cup-red": 0.57, "bowl-small-round-blue": 0.03}
    assert max(spread.values()) < CLEAR_ATTENTION
    top, line = attention_line("pick", spread)
    assert top == "cup-red"
    assert line == (
        "pick: ambiguous or matching no object clearly - attention spread over "
        "cup-red (0.57), cup-blue (0.40), bowl-small-round-blue (0.03)"
    )
    _, committed = attention_line("pick", spread, committed=True)
    assert committed == line + "; the robot went for cup-red, the most attended"


# --- grounding in `langpolicy run` and `langpolicy evaluate` ----------------------------------

import json  # noqa: E402
import os  # noqa: E402
import pty  # noqa: E402
import select  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from langpolicy.cli import main  # noqa: E402
from langpolicy.policy.checkpoint import save_policy  # noqa: E402
from langpolicy.sim.env import TabletopEnv  # noqa: E402
from policy.conftest import make_policy  # noqa: E402

SEED = 1000005
"""Its scene: cup-green, cup-red, bowl-small-square-pink, bowl-large-square-yellow,
bowl-small-square-red, bowl-small-round-pink (`langpolicy scene --seed 1000005`)."""


def cups_left_to_right() -> list[str]:
    """The scene's cups by the horizontal centre of their boxes (the simulator's truth):
    the order in which the robot names them."""
    env = TabletopEnv(render_mode=None)
    env.reset(seed=SEED)
    cups = [o for o in env.ground_truth() if o["kind"] == "cup" and o["bbox"] is not None]
    env.close()
    return [
        str(o["id"]).removeprefix("cup-")
        for o in sorted(cups, key=lambda o: o["bbox"][0] + o["bbox"][2])
    ]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("model") / "tiny.safetensors"
    save_policy(make_policy(), path, {"max_pick_steps": 4, "max_pour_steps": 4})
    return path


def _run(tiny: Path, out: Path, pick: str, pour: str, *extra: str) -> int:
    argv = ["run", pick, "--then", pour, "--seed", str(SEED), "--out", str(out)]
    return main([*argv, "--model", str(tiny), "--perception", "oracle", "--no-video", *extra])


def test_run_refuses_a_sentence_that_fits_nothing_without_stepping_the_physics(
    tiny: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def no_step(*_: object, **__: object) -> None:
        raise AssertionError("the physics was stepped")

    monkeypatch.setattr(TabletopEnv, "step", no_step)
    code = _run(tiny, tmp_path, "grab the blue cup", "pour everything into the yellow bowl")
    assert code == 3
    out = capsys.readouterr().out
    a, b = cups_left_to_right()
    assert f"pick: I see no blue cup. On the table: a {a} cup and a {b} cup." in out
    assert "pour:" not in out  # the pour sentence fits one bowl
    assert not (tmp_path / "summary.json").exists()


def test_run_asks_which_of_two_cups_and_reports_against_the_sentence(
    tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _run(tiny, tmp_path, "grab the cup", "pour some into the large bowl") == 3
    a, b = cups_left_to_right()
    assert f"pick: Which cup do you mean, the {a} one or the {b} one?" in capsys.readouterr().out
    assert _run(tiny, tmp_path, "grab the green mug", "pour a bit into the big yellow bowl") == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    # judged against the sentences, not the seed's task (cup-red, bowl-small-square-pink)
    assert summary["judged"] == {"cup": "cup-green", "bowl": "bowl-large-square-yellow",
                                 "quantity": "some"}  # fmt: skip
    assert summary["grounding"]["pick"]["status"] == "ok"
    # the only yellow bowl is also the only large one: either feature tells it apart
    assert summary["grounding"]["pour"]["instruction"] in (
        "pour some into the yellow bowl",
        "pour some into the large bowl",
    )
    assert summary["pick_text"] == "grab the green mug"


def test_run_takes_the_whole_task_in_one_sentence(tiny: Path, tmp_path: Path) -> None:
    argv = ["run", "grab the green mug, then pour a bit into the big yellow bowl", "--seed",
            str(SEED), "--out", str(tmp_path), "--model", str(tiny), "--perception", "oracle",
            "--no-video"]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["judged"] == {"cup": "cup-green", "bowl": "bowl-large-square-yellow",
                                 "quantity": "some"}  # fmt: skip
    assert summary["pick_text"] == "grab the green mug"
    assert summary["pour_text"] == "pour a bit into the big yellow bowl"


def test_run_with_force_acts_on_a_sentence_it_cannot_ground(tiny: Path, tmp_path: Path) -> None:
    assert _run(tiny, tmp_path, "grab the blue cup", "pour it all into the yellow bowl",
                "--force") == 0  # fmt: skip
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["grounding"]["pick"]["status"] == "no_match"
    assert summary["episode"]["pick"]["steps"] > 0


def test_run_puts_the_question_on_a_terminal_and_takes_a_numbered_answer(
    tiny: Path, tmp_path: Path
) -> None:
    argv = [sys.executable, "-m", "langpolicy.cli", "run", "grab the cup", "--then",
            "pour everything into the yellow bowl", "--seed", str(SEED), "--out", str(tmp_path),
            "--model", str(tiny), "--perception", "oracle", "--no-video"]  # fmt: skip
    order = cups_left_to_right()
    leader, follower = pty.openpty()
    proc = subprocess.Popen(argv, stdin=follower, stdout=follower, stderr=follower, close_fds=True)
    os.close(follower)
    seen, answered = b"", False
    deadline = time.monotonic() + 120
    try:
        while proc.poll() is None and time.monotonic() < deadline:
            ready, _, _ = select.select([leader], [], [], 1.0)
            if ready:
                try:
                    seen += os.read(leader, 4096)
                except OSError:
                    break
            if not answered and b"type a new sentence:" in seen:
                os.write(leader, b"%d\n" % (order.index("red") + 1))  # the red cup
                answered = True
        proc.wait(timeout=60)
    finally:
        os.close(leader)
    text = seen.decode(errors="replace")
    assert f"Which cup do you mean, the {order[0]} one or the {order[1]} one?" in text
    for k, color in enumerate(order, 1):
        assert f"{k}. the {color} one (cup-{color})" in text
    assert proc.returncode == 0, text
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["pick_text"] == "grab the red cup"
    assert summary["judged"]["cup"] == "cup-red"


def test_evaluate_counts_a_refused_episode_as_a_failure(tiny: Path, tmp_path: Path) -> None:
    tasks = tmp_path / "tasks.jsonl"
    lines = [
        {
            "seed": SEED,
            "pick_text": "grab the red cup",
            "pour_text": "pour it all into the pink bowl",
        },
        {"seed": SEED, "pick_text": "grab the blue cup"},
        {"seed": SEED, "cup": "cup-green", "pick_text": "grab the cup"},
    ]
    tasks.write_text("".join(json.dumps(x) + "\n" for x in lines))
    out = tmp_path / "eval"
    argv = ["evaluate", "--model", str(tiny), "--tasks", str(tasks), "--workers", "1",
            "--no-expert-filter", "--perception", "oracle", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["refused"] == {"no_match": 1, "ambiguous": 2, "n": 3}
    assert metrics["pick"]["n"] == 3 and metrics["pick"]["rate"] == 0.0
    episodes = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert [(e["pick_grounding"], e["pour_grounding"]) for e in episodes] == [
        ("ok", "ambiguous"),  # two pink bowls
        ("no_match", "ok"),
        ("ambiguous", "ok"),
    ]
    assert all(e["status"] == "refused" for e in episodes)
    # the paper's protocol grounds nothing: the same episodes run
    off = tmp_path / "eval-off"
    argv[argv.index(str(out))] = str(off)
    assert main([*argv, "--grounding", "off"]) == 0
    metrics = json.loads((off / "metrics.json").read_text())
    assert metrics["refused"] == {"no_match": 0, "ambiguous": 0, "n": 0}
    lines = [json.loads(x) for x in (off / "episodes.jsonl").read_text().splitlines()]
    assert [e["pick_grounding"] for e in lines] == [None, None, None]
    assert all(e["pick"]["steps"] > 0 for e in lines)


def test_the_readme_example_reports_the_pour_it_made(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """README: `langpolicy run "pick up the green cup" --then "pour everything into the
    large round bowl" --seed 7`, the shipped policy and detector. The verdict is about the
    bowl the sentence names, with the particle count the episode line holds."""
    argv = ["run", "pick up the green cup", "--then", "pour everything into the large round bowl",
            "--seed", "7", "--out", str(tmp_path), "--no-video"]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    bowl = summary["judged"]["bowl"]
    assert bowl.startswith("bowl-large-round-") and summary["judged"]["cup"] == "cup-green"
    assert summary["judged"]["quantity"] == "all"
    episode = summary["episode"]
    into = episode["particles_in_target"]
    verdict = [line for line in capsys.readouterr().out.splitlines() if line.startswith("pour ")]
    assert verdict == [
        f"pour {'succeeded' if episode['pour_success'] else 'failed'}: {into}/24 particles "
        f"into {bowl}; poured {episode['poured_fraction']:.0%} of the cup ('all' asked: "
        f"{'fits' if episode['poured_fraction'] >= 0.9 else 'does not fit'})"
    ]
    # the verdict follows the particles in the bowl the sentence names (the README's rule:
    # >= 10% of the particles left the cup, more than half of those in the target)
    left = 24 - episode["particles_in_cup"]
    by_particles = left >= 2.4 and into > left / 2
    assert episode["pour_success"] == (by_particles and not episode["pour"]["timed_out"])
