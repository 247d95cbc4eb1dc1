"""`langpolicy reproduce`: the whole pipeline (data, detector, policy, evaluation) and the table.

Every stage is resumable and skipped when already complete, so a killed run is continued by
running the same command again. DIR holds:

* ``reproduce.json``: the scale the directory was made with (another scale is refused);
* ``data/train``, ``data/val``: the expert demonstrations (seeds from 0 and from 900000);
* ``detector/``: its rendered images, checkpoints (``best.safetensors``) and logs;
* ``policy/``: the policy's checkpoints (``best.safetensors``: lowest validation loss);
* ``eval/<condition>/``: ``metrics.json`` and ``episodes.jsonl`` per test condition;
* ``table.md``, ``table.json``: the paper's Table 1, one row per condition.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Final

from langpolicy.errors import InvalidInputError, LangPolicyError, unknown
from langpolicy.perception.network import NetworkConfig
from langpolicy.policy.model import PolicyConfig

REPRODUCE_VERSION: Final[int] = 1
TRAIN_SEED: Final[int] = 0
VAL_SEED: Final[int] = 900_000
"""The validation demonstrations start at the first validation seed (langpolicy.sim.seeds)."""
EVAL_SEED: Final[int] = 1_000_000
"""Evaluation scenes start at the first test seed."""

CONDITIONS: Final[dict[str, dict[str, bool]]] = {
    "normal": {},
    "illumination": {"illumination": True},
    "heldout_words": {"heldout_words": True},
    "push": {"push": True},
}
"""The paper's test conditions: the evaluate_seeds flags each one sets."""

TABLE_COLUMNS: Final[tuple[str, ...]] = (
    "Pick", "Pour", "Seq", "pour_given_pick", "Dtc pick/pour", "PIn", "QDif", "MAE pick/pour",
)  # fmt: skip
"""Table 1's columns (Dtc and MAE in rad, pick/pour)."""


class ReproduceError(LangPolicyError):
    """A stage could not complete, or DIR belongs to another scale."""


@dataclass(frozen=True)
class ReproduceScale:
    """How big each stage of `reproduce` is. Two scales ship (`SCALES`):

    * ``small``: 600 training and 60 validation demonstrations, a detector trained 1200 steps
      on 1500 scenes, the policy trained 3000 steps, 50 evaluation episodes in the normal
      condition only. Meant to run the whole pipeline in about an hour on 2 cores: a check
      that everything works end to end, not the paper's numbers.
    * ``paper``: 5000 training and 150 validation demonstrations, a detector trained 3500
      steps on 6000 scenes, the policy trained 20000 steps, 200 evaluation episodes in each
      of the four conditions (normal, held-out illumination, held-out words, push): the
      paper's Table 1.

    Tests build tiny scales directly; `detector_network` and `policy` (None: the defaults)
    exist for them.
    """

    name: str
    episodes: int
    """Training demonstrations (seeds from 0 whose expert succeeds)."""
    val_episodes: int
    """Validation demonstrations (seeds from 900000): the policy's model selection."""
    detector_scenes: int
    """Scenes rendered for the detector's training images (a scene gives 1-3 images)."""
    detector_steps: int
    policy_steps: int
    eval_episodes: int
    """Closed-loop test episodes per condition (seeds from 1000000)."""
    conditions: tuple[str, ...] = tuple(CONDITIONS)
    detector_val_scenes: int = 300
    """Scenes of the detector's validation images (validation seeds from 950000)."""
    detector_network: NetworkConfig | None = None
    policy: PolicyConfig | None = None

    def __post_init__(self) -> None:
        if not self.name:
            raise InvalidInputError("a scale needs a name")
        for key in (
            "episodes",
            "val_episodes",
            "detector_scenes",
            "detector_steps",
            "policy_steps",
            "eval_episodes",
            "detector_val_scenes",
        ):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidInputError(f"{key} must be an integer >= 1, got {value!r}")
        if not self.conditions:
            raise InvalidInputError("a scale needs at least one evaluation condition")
        for c in self.conditions:
            if c not in CONDITIONS:
                raise unknown("condition", c, CONDITIONS)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "episodes": self.episodes,
            "val_episodes": self.val_episodes,
            "detector_scenes": self.detector_scenes,
            "detector_val_scenes": self.detector_val_scenes,
            "detector_steps": self.detector_steps,
            "policy_steps": self.policy_steps,
            "eval_episodes": self.eval_episodes,
            "conditions": list(self.conditions),
            "detector_network": (
                None if self.detector_network is None else self.detector_network.to_dict()
            ),
            "policy": None if self.policy is None else asdict(self.policy),
        }


SMALL: Final[ReproduceScale] = ReproduceScale(
    name="small",
    episodes=600,
    val_episodes=60,
    detector_scenes=1500,
    detector_steps=1200,
    policy_steps=3000,
    eval_episodes=50,
    conditions=("normal",),
)
"""The whole pipeline in about an hour on 2 cores (normal condition only)."""
PAPER: Final[ReproduceScale] = ReproduceScale(
    name="paper",
    episodes=5000,
    val_episodes=150,
    detector_scenes=6000,
    detector_steps=3500,
    policy_steps=20_000,
    eval_episodes=200,
)
"""The paper's Table 1: every condition, 200 episodes each."""
SCALES: Final[dict[str, ReproduceScale]] = {s.name: s for s in (SMALL, PAPER)}


# --- the stages -----------------------------------------------------------------------------
@dataclass(frozen=True)
class ReproduceResult:
    """Where the run's outputs are, and what each stage did ("done" or "skipped")."""

    out: Path
    scale: ReproduceScale
    stages: dict[str, str]
    table: dict[str, Any]
    table_md: str


class _Stages:
    """Prints a line when a stage starts and when it ends (with wall time) or is skipped."""

    NAMES: Final[tuple[str, ...]] = ("data", "detector", "policy", "evaluate", "table")

    def __init__(self, log: Callable[[str], None]) -> None:
        self.log = log
        self.status: dict[str, str] = {}

    def _tag(self, name: str) -> str:
        return f"reproduce [{self.NAMES.index(name) + 1}/{len(self.NAMES)}] {name}"

    def skip(self, name: str, why: str) -> None:
        self.status[name] = "skipped"
        self.log(f"{self._tag(name)}: skipped ({why})")

    @contextmanager
    def run(self, name: str, what: str) -> Iterator[None]:
        self.log(f"{self._tag(name)}: started ({what})")
        t0 = time.perf_counter()
        try:
            yield
        except BaseException:
            self.log(f"{self._tag(name)}: failed after {_wall(time.perf_counter() - t0)}")
            raise
        self.status[name] = "done"
        self.log(f"{self._tag(name)}: done in {_wall(time.perf_counter() - t0)}")


def _wall(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.1f} s"
    minutes, s = divmod(round(seconds), 60)
    if minutes < 60:
        return f"{minutes} min {s:02d} s"
    return f"{minutes // 60} h {minutes % 60:02d} min"


def _log(line: str) -> None:
    print(line, flush=True)
    sys.stderr.flush()


def check_scale(out: Path, scale: ReproduceScale) -> None:
    """Write DIR/reproduce.json, or refuse a DIR made with another scale."""
    path = out / "reproduce.json"
    want = {"version": REPRODUCE_VERSION, "scale": scale.to_dict()}
    if path.is_file():
        try:
            saved = json.loads(path.read_text())
            old = saved["scale"]
            old_name = old["name"]
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise ReproduceError(f"{path} is damaged ({err}); use another --out") from err
        if old != want["scale"]:
            detail = "" if old_name != scale.name else f" ({old} vs {want['scale']})"
            hint = f"continue it with --scale {old_name} or " if old_name in SCALES else ""
            raise ReproduceError(
                f"{out} was made with scale {old_name!r}, not {scale.name!r}{detail}; "
                f"{hint}use another --out"
            )
        return
    if out.is_dir() and any(out.iterdir()):
        raise ReproduceError(
            f"--out {out} is not empty and holds no reproduce.json; refusing to write into it"
        )
    out.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(want, indent=2))
    tmp.replace(path)


def _dataset_complete(root: Path, cfg: Any) -> bool:
    from langpolicy.data.manifest import args_of, read_manifest

    data = read_manifest(root) if root.is_dir() else None
    return bool(data and data.get("status") == "complete" and args_of(data) == cfg.args)


def _stage_data(
    out: Path, scale: ReproduceScale, workers: int, progress: bool, st: _Stages
) -> None:
    from langpolicy.data.generate import GenerateConfig, generate

    jobs = [
        GenerateConfig(
            out=out / "data" / "train",
            episodes=scale.episodes,
            seed=TRAIN_SEED,
            workers=workers,
            progress=progress,
        ),
        GenerateConfig(
            out=out / "data" / "val",
            episodes=scale.val_episodes,
            seed=VAL_SEED,
            workers=workers,
            progress=progress,
        ),
    ]
    todo = [cfg for cfg in jobs if not _dataset_complete(cfg.out, cfg)]
    if not todo:
        st.skip("data", f"{scale.episodes} + {scale.val_episodes} episodes complete")
        return
    what = f"{scale.episodes} training + {scale.val_episodes} validation episodes"
    with st.run("data", what):
        for cfg in todo:
            result = generate(cfg)
            if not result.complete:
                raise ReproduceError(f"dataset {cfg.out} is incomplete: {result.reason}")
            st.log(
                f"  dataset {cfg.out}: {result.episodes} episodes, {result.failures} expert "
                f"failures, {result.wall_s:.1f} s"
            )


def _step_of(path: Path, read: Callable[[Path], dict[str, Any]]) -> int | None:
    if not path.is_file():
        return None
    try:
        return int(read(path).get("step", -1))
    except (LangPolicyError, OSError, ValueError, TypeError):
        return None


def _stage_detector(out: Path, scale: ReproduceScale, workers: int, st: _Stages) -> Path:
    from langpolicy.perception.detector import detector_extra
    from langpolicy.perception.images import ImageSetConfig, render_image_set
    from langpolicy.perception.train import (
        VALIDATION_IMAGES,
        DetectorTrainConfig,
        train_detector,
    )

    run = out / "detector"
    best = run / "best.safetensors"
    step = _step_of(run / "last.safetensors", detector_extra)
    if step == scale.detector_steps and best.is_file():
        st.skip("detector", f"trained to step {step}")
        return best
    cfg = DetectorTrainConfig(steps=scale.detector_steps)
    if scale.detector_network is not None:
        cfg = DetectorTrainConfig(steps=scale.detector_steps, network=scale.detector_network)
    resume = step is not None and (run / "state.pt").is_file()
    what = f"{scale.detector_scenes} scenes, {scale.detector_steps} steps" + (
        f", resuming at step {step}" if resume else ""
    )
    with st.run("detector", what):
        val_dir = run / "val-images"
        val_cfg = ImageSetConfig(
            scenes=scale.detector_val_scenes, start=int(VALIDATION_IMAGES["start"])
        )
        render_image_set(val_dir, val_cfg, workers)
        trainer = train_detector(
            run,
            cfg,
            val_images=val_dir,
            image_config=ImageSetConfig(scenes=scale.detector_scenes),
            resume=resume,
            workers=workers,
        )
        if trainer.step != scale.detector_steps or not best.is_file():
            raise ReproduceError(
                f"the detector stopped at step {trainer.step} of {scale.detector_steps}"
            )
        st.log(f"  detector {best}: best validation detection rate {trainer.best:.3f}")
    return best


def _stage_policy(out: Path, scale: ReproduceScale, st: _Stages) -> Path:
    from langpolicy.policy.checkpoint import extra_info
    from langpolicy.train import TrainConfig, train_on_dataset

    run = out / "policy"
    best = run / "best.safetensors"
    step = _step_of(run / "last.safetensors", extra_info)
    if step == scale.policy_steps and best.is_file():
        st.skip("policy", f"trained to step {step}")
        return best
    cfg = TrainConfig(steps=scale.policy_steps)
    if scale.policy is not None:
        cfg = TrainConfig(steps=scale.policy_steps, policy=scale.policy)
    resume = step is not None and (run / "state.pt").is_file()
    what = f"{scale.policy_steps} steps" + (f", resuming at step {step}" if resume else "")
    with st.run("policy", what):
        trainer = train_on_dataset(
            [out / "data" / "train"],
            run,
            cfg,
            val_data=[out / "data" / "val"],
            resume=resume,
        )
        if trainer.step != scale.policy_steps or not best.is_file():
            raise ReproduceError(
                f"the policy stopped at step {trainer.step} of {scale.policy_steps}"
            )
        st.log(f"  policy {best}: best validation loss {trainer.best_val:.4f}")
    return best


def _evaluated(path: Path, episodes: int) -> bool:
    try:
        return int(json.loads(path.read_text())["n"]) == episodes
    except (OSError, ValueError, KeyError, TypeError):
        return False


def _stage_evaluate(
    out: Path,
    scale: ReproduceScale,
    workers: int,
    progress: bool,
    policy: Path,
    detector: Path,
    st: _Stages,
) -> None:
    from langpolicy.evaluate.evaluate import evaluate_seeds, write_results

    retrained = "done" in (st.status.get("detector"), st.status.get("policy"))
    todo = [
        c
        for c in scale.conditions
        if retrained or not _evaluated(out / "eval" / c / "metrics.json", scale.eval_episodes)
    ]
    if not todo:
        st.skip("evaluate", f"{', '.join(scale.conditions)} evaluated")
        return
    with st.run("evaluate", f"{scale.eval_episodes} episodes each: {', '.join(todo)}"):
        for condition in todo:
            t0, flags = time.perf_counter(), CONDITIONS[condition]
            result = evaluate_seeds(
                policy,
                EVAL_SEED,
                scale.eval_episodes,
                workers=workers,
                perception="detector",
                detector=detector,
                heldout_words=flags.get("heldout_words", False),
                illumination=flags.get("illumination", False),
                push=flags.get("push", False),
                progress=progress,
            )
            write_results(result, out / "eval" / condition)
            m = result["metrics"]
            st.log(
                f"  {condition}: pick {m['pick']['rate']:.2f}, pour {m['pour']['rate']:.2f}, "
                f"seq {m['seq']['rate']:.2f} in {_wall(time.perf_counter() - t0)}"
            )


# --- the table ------------------------------------------------------------------------------
def table_row(m: dict[str, Any]) -> dict[str, Any]:
    """Table 1's numbers from one metrics.json (rates in [0, 1], Dtc and MAE pick/pour)."""
    return {
        "n": m["n"],
        "Pick": m["pick"]["rate"],
        "Pour": m["pour"]["rate"],
        "Seq": m["seq"]["rate"],
        "pour_given_pick": m["pour_given_pick"]["rate"],
        "Dtc": {"pick": m["dtc"]["pick"], "pour": m["dtc"]["pour"]},
        "PIn": m["pin"]["mean"],
        "QDif": m["qdif"]["rate"],
        "MAE": {"pick": m["mae"]["pick"], "pour": m["mae"]["pour"]},
    }


def _num(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def format_table(table: dict[str, Any]) -> str:
    """The Markdown table: one row per condition, Table 1's columns."""
    header = ["Condition", *TABLE_COLUMNS, "n"]
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "|".join(["---", *(["---:"] * (len(header) - 1))]) + "|",
    ]
    for condition, r in table["rows"].items():
        cells = [
            condition,
            _num(r["Pick"]),
            _num(r["Pour"]),
            _num(r["Seq"]),
            _num(r["pour_given_pick"]),
            f"{_num(r['Dtc']['pick'])}/{_num(r['Dtc']['pour'])}",
            _num(r["PIn"]),
            _num(r["QDif"]),
            f"{_num(r['MAE']['pick'])}/{_num(r['MAE']['pour'])}",
            str(r["n"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    s = table["scale"]
    lines += [
        "",
        f"Scale {s['name']!r}: {s['episodes']} training demonstrations, detector "
        f"{s['detector_steps']} steps on {s['detector_scenes']} scenes, policy "
        f"{s['policy_steps']} steps; test episodes per condition: {s['eval_episodes']} "
        f"(seeds from {EVAL_SEED}), detector perception. Rates in [0, 1]; Dtc: the share of "
        "grasps / pours nearest the commanded object; PIn: the share of poured particles "
        "that landed in the bowl; QDif: the poured quantity matches the command; MAE: joint "
        "error (rad) against the expert's demonstration. Dtc and MAE are pick/pour.",
    ]
    return "\n".join(lines) + "\n"


def _stage_table(out: Path, scale: ReproduceScale, st: _Stages) -> tuple[dict[str, Any], str]:
    rows = {
        c: table_row(json.loads((out / "eval" / c / "metrics.json").read_text()))
        for c in scale.conditions
    }
    table = {"scale": scale.to_dict(), "columns": list(TABLE_COLUMNS), "rows": rows}
    text = format_table(table)
    md, js = out / "table.md", out / "table.json"
    payload = json.dumps(table, indent=2) + "\n"
    if md.is_file() and js.is_file() and md.read_text() == text and js.read_text() == payload:
        st.skip("table", f"{md} is up to date")
        return table, text
    with st.run("table", f"{len(rows)} rows"):
        for path, content in ((js, payload), (md, text)):
            tmp = path.with_suffix(path.suffix + ".tmp")
            tmp.write_text(content)
            tmp.replace(path)
    return table, text


def reproduce(
    out: str | Path,
    scale: str | ReproduceScale,
    workers: int = 2,
    progress: bool = True,
    log: Callable[[str], None] = _log,
) -> ReproduceResult:
    """Run (or continue) the whole pipeline into `out`; print the table at the end.

    `scale` is a name in SCALES or a ReproduceScale. Raises ReproduceError when `out` was
    made with another scale or a stage cannot complete.
    """
    if isinstance(scale, str):
        if scale not in SCALES:
            raise unknown("scale", scale, SCALES)
        scale = SCALES[scale]
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInputError(f"workers must be an integer >= 1, got {workers!r}")
    root = Path(out)
    if root.exists() and not root.is_dir():
        raise InvalidInputError(f"--out {root} exists and is not a directory")
    check_scale(root, scale)
    st = _Stages(log)
    t0 = time.perf_counter()
    log(f"reproduce: scale {scale.name!r} into {root} with {workers} worker(s)")
    _stage_data(root, scale, workers, progress, st)
    detector = _stage_detector(root, scale, workers, st)
    policy = _stage_policy(root, scale, st)
    _stage_evaluate(root, scale, workers, progress, policy, detector, st)
    table, text = _stage_table(root, scale, st)
    log(f"reproduce: finished in {_wall(time.perf_counter() - t0)}; {root / 'table.md'}:\n")
    log(text)
    return ReproduceResult(root, scale, dict(st.status), table, text)
