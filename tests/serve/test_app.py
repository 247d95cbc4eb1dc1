"""What the page's buttons do, with a scripted pool in place of the workers: admission (bad
input, one command per page at a time), and how each message of an episode lands on the
page's components (the question and its choices, the outcome, the downloads, the history)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from langpolicy.serve.app import ServeApp, history_markdown
from langpolicy.serve.worker import EpisodeJob

NO_BLUE = {
    "status": "no_match",
    "message": "I see no blue cup. On the table: a green cup and a red cup.",
    "choice_texts": [
        ("the green cup (cup-green)", "grab the green cup"),
        ("the red cup (cup-red)", "grab the red cup"),
    ],
}
OK_POUR = {"status": "ok", "message": "Pouring everything into the large bowl.", "choice_texts": []}


class ScriptedPool:
    """Answers every job with the same messages, and keeps the jobs it was given."""

    def __init__(self, messages: list[tuple[str, Any]]) -> None:
        self.messages = messages
        self.jobs: list[Any] = []

    def run(self, job: Any) -> Iterator[tuple[str, Any]]:
        self.jobs.append(job)
        yield from self.messages
        yield ("end", None)


def make_app(tmp_path: Path, messages: list[tuple[str, Any]]) -> tuple[ServeApp, ScriptedPool]:
    pool = ScriptedPool(messages)
    return ServeApp(pool, tmp_path, np.random.default_rng(0)), pool  # type: ignore[arg-type]


def admit(app: ServeApp, session: str = "tab-1", pick: str = "grab the blue cup") -> Any:
    return app.admit(session, 1000005.0, pick, "pour all into the large bowl", "oracle", 0.6)


def test_a_page_with_a_command_running_gets_told_and_another_page_is_admitted(
    tmp_path: Path,
) -> None:
    app, _ = make_app(tmp_path, [])
    first, message = admit(app)
    assert first is not None and message.startswith("Looking at the table")
    again, message = admit(app)
    assert again is None
    assert message == (
        "**Not sent:** an episode from this page is still running: wait for its outcome, "
        "then send the new sentence"
    )
    other, _ = admit(app, "tab-2")
    assert other is not None and other.job.out != first.job.out
    list(app.stream(first, []))  # the first command ends: the page may send again
    assert admit(app)[0] is not None


def test_bad_input_is_not_sent_and_holds_no_place(tmp_path: Path) -> None:
    app, pool = make_app(tmp_path, [])
    ticket, message = admit(app, pick="")
    assert ticket is None and message.startswith("**Not sent:** the pick sentence is empty")
    assert admit(app)[0] is not None and pool.jobs == []  # nothing reached a worker


def test_an_admitted_command_carries_the_boxes_and_an_empty_pour_stays_empty(
    tmp_path: Path,
) -> None:
    app, _ = make_app(tmp_path, [])
    ticket, _ = app.admit("tab", 7.0, "  grab the red cup ", "  ", "detector", 0.45)
    job: EpisodeJob = ticket.job
    assert (job.seed, job.pick, job.pour, job.perception, job.threshold) == (
        7, "grab the red cup", "", "detector", 0.45,
    )  # fmt: skip
    assert Path(job.out).parent == tmp_path and Path(job.out).name.endswith("seed7")
    assert app.admit("tab-2", 7.0, "grab the red cup", "", "camera", 0.5) == (
        None, "**Not sent:** unknown perception 'camera'; valid: 'detector', 'oracle'",
    )  # fmt: skip


def test_a_sentence_that_fits_nothing_shows_its_question_and_choices(tmp_path: Path) -> None:
    app, _ = make_app(tmp_path, [("grounding", {"pick": NO_BLUE, "pour": OK_POUR})])
    ticket, _ = admit(app)
    updates = list(app.stream(ticket, []))
    shown = updates[0]
    assert shown["pick_q"] == {
        "visible": True, "label": NO_BLUE["message"], "choices": NO_BLUE["choice_texts"],
    }  # fmt: skip
    assert shown["pour_q"] == {"visible": False, "label": "", "choices": []}
    assert shown["status"].startswith(f"**pick**: {NO_BLUE['message']}")
    assert "Nothing moved" in shown["status"]
    history = updates[-1]["history"]
    assert history == [["1000005", "grab the blue cup", "pour all into the large bowl",
                        "pick no_match; pour ok"]]  # fmt: skip


def test_the_outcome_lists_the_lines_and_offers_summary_and_film(tmp_path: Path) -> None:
    folder = tmp_path / "episode-00001-seed1000005"
    files = {k: str(folder / f) for k, f in
             (("attention", "attention.png"), ("trajectories", "trajectories.png"),
              ("video", "episode.mp4"))}  # fmt: skip
    lines = [
        "pick: attended to cup-red (1.00)",
        "pour: attended to bowl-x (0.99)",
        "pick succeeded: cup-red held",
        "pour succeeded: 24/24 particles into bowl-x",
    ]
    frame = np.zeros((2, 2, 3), np.uint8)
    script = [
        ("grounding", {"pick": {**OK_POUR, "message": "Picking up the red cup."}, "pour": OK_POUR}),
        ("frame", frame),
        ("done", {"lines": lines, "summary": {"files": files}}),
    ]  # fmt: skip
    app, _ = make_app(tmp_path, script)
    ticket, _ = admit(app, pick="grab the red cup")
    updates = list(app.stream(ticket, [["1", "a", "b", "c"]]))
    assert updates[1] == {"film": frame}
    done = updates[2]
    assert done["outcome"] == "\n".join(f"- {line}" for line in lines)
    assert done["files"] == [str(folder / "summary.json"), files["video"]]
    assert done["video"] == files["video"] and done["attention"] == files["attention"]
    assert done["status"] == (
        "**pick**: Picking up the red cup.\n\n**pour**: Pouring everything into the large "
        "bowl.\n\nDone."
    )
    assert updates[-1]["history"][-1][3] == (
        "pick succeeded: cup-red held; pour succeeded: 24/24 particles into bowl-x"
    )


def test_a_worker_error_is_shown_and_frees_the_page(tmp_path: Path) -> None:
    app, _ = make_app(tmp_path, [("error", "the episode's process died; a new one is starting")])
    ticket, _ = admit(app)
    updates = list(app.stream(ticket, []))
    assert updates[0] == {"status": "**Error:** the episode's process died; a new one is starting"}
    assert updates[-1]["history"][0][3].startswith("error: the episode's process died")
    assert admit(app)[0] is not None


def test_the_history_is_newest_first_and_a_bar_cannot_break_its_table() -> None:
    assert history_markdown([]) == "No command yet."
    table = history_markdown([["1", "grab a|b", "", "x"], ["2", "grab c", "pour d", "y"]])
    assert table.splitlines() == [
        "| seed | pick | pour | result |",
        "| --- | --- | --- | --- |",
        "| 2 | grab c | pour d | y |",
        "| 1 | grab a/b |  | x |",
    ]
