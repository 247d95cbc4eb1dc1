"""The pipeline's resumable stages: data, detector, policy, evaluation (skipped when done)."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any, Final

from langpolicy.errors import LangPolicyError
from langpolicy.reproduce.scale import (
    CONDITIONS,
    EVAL_SEED,
    SHIPPED_LOSS_STEPS,
    SHIPPED_STATE_NOISE,
    TRAIN_SEED,
    VAL_SEED,
    ReproduceError,
    ReproduceScale,
)


class Stages:
    """Prints a line when a stage starts and when it ends (with wall time) or is skipped."""

    NAMES: Final[tuple[str, ...]] = ("data", "detector", "policy", "evaluate", "table")

    def __init__(self, log: Callable[[str], None], names: Sequence[str] = NAMES) -> None:
        self.log = log
        self.names = tuple(names)
        self.status: dict[str, str] = {}

    def _tag(self, name: str) -> str:
        return f"reproduce [{self.names.index(name) + 1}/{len(self.names)}] {name}"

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
            self.log(f"{self._tag(name)}: failed after {wall(time.perf_counter() - t0)}")
            raise
        self.status[name] = "done"
        self.log(f"{self._tag(name)}: done in {wall(time.perf_counter() - t0)}")


def wall(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.1f} s"
    minutes, s = divmod(round(seconds), 60)
    if minutes < 60:
        return f"{minutes} min {s:02d} s"
    return f"{minutes // 60} h {minutes % 60:02d} min"


def log_line(line: str) -> None:
    print(line, flush=True)
    sys.stderr.flush()


def _dataset_complete(root: Path, cfg: Any) -> bool:
    from langpolicy.data.manifest import args_of, read_manifest

    data = read_manifest(root) if root.is_dir() else None
    return bool(data and data.get("status") == "complete" and args_of(data) == cfg.args)


def stage_data(out: Path, scale: ReproduceScale, workers: int, progress: bool, st: Stages) -> None:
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


def stage_detector(out: Path, scale: ReproduceScale, workers: int, st: Stages) -> Path:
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


def stage_policy(out: Path, scale: ReproduceScale, st: Stages) -> Path:
    from langpolicy.policy.checkpoint import extra_info
    from langpolicy.train import TrainConfig, train_on_dataset

    run = out / "policy"
    best = run / "best.safetensors"
    step = _step_of(run / "last.safetensors", extra_info)
    if step == scale.policy_steps and best.is_file():
        st.skip("policy", f"trained to step {step}")
        return best
    cfg = TrainConfig(
        steps=scale.policy_steps,
        state_noise=SHIPPED_STATE_NOISE[0],
        state_noise_walk=SHIPPED_STATE_NOISE[1],
        loss_steps=SHIPPED_LOSS_STEPS,
    )
    if scale.policy is not None:
        cfg = replace(cfg, policy=scale.policy)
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


def stage_evaluate(
    out: Path,
    scale: ReproduceScale,
    workers: int,
    progress: bool,
    policy: Path,
    detector: Path,
    st: Stages,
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
                f"seq {m['seq']['rate']:.2f} in {wall(time.perf_counter() - t0)}"
            )
