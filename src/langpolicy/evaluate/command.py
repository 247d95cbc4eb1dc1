"""`langpolicy run`: one scene, the user's sentences, a film and plots of what happened."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from tqdm import tqdm

from langpolicy.data.candidates import CandidateSlots
from langpolicy.device import policy_on
from langpolicy.errors import InvalidInputError, LangPolicyError
from langpolicy.evaluate.metrics import quantity_matches
from langpolicy.evaluate.perception import make_perception
from langpolicy.evaluate.runner import (
    STREAM_EVAL_ORDER,
    EpisodeOutcome,
    Perception,
    RunnerConfig,
    generated_texts,
    run_episode,
    step_limits,
)
from langpolicy.evaluate.sentences import ground_texts, perceive
from langpolicy.grounding.compound import split_task
from langpolicy.grounding.parser import Grounder, load_grounder
from langpolicy.grounding.resolve import Grounding, Seen, choice_instruction
from langpolicy.policy.base import ActOutput, PolicyModule
from langpolicy.policy.checkpoint import extra_info, load_policy
from langpolicy.sim.env import EnvConfig, TabletopEnv
from langpolicy.sim.scene import Scene, sample_scene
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
    name: str,
    attention: dict[str, float],
    committed: bool = False,
    threshold: float = CLEAR_ATTENTION,
) -> tuple[str, str]:
    """The most attended candidate id and the line `run` prints for a sub-task; `committed`:
    the policy acts on that candidate alone (PolicyConfig.commit_attention), which a spread
    attention's line then says. Below `threshold` the attention is called spread."""
    ranked = sorted(attention.items(), key=lambda kv: -kv[1])
    top, p = ranked[0]
    if p >= threshold:
        return top, f"{name}: attended to {top} ({p:.2f})"
    spread = ", ".join(f"{k} ({v:.2f})" for k, v in ranked[:3])
    line = f"{name}: ambiguous or matching no object clearly - attention spread over {spread}"
    return top, line + (f"; the robot went for {top}, the most attended" if committed else "")


Ask = Callable[[Grounding], str]
"""Put a grounding's question to a person; returns their answer: a choice's number (1-based)
or a new sentence."""


class RefusedError(LangPolicyError):
    """A sentence fits no object on the table, or several: the robot did not move."""

    def __init__(self, groundings: dict[str, Grounding]) -> None:
        self.groundings = groundings
        bad = [g for g in groundings.values() if not g.ok]
        super().__init__(" ".join(f"{g.subtask}: {g.message}" for g in bad))


def answer_text(grounding: Grounding, answer: str, seen: list[Seen]) -> str:
    """The sentence a person's answer stands for: choice number k gives the k-th choice's
    instruction; anything else is a new sentence."""
    a = answer.strip()
    if a.isdigit():
        k = int(a)
        if not 1 <= k <= len(grounding.choices):
            raise InvalidInputError(f"choose 1 to {len(grounding.choices)}, got {k}")
        return choice_instruction(grounding, grounding.choices[k - 1][0], seen)
    return a


def resolve_sentences(
    env: TabletopEnv,
    perception: Perception,
    texts: dict[str, str],
    ask: Ask | None,
    grounder: Grounder | None = None,
    max_questions: int = 5,
    seen: list[Seen] | None = None,
) -> dict[str, Grounding]:
    """Ground the sentences; while one is not resolved and `ask` is given, put its question
    and ground the answer instead. `seen`: what perception already reported for `env`."""
    seen = seen if seen is not None else perceive(env, perception)
    groundings = ground_texts(seen, texts, grounder)
    for _ in range(max_questions):
        bad = [k for k, g in groundings.items() if not g.ok]
        if not bad or ask is None:
            break
        for k in bad:
            try:
                texts[k] = answer_text(groundings[k], ask(groundings[k]), seen)
            except InvalidInputError:
                continue  # asked again on the next round
        groundings = ground_texts(seen, texts, grounder)
    return groundings


def runner_config(model: str | Path) -> RunnerConfig:
    """The step limits the policy's checkpoint records (1.5x its longest demonstration)."""
    max_pick_steps, max_pour_steps = step_limits(extra_info(model))
    return RunnerConfig(max_pick_steps=max_pick_steps, max_pour_steps=max_pour_steps)


@dataclass
class PreparedCommand:
    """A seed's scene reset, and its sentences grounded against the first camera image with
    the perception that will run the episode; no physics step yet."""

    policy: PolicyModule
    cfg: RunnerConfig
    scene: Scene
    perception: str
    percept: Perception
    env: TabletopEnv
    texts: dict[str, str]
    seen: list[Seen]
    groundings: dict[str, Grounding]

    @property
    def grounded(self) -> bool:
        return all(g.ok for g in self.groundings.values())


def prepare_command(
    policy: PolicyModule,
    cfg: RunnerConfig,
    pick_text: str,
    pour_text: str | None,
    seed: int,
    *,
    perception: str = "detector",
    detector: str | Path | None = None,
    ask: Ask | None = None,
    grounder: Grounder | None = None,
    env: TabletopEnv | None = None,
    status: Callable[[str], None] | None = None,
) -> PreparedCommand:
    """Build the seed's scene (in `env` when given) and ground the sentences; `ask` puts a
    question to a person while one does not resolve. With `pour_text` None, a `pick_text`
    that says the whole task ("pick up the red cup, then pour some into the pink bowl")
    gives both (`grounding.compound.split_task`), and one that does not takes the
    generator's pour sentence; "" grounds the pick alone. `status` is told when grounding
    starts."""
    if not pick_text.strip():
        raise InvalidInputError("the pick sentence is empty; say which cup to pick up")
    scene = sample_scene(seed)
    percept = make_perception(perception, stream(seed, STREAM_EVAL_ORDER), detector)
    env = env or TabletopEnv(
        EnvConfig(max_steps=cfg.max_pick_steps + cfg.max_pour_steps + 100), render_mode=None
    )
    env.reset(options={"scene": scene})
    if pour_text is None:  # one sentence may say the whole task (grounding.compound)
        grounder = grounder or load_grounder()
        split = split_task(pick_text, grounder)
        if split is not None:
            pick_text, pour_text = split.pick, split.pour
            if status is not None:
                status(f'one sentence, two sub-tasks: "{split.pick}", then "{split.pour}"')
    if pour_text is None:
        pour_text = generated_texts(scene)[1]
    texts = {"pick": pick_text, "pour": pour_text}
    if status is not None:
        status("grounding the sentences in the first camera image")
    seen = perceive(env, percept)
    groundings = resolve_sentences(env, percept, texts, ask, grounder, seen=seen)
    return PreparedCommand(policy, cfg, scene, perception, percept, env, texts, seen, groundings)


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
    force: bool = False,
    ask: Ask | None = None,
    status: Callable[[str], None] | None = None,
    progress: bool = False,
    device: str = "cpu",
) -> RunReport:
    """Build the seed's scene, ground the sentences, run the policy on them, write film,
    plots and JSON; the outcome is judged against the sentences.

    A sentence that fits no object or several raises RefusedError before any physics step,
    unless `ask` resolves it with a person or `force` acts anyway. `perception` "detector"
    (the shipped one unless `detector` is given) or "oracle"; `device` where the policy
    acts (langpolicy.device). `status` is told each stage; `progress` draws a bar over the
    control steps (its total: both sub-tasks' step limits)."""
    say = status or (lambda _: None)
    if not pick_text.strip():
        raise InvalidInputError("the pick sentence is empty; say which cup to pick up")
    say("loading the policy and the grounder")
    cmd = prepare_command(
        policy_on(load_policy(model), device), runner_config(model), pick_text, pour_text,
        seed, perception=perception, detector=detector, ask=ask, status=say,
    )  # fmt: skip
    if not cmd.grounded and not force:
        raise RefusedError(cmd.groundings)
    say("running the episode (pick, then pour)")
    return act_command(cmd, out, video=video, force=force, progress=progress)


def act_command(
    cmd: PreparedCommand,
    out: str | Path,
    *,
    video: bool = True,
    force: bool = False,
    threshold: float = CLEAR_ATTENTION,
    on_frame: Callable[[np.ndarray], None] | None = None,
    progress: bool = False,
) -> RunReport:
    """Run the episode of a prepared command and write DIR/episode.mp4 (when `video`), the
    attention and trajectory plots and summary.json. `on_frame` gets each film frame
    (H, W, 3) uint8 as it is made; `threshold` is the attention below which a line calls
    it spread (attention_line); `progress` draws a bar over the control steps (its total:
    both sub-tasks' step limits)."""
    texts, scene, cfg = cmd.texts, cmd.scene, cmd.cfg
    film = EpisodeFilm(dict(texts), stride=2 if video else 10**9, on_frame=on_frame)
    with tqdm(
        total=cfg.max_pick_steps + cfg.max_pour_steps, desc="steps", unit="step",
        disable=not progress, leave=False,
    ) as bar:  # fmt: skip

        def observe(name: str, env: TabletopEnv, out: ActOutput, slots: CandidateSlots) -> None:
            film(name, env, out, slots)
            bar.update()

        outcome = run_episode(
            cmd.policy, scene, cmd.percept, pick_text=texts["pick"], pour_text=texts["pour"],
            cfg=cfg, env=cmd.env, observer=observe, force=force, judge="sentence",
        )  # fmt: skip
    d = Path(out)
    files = _write_figures(film, d, video)
    lines = []
    attended = {}
    committed = cmd.policy.config.commit_attention
    for name, sub in (("pick", outcome.pick), ("pour", outcome.pour)):
        if sub is None:
            continue
        attended[name], line = attention_line(name, sub.attention, committed, threshold)
        lines.append(line)
    lines.extend(verdict_lines(outcome))
    summary = _summary(cmd, outcome, attended, files)
    (d / "summary.json").write_text(json.dumps(summary, indent=2, default=_np))
    return RunReport(summary, lines)


def _write_figures(film: EpisodeFilm, d: Path, video: bool) -> dict[str, str]:
    """DIR/episode.mp4 (when `video` and there are frames) and the two plots; their paths."""
    d.mkdir(parents=True, exist_ok=True)
    files = {"attention": str(d / "attention.png"), "trajectories": str(d / "trajectories.png")}
    if video and film.frames:
        film.write(d / "episode.mp4")
        files["video"] = str(d / "episode.mp4")
    plot_attention(film.traces, files["attention"])
    plot_trajectories(film.traces, files["trajectories"])
    return files


def _summary(
    cmd: PreparedCommand,
    outcome: EpisodeOutcome,
    attended: dict[str, str],
    files: dict[str, str],
) -> dict[str, Any]:
    """summary.json: the scene, the sentences, what they were grounded to and judged
    against, what the policy attended to, the episode and the files written."""
    texts, scene = cmd.texts, cmd.scene
    return {
        "seed": scene.seed,
        "scene": [o.id for o in scene.objects],
        "pick_text": texts["pick"],
        "pour_text": texts["pour"],
        "grounding": outcome.grounding,
        "judged": {"cup": outcome.cup, "bowl": outcome.bowl, "quantity": outcome.quantity},
        "intended_by_seed": {"cup": scene.task.cup, "bowl": scene.task.bowl},
        "perception": cmd.perception,
        "attended": attended,
        "episode": outcome.to_json(),
        "files": files,
    }


def verdict_lines(outcome: EpisodeOutcome) -> list[str]:
    """What happened, against what the sentences asked: the cup, the bowl, the amount."""
    flat = outcome.to_json()
    grasped = "held" if outcome.pick_success else "not held"
    lines = [f"pick {'succeeded' if outcome.pick_success else 'failed'}: {outcome.cup} {grasped}"]
    total = flat["particles_total"] or 0
    into = flat["particles_in_target"] or 0
    fraction = flat["poured_fraction"]
    amount = (
        f"poured {fraction:.0%} of the cup ({outcome.quantity!r} asked: "
        f"{'fits' if quantity_matches(outcome.quantity, fraction) else 'does not fit'})"
        if fraction is not None
        else "nothing poured"
    )
    lines.append(
        f"pour {'succeeded' if outcome.pour_success else 'failed'}: {into}/{total} particles "
        f"into {outcome.bowl}; {amount}"
    )
    return lines


def _np(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serializable: {type(value).__name__}")
