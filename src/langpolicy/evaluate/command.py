"""`langpolicy run`: one scene, the user's sentences, a film and plots of what happened."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.perception import make_perception
from langpolicy.evaluate.runner import STREAM_EVAL_ORDER, RunnerConfig, run_episode
from langpolicy.policy.checkpoint import extra_info, load_policy
from langpolicy.sim.scene import sample_scene
from langpolicy.sim.seeds import stream
from langpolicy.viz.plots import plot_attention, plot_trajectories
from langpolicy.viz.video import EpisodeFilm

CLEAR_ATTENTION: Final[float] = 0.6
"""Below this the attention is reported as spread over several candidates (ambiguous)."""


@dataclass(frozen=True)
class RunReport:
    summary: dict[str, Any]
    lines: list[str]


def attention_line(
    name: str, attention: dict[str, float], committed: bool = False
) -> tuple[str, str]:
    """The most attended candidate id and the line `run` prints for a sub-task; `committed`:
    the policy acts on that candidate alone (PolicyConfig.commit_attention), which a spread
    attention's line then says."""
    ranked = sorted(attention.items(), key=lambda kv: -kv[1])
    top, p = ranked[0]
    if p >= CLEAR_ATTENTION:
        return top, f"{name}: attended to {top} ({p:.2f})"
    spread = ", ".join(f"{k} ({v:.2f})" for k, v in ranked[:3])
    line = f"{name}: ambiguous or matching no object clearly - attention spread over {spread}"
    return top, line + (f"; the robot went for {top}, the most attended" if committed else "")


def run_command(
    model: str | Path,
    pick_text: str,
    pour_text: str | None,
    seed: int,
    out: str | Path,
    *,
    video: bool = True,
    perception: str = "detector",
    detector: str | Path | None = None,
) -> RunReport:
    """Build the seed's scene, run the policy on the sentences, write film, plots, JSON.

    `perception` "detector" (the shipped one unless `detector` is given) or "oracle"."""
    if not pick_text.strip():
        raise InvalidInputError("the pick sentence is empty; say which cup to pick up")
    policy = load_policy(model)
    extra = extra_info(model)
    cfg = RunnerConfig(
        max_pick_steps=int(extra.get("max_pick_steps", 250)),
        max_pour_steps=int(extra.get("max_pour_steps", 320)),
    )
    scene = sample_scene(seed)
    film = EpisodeFilm({"pick": pick_text, "pour": pour_text or ""}, stride=2 if video else 10**9)
    outcome = run_episode(
        policy,
        scene,
        make_perception(perception, stream(seed, STREAM_EVAL_ORDER), detector),
        pick_text=pick_text,
        pour_text=pour_text,
        cfg=cfg,
        observer=film,
    )
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    files = {"attention": str(d / "attention.png"), "trajectories": str(d / "trajectories.png")}
    if video and film.frames:
        film.write(d / "episode.mp4")
        files["video"] = str(d / "episode.mp4")
    plot_attention(film.traces, files["attention"])
    plot_trajectories(film.traces, files["trajectories"])
    lines = []
    attended = {}
    for name, sub in (("pick", outcome.pick), ("pour", outcome.pour)):
        if sub is None:
            continue
        attended[name], line = attention_line(name, sub.attention, policy.config.commit_attention)
        lines.append(line)
    lines.append(
        f"pick {'succeeded' if outcome.pick_success else 'failed'}; "
        f"pour {'succeeded' if outcome.pour_success else 'failed'}"
    )
    summary = {
        "seed": seed,
        "scene": [o.id for o in scene.objects],
        "pick_text": pick_text,
        "pour_text": outcome.pour.text if outcome.pour else pour_text,
        "intended_by_seed": {"cup": scene.task.cup, "bowl": scene.task.bowl},
        "perception": perception,
        "attended": attended,
        "episode": outcome.to_json(),
        "files": files,
    }
    (d / "summary.json").write_text(json.dumps(summary, indent=2, default=_np))
    return RunReport(summary, lines)


def _np(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serializable: {type(value).__name__}")
