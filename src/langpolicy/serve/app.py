"""What the page's buttons do: admit a command (bad input and a second command while one
runs get their message at once, outside the queue), then stream the episode's messages from
a worker into the page's components as they come."""

from __future__ import annotations

import shutil
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from langpolicy.constants import MAX_SEED, TEST_SEED_START
from langpolicy.errors import LangPolicyError, unknown
from langpolicy.serve.inputs import check_seed, check_text
from langpolicy.serve.pool import EpisodePool
from langpolicy.serve.worker import EpisodeJob, SceneJob, out_dir

KEEP_EPISODES: Final[int] = 64
"""Episode folders kept on disk; older ones are removed (the page has copied what it shows)."""
STALE_S: Final[float] = 600.0
"""A page's command counts as running at most this long (a page closed mid-way frees it)."""
PERCEPTION_CHOICES: Final[tuple[str, ...]] = ("detector", "oracle")

Update = dict[str, Any]
"""Component name -> new value; `page` maps the names onto its components."""


@dataclass(frozen=True)
class Ticket:
    """A command admitted for one page (its gradio session)."""

    session: str
    job: EpisodeJob


class ServeApp:
    """The state behind every open page: the worker pool, the output folder, which pages
    have a command running."""

    def __init__(self, pool: EpisodePool, out_root: Path, rng: np.random.Generator) -> None:
        self.pool = pool
        self.out_root = out_root
        self.rng = rng
        self._lock = threading.Lock()
        self._running: dict[str, float] = {}
        self._count = 0

    # --- the scene ----------------------------------------------------------------------

    def random_seed(self) -> int:
        """A test seed no training or validation run has seen."""
        return int(self.rng.integers(TEST_SEED_START, MAX_SEED + 1))

    def scene(self, seed: object, perception: str) -> Iterator[Update]:
        try:
            job = SceneJob(check_seed(seed), _perception(perception))
        except LangPolicyError as err:
            yield {"seen": _problem(err)}
            return
        for kind, payload in self.pool.run(job):
            if kind == "scene":
                yield {"scene": payload["image"], "seen": _seen_line(job.seed, payload)}
            elif kind == "error":
                yield {"seen": _failure(payload)}

    # --- a command ----------------------------------------------------------------------

    def admit(
        self,
        session: str,
        seed: object,
        pick: object,
        pour: object,
        perception: str,
        threshold: float,
    ) -> tuple[Ticket | None, str]:
        """The command as a ticket, or None and the message that says what to change."""
        try:
            job = EpisodeJob(
                check_seed(seed),
                check_text(pick, "pick"),
                check_text(pour, "pour") if isinstance(pour, str) and pour.strip() else "",
                _perception(perception),
                float(threshold),
                "",
            )
        except LangPolicyError as err:
            return None, _problem(err)
        now = time.monotonic()
        with self._lock:
            since = self._running.get(session)
            if since is not None and now - since < STALE_S:
                return None, _problem(
                    "an episode from this page is still running: wait for its outcome, then "
                    "send the new sentence"
                )
            self._running[session] = now
            self._count += 1
            number = self._count
        job = EpisodeJob(
            job.seed, job.pick, job.pour, job.perception, job.threshold,
            str(out_dir(self.out_root, number, job.seed)),
        )  # fmt: skip
        self._prune()
        return Ticket(session, job), "Looking at the table and reading the sentences..."

    def stream(self, ticket: Ticket, history: list[list[str]]) -> Iterator[Update]:
        """The episode's updates: scene, grounding (and a question), film frames, outcome."""
        job = ticket.job
        result = "error"
        answer = ""
        try:
            for kind, payload in self.pool.run(job):
                if kind == "scene":
                    yield {"scene": payload["image"], "seen": _seen_line(job.seed, payload)}
                elif kind == "grounding":
                    result = _grounding_result(payload, job)
                    update = _grounding_update(payload, job)
                    answer = update["status"].rsplit("\n\n", 1)[0]
                    yield update
                elif kind == "frame":
                    yield {"film": payload}
                elif kind == "done":
                    result = "; ".join(payload["lines"][2:])
                    yield {**_outcome_update(payload), "status": f"{answer}\n\nDone."}
                elif kind == "error":
                    result = f"error: {payload}"
                    yield {"status": _failure(payload)}
        finally:
            with self._lock:
                self._running.pop(ticket.session, None)
        history = [*history, [str(job.seed), job.pick, job.pour, result]]
        yield {"history": history, "history_md": history_markdown(history)}

    def _prune(self) -> None:
        folders = sorted(self.out_root.glob("episode-*"))
        for old in folders[:-KEEP_EPISODES]:
            shutil.rmtree(old, ignore_errors=True)


def _perception(name: str) -> str:
    if name not in PERCEPTION_CHOICES:
        raise unknown("perception", name, PERCEPTION_CHOICES)
    return name


def _problem(err: object) -> str:
    """A command the page did not send, and why."""
    return f"**Not sent:** {err}"


def _failure(err: object) -> str:
    """A command that was sent and failed."""
    return f"**Error:** {err}"


def _seen_line(seed: int, payload: dict[str, Any]) -> str:
    seen = ", ".join(payload["seen"]) or "nothing"
    return f"Scene {seed}, as the {payload['perception']} sees it: {seen}."


def _grounding_result(payload: dict[str, Any], job: EpisodeJob) -> str:
    statuses = [f"{k} {g['status']}" for k, g in payload.items()]
    return "; ".join(statuses) + ("" if job.pour else "; pour sentence asked")


def _grounding_update(payload: dict[str, Any], job: EpisodeJob) -> Update:
    """The answer for each sentence; for one that fits nothing or several, its question and
    its choices (clicking one answers it)."""
    lines = [f"**{k}**: {g['message']}" for k, g in payload.items()]
    grounded = all(g["status"] == "ok" for g in payload.values())
    if not grounded:
        lines.append("Nothing moved. Click a choice below, or type a new sentence and run.")
    elif not job.pour:
        lines.append("Now say where to pour, and how much (the pour sentence), and run.")
    else:
        lines.append("The robot acts.")
    update: Update = {
        "status": "\n\n".join(lines),
        "film": None,
        "outcome": "",
        "video": None,
        "attention": None,
        "trajectories": None,
        "files": None,
    }
    for name in ("pick", "pour"):
        g = payload.get(name) or {"status": "ok"}
        asked = g["status"] != "ok"
        update[f"{name}_q"] = {
            "visible": asked,
            "label": g["message"] if asked else "",
            "choices": g["choice_texts"] if asked else [],
        }
    return update


def _outcome_update(payload: dict[str, Any]) -> Update:
    files = payload["summary"]["files"]
    folder = Path(files["attention"]).parent
    downloads = [str(folder / "summary.json")] + ([files["video"]] if "video" in files else [])
    return {
        "outcome": "\n".join(f"- {line}" for line in payload["lines"]),
        "video": files.get("video"),
        "attention": files["attention"],
        "trajectories": files["trajectories"],
        "files": downloads,
    }


def history_markdown(history: list[list[str]]) -> str:
    """This page's commands, newest first, as a Markdown table."""
    if not history:
        return "No command yet."
    rows = ["| seed | pick | pour | result |", "| --- | --- | --- | --- |"]
    for row in reversed(history):
        rows.append("| " + " | ".join(c.replace("|", "/") for c in row) + " |")
    return "\n".join(rows)
