"""One episode process: it keeps a policy, the grounder and an env, takes a job at a time
from its pipe and sends back what the page shows as it happens.

Messages are (kind, payload) tuples: "scene" (the camera image with perception's boxes),
"grounding" (each sentence's answer, and the choices of a question), "frame" (the film, as
it is made), "done" (the report), "error" (a message for the page), then always "end".
A "cancel" sent while an episode runs stops it at its next frame (the page went away).
"""

from __future__ import annotations

import ctypes
import functools
import os
import signal
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from langpolicy.errors import LangPolicyError

if TYPE_CHECKING:
    from multiprocessing.connection import Connection

    from langpolicy.evaluate.runner import Perception
    from langpolicy.grounding.resolve import Grounding, Seen
    from langpolicy.sim.env import TabletopEnv

FRAME_INTERVAL_S: Final[float] = 0.2
"""The film reaches the page at most this often (5 frames/s); the mp4 keeps every frame."""
POLL_S: Final[float] = 0.5
ONE_CORE_ENV: Final[dict[str, str]] = {
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "LP_NUM_THREADS": "1",  # Mesa's software renderer (llvmpipe) under EGL
    "TOKENIZERS_PARALLELISM": "false",
    "HF_HUB_OFFLINE": "1",
}
"""Set in each worker before torch or the renderer load: an episode runs on one core."""


@dataclass(frozen=True)
class WorkerSettings:
    model: str
    detector: str | None = None


@dataclass(frozen=True)
class SceneJob:
    """Show the seed's scene as perception sees it."""

    seed: int
    perception: str


@dataclass(frozen=True)
class EpisodeJob:
    """Ground the sentences, then (when both are grounded) run the episode into `out`. An
    empty `pour` grounds the pick alone, and the page asks for the pour."""

    seed: int
    pick: str
    pour: str
    perception: str
    threshold: float
    out: str


class CancelledError(Exception):
    """The page that asked for the episode went away."""


class EpisodeWorker:
    """What one process keeps between jobs."""

    def __init__(self, settings: WorkerSettings) -> None:
        import torch

        from langpolicy.evaluate.command import runner_config
        from langpolicy.grounding.parser import load_grounder
        from langpolicy.policy.checkpoint import load_policy
        from langpolicy.sim.env import EnvConfig, TabletopEnv

        torch.set_num_threads(1)
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot  # the plots' import, now rather than on the first job

        self.settings = settings
        self.policy = load_policy(settings.model)
        self.cfg = runner_config(settings.model)
        self.grounder = load_grounder()
        self.grounder.parse("pick up the red cup")  # loads MiniLM now, not on the first job
        steps = self.cfg.max_pick_steps + self.cfg.max_pour_steps + 100
        self.env = TabletopEnv(EnvConfig(max_steps=steps), render_mode=None)

    def scene(self, job: SceneJob, send: Any) -> None:
        from langpolicy.evaluate.perception import make_perception
        from langpolicy.evaluate.runner import STREAM_EVAL_ORDER
        from langpolicy.evaluate.sentences import perceive
        from langpolicy.sim.scene import sample_scene
        from langpolicy.sim.seeds import stream

        self.env.reset(options={"scene": sample_scene(job.seed)})
        percept = make_perception(
            job.perception, stream(job.seed, STREAM_EVAL_ORDER), self._detector(job.perception)
        )
        send(("scene", scene_view(self.env, percept, perceive(self.env, percept))))

    def episode(self, job: EpisodeJob, send: Any, cancelled: Any) -> None:
        from langpolicy.evaluate.command import act_command, prepare_command

        cmd = prepare_command(
            self.policy, self.cfg, job.pick, job.pour, job.seed,
            perception=job.perception, detector=self._detector(job.perception),
            grounder=self.grounder, env=self.env,
        )  # fmt: skip
        send(("scene", scene_view(cmd.env, cmd.percept, cmd.seen)))
        send(("grounding", grounding_view(cmd.groundings, cmd.seen)))
        if not job.pour or not cmd.grounded:
            return
        last = [0.0]

        def on_frame(frame: np.ndarray) -> None:
            if cancelled():
                raise CancelledError
            now = time.monotonic()
            if now - last[0] >= FRAME_INTERVAL_S:
                last[0] = now
                send(("frame", frame))

        report = act_command(cmd, job.out, threshold=job.threshold, on_frame=on_frame)
        send(("done", {"lines": report.lines, "summary": report.summary}))

    def _detector(self, perception: str) -> str | None:
        return self.settings.detector if perception == "detector" else None


def scene_view(env: TabletopEnv, percept: Perception, seen: list[Seen]) -> dict[str, Any]:
    """The first camera image with perception's boxes and labels, and the objects seen."""
    from langpolicy.perception.detection import Detection
    from langpolicy.sim.objects import OBJECT_CLASSES
    from langpolicy.viz.detections import draw_detections

    image = env.render()
    dets: list[Detection] = list(getattr(percept, "last_detections", []))
    if percept.name == "oracle":  # the simulator's own boxes, certain
        index = {c.id: k for k, c in enumerate(OBJECT_CLASSES)}
        dets = [
            Detection(index[o["id"]], tuple(o["bbox"]), 1.0)
            for o in env.ground_truth()
            if o["bbox"] is not None
        ]
    drawn = np.asarray(draw_detections(image, dets))
    return {"image": drawn, "seen": [s.id for s in seen], "perception": percept.name}


def grounding_view(groundings: dict[str, Grounding], seen: list[Seen]) -> dict[str, Any]:
    """Each sentence's answer (Grounding.to_json) and, for a question, its choices as
    (label, the instruction that picks it)."""
    from langpolicy.grounding.resolve import choice_instruction

    out: dict[str, Any] = {}
    for name, g in groundings.items():
        choices = [
            (f"{phrase} ({oid})", choice_instruction(g, oid, seen)) for oid, phrase in g.choices
        ]
        out[name] = {**g.to_json(), "choice_texts": choices}
    return out


def worker_main(settings: WorkerSettings, conn: Connection, parent: int) -> None:
    """A worker process: one job at a time from `conn` until None, or its parent is gone."""
    os.environ.update(ONE_CORE_ENV)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the server's to handle
    try:
        worker = EpisodeWorker(settings)
    except BaseException as err:
        conn.send(("init_error", _describe(err)))
        return
    conn.send(("ready", os.getpid()))
    while True:
        if os.getppid() != parent:
            return
        try:
            if not conn.poll(POLL_S):
                continue
            job = conn.recv()
        except (EOFError, OSError):  # the server is gone
            return
        if job is None:
            return
        if job == "cancel":  # for an episode that had already ended
            continue
        _serve_job(worker, job, conn)


def _serve_job(worker: EpisodeWorker, job: Any, conn: Connection) -> None:
    def cancelled() -> bool:
        while conn.poll():
            if conn.recv() == "cancel":
                return True
        return False

    try:
        if isinstance(job, SceneJob):
            worker.scene(job, conn.send)
        else:
            worker.episode(job, conn.send, cancelled)
    except CancelledError:
        conn.send(("error", "cancelled: the page went away"))
    except LangPolicyError as err:
        conn.send(("error", str(err)))
    except Exception as err:  # a bug: its traceback in the server's log, a line on the page
        traceback.print_exc()
        conn.send(("error", f"the episode failed ({_describe(err)}); the server goes on"))
    conn.send(("end", None))
    release_heap()


@functools.cache
def _malloc_trim() -> Any:
    try:
        return ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):  # no glibc (musl, macOS): nothing to call
        return None


def release_heap() -> bool:
    """Hand the heap's free pages back to the system (glibc's `malloc_trim(0)`), after each
    job. An episode allocates and frees a few hundred MB (renders, the film, the plots);
    glibc keeps the freed memory in its arenas, fragmented, and a worker's RSS grew by about
    4 MB an episode until it was trimmed (docs/serve.md, "Load"). False where the C library
    has no malloc_trim."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True


def _describe(err: BaseException) -> str:
    return str(err) if isinstance(err, LangPolicyError) else f"{type(err).__name__}: {err}"


def out_dir(root: Path, number: int, seed: int) -> Path:
    """Where episode `number` of this server writes its film, plots and summary."""
    return root / f"episode-{number:05d}-seed{seed}"
