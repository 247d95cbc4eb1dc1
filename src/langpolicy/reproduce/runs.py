"""Table rows' training runs, cached under DIR/runs/<hash of config and data>, and their
evaluations, cached beside them; both resumable."""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import KW_ONLY, dataclass
from pathlib import Path
from typing import Any, Final

from langpolicy.errors import InvalidInputError
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.variants import VARIANTS
from langpolicy.reproduce.rows import EvalSpec
from langpolicy.reproduce.scale import (
    CONDITIONS,
    EVAL_SEED,
    SHIPPED_LOSS_STEPS,
    SHIPPED_STATE_NOISE,
    ReproduceError,
)

RUNS_VERSION: Final[int] = 2
"""Part of every run's hash: bump it when what a run means changes. Version 2 (0.1.0,
2026-12-18): a run trains exactly its steps under a training seed of its own, with no
wall-clock budget; runs of version 1 (one seed, some stopped by the clock) keep their
directories but are never reused, since no version-2 key matches them."""
TRAIN_SEEDS: Final[tuple[int, ...]] = (0, 1, 2)
"""The training seeds of every table row (TrainConfig.seed): mean and spread over them."""
Log = Callable[[str], None]


@dataclass(frozen=True)
class TrainSpec:
    """What a row trains with which training seed: everything its cache key depends on.
    The budget is `steps` alone, never wall clock, so a loaded CPU cannot change a run."""

    policy: PolicyConfig
    steps: int
    _: KW_ONLY
    seed: int = 0
    """TrainConfig.seed: the model's initialization, the data order and the augmentation."""
    episodes: int | None = None
    """Train on the first N training episodes (None: all)."""

    def __post_init__(self) -> None:
        for name in ("steps", "seed"):
            value = getattr(self, name)
            low = 1 if name == "steps" else 0
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise InvalidInputError(f"{name} must be an integer >= {low}, got {value!r}")

    def train_config(self) -> Any:
        from langpolicy.train import TrainConfig

        return TrainConfig(
            steps=self.steps,
            seed=self.seed,
            budget_minutes=0.0,
            policy=self.policy,
            state_noise=SHIPPED_STATE_NOISE[0],
            state_noise_walk=SHIPPED_STATE_NOISE[1],
            loss_steps=SHIPPED_LOSS_STEPS,
        )

    def payload(self, data: str) -> dict[str, Any]:
        return {
            "version": RUNS_VERSION,
            "train": self.train_config().to_dict(),  # the seed included
            "episodes": self.episodes,
            "data": data,
            "variant_revision": VARIANTS[self.policy.variant].revision,
        }

    def key(self, data: str) -> str:
        """16 hex digits of the sha256 of the payload (config, seed, steps, data digest)."""
        text = json.dumps(self.payload(data), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def data_digest(roots: Sequence[Path]) -> str:
    """sha256 over the datasets' manifests: their arguments and every used chunk's digest."""
    from langpolicy.data.manifest import load_manifest

    h = hashlib.sha256()
    for root in roots:
        m = load_manifest(Path(root))
        used = [(e["sha256"], int(e["episodes_used"])) for e in m["used"]]
        h.update(json.dumps({"args": m["args"], "used": used}, sort_keys=True).encode())
    return h.hexdigest()


def dataset_episodes(roots: Sequence[Path]) -> int:
    """Episodes in the datasets (their manifests' used chunks)."""
    from langpolicy.data.manifest import load_manifest

    return sum(int(e["episodes_used"]) for r in roots for e in load_manifest(Path(r))["used"])


def file_digest(path: Path | None) -> str | None:
    if path is None:
        return None
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _read(path: Path) -> dict[str, Any] | None:
    try:
        out: dict[str, Any] = json.loads(path.read_text())
        return out
    except (OSError, ValueError):
        return None


def _write(path: Path, payload: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(payload, indent=2) + "\n")
    tmp.replace(path)


def first_episodes(samples: list[dict[str, Any]], episodes: int | None) -> list[dict[str, Any]]:
    """The samples of the first `episodes` episodes (by seed order in the data); all if None."""
    if episodes is None:
        return samples
    seeds = sorted({int(s["seed"]) for s in samples})[:episodes]
    keep = set(seeds)
    return [s for s in samples if int(s["seed"]) in keep]


@contextlib.contextmanager
def run_lock(run: Path, log: Log) -> Iterator[None]:
    """Hold DIR/runs/<key>/.lock while a row trains and evaluates, so that two `reproduce`
    processes given overlapping rows take turns (the second then finds it cached) instead
    of writing one run's files at once. The OS drops the lock if its process dies."""
    run.mkdir(parents=True, exist_ok=True)
    with open(run / ".lock", "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            log(f"  run {run.name} is busy in another process; waiting for it")
            fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def trained(run: Path) -> dict[str, Any] | None:
    """DIR/runs/<key>/done.json: the finished run's step, wall time and why it stopped."""
    return _read(run / "done.json")


def train_run(
    run: Path,
    spec: TrainSpec,
    data: str,
    train_dirs: Sequence[Path],
    val_dirs: Sequence[Path],
    log: Log,
    progress: bool = True,
) -> dict[str, Any]:
    """Train (or continue from its last checkpoint) the run to exactly `spec.steps`;
    returns done.json, written last, so a killed run is continued and a finished one kept."""
    done = trained(run)
    if done is not None:
        return done
    from langpolicy.train import Trainer, load_samples, step_limits

    _write(run / "spec.json", spec.payload(data))
    cfg = spec.train_config()
    samples = load_samples(train_dirs, "train", cfg.candidates)
    limits = step_limits(samples)  # the whole set's: every row gets the same step limits
    subset = first_episodes(samples, spec.episodes)
    val = load_samples(val_dirs, "validation", cfg.candidates)
    extra = {"data": [str(Path(d).resolve()) for d in train_dirs], "run": run.name, **limits}
    out = run / "train"
    trainer = Trainer(cfg, subset, val or None, out, log=log, extra=extra, progress=progress)
    if (out / "last.safetensors").is_file() and (out / "state.pt").is_file():
        trainer.resume()
    used = float((_read(run / "wall.json") or {}).get("used_s", 0.0))
    t0 = time.perf_counter()
    trainer.run()
    used += time.perf_counter() - t0
    _write(run / "wall.json", {"used_s": used, "step": trainer.step})
    if trainer.step != cfg.steps:
        raise ReproduceError(f"{run} stopped at step {trainer.step} of {cfg.steps}")
    if not (out / "best.safetensors").is_file():
        trainer.save("best")
    n_eps = len({int(s["seed"]) for s in subset}) if subset and "seed" in subset[0] else None
    done = {
        "step": trainer.step,
        "steps": cfg.steps,
        "seed": spec.seed,
        "used_s": round(used, 1),
        "episodes": n_eps,
        "samples": len(subset),
        "best_val": trainer.best_val if math.isfinite(trainer.best_val) else None,
    }
    _write(run / "done.json", done)
    return done


def evaluated(directory: Path, stamp: dict[str, Any]) -> dict[str, Any] | None:
    """The cached metrics.json of an evaluation, if it was made with exactly `stamp`."""
    if _read(directory / "stamp.json") != stamp:
        return None
    return _read(directory / "metrics.json")


def eval_stamp(model: Path, ev: EvalSpec, episodes: int, detector: Path | None) -> dict[str, Any]:
    """What an evaluation's cache must match: checkpoint, detector, seeds, episodes, mode,
    condition, perception."""
    if ev.perception == "detector" and detector is None:
        raise ReproduceError(f"evaluation {ev.name} needs the detector")
    return {
        "seed": EVAL_SEED,
        "episodes": episodes,
        "mode": ev.mode,
        "condition": ev.condition,
        "perception": ev.perception,
        "model": file_digest(model),
        "detector": file_digest(detector if ev.perception == "detector" else None),
    }


def _set_aside(directory: Path, stamp: dict[str, Any]) -> None:
    """Move an evaluation begun with other arguments to DIR.old-N (nothing is deleted), so
    that resuming never mixes its episodes with these."""
    if not directory.exists() or _read(directory / "pending.json") == stamp:
        return
    n = 1
    while directory.with_name(f"{directory.name}.old-{n}").exists():
        n += 1
    directory.rename(directory.with_name(f"{directory.name}.old-{n}"))


def evaluate_model(
    model: Path,
    directory: Path,
    ev: EvalSpec,
    episodes: int,
    detector: Path | None,
    workers: int,
    progress: bool,
) -> tuple[dict[str, Any], bool]:
    """The metrics of `model` under one evaluation, cached in `directory` with its stamp;
    (metrics, was cached). The episodes go to DIR/episodes.jsonl as they finish, so a killed
    evaluation resumes where it stopped (langpolicy.evaluate.evaluate_seeds(out=...))."""
    from langpolicy.evaluate.evaluate import evaluate_seeds

    if not model.is_file():
        raise ReproduceError(f"no trained checkpoint to evaluate ({model})")
    stamp = eval_stamp(model, ev, episodes, detector)
    cached = evaluated(directory, stamp)
    if cached is not None:
        return cached, True
    _set_aside(directory, stamp)
    _write(directory / "pending.json", stamp)
    flags = CONDITIONS[ev.condition]
    result = evaluate_seeds(
        model,
        EVAL_SEED,
        episodes,
        workers=workers,
        perception=ev.perception,
        detector=detector if ev.perception == "detector" else None,
        mode=ev.mode,
        heldout_words=flags.get("heldout_words", False),
        illumination=flags.get("illumination", False),
        push=flags.get("push", False),
        progress=progress,
        out=directory,
    )
    metrics: dict[str, Any] = result["metrics"]
    _write(directory / "metrics.json", metrics)
    _write(directory / "stamp.json", stamp)  # last: without it the evaluation is resumed
    return metrics, False


def run_model(run: Path) -> Path:
    """The checkpoint a row's run is evaluated with: the best on validation loss."""
    return run / "train" / "best.safetensors"


def cached_row(
    run: Path, ev: EvalSpec, episodes: int, detector: Path | None
) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """(done.json, metrics) of a row finished earlier (trained and evaluated exactly so),
    without training or evaluating anything; None if either is missing."""
    done = trained(run)
    if done is None or not run_model(run).is_file():
        return None
    stamp = eval_stamp(run_model(run), ev, episodes, detector)
    metrics = evaluated(run / "eval" / ev.name, stamp)
    return None if metrics is None else (done, metrics)
