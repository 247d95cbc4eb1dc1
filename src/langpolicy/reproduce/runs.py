"""Table rows' training runs, cached under DIR/runs/<hash of config and data>, and their
evaluations, cached beside them; both resumable."""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, Final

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

RUNS_VERSION: Final[int] = 1
"""Part of every run's hash: bump it when what a run means changes."""
Log = Callable[[str], None]


LATER_TRAIN_FIELDS: Final[Mapping[str, Any]] = MappingProxyType({"word_noise": 0.0})
"""TrainConfig fields added after table runs were cached, with the value that changes
nothing: a run's cache key holds them only when set otherwise."""
LATER_POLICY_FIELDS: Final[Mapping[str, Any]] = MappingProxyType(
    {"phase_ceiling": 0.0, "snap_sentence": False, "commit_attention": False}
)
"""The same for PolicyConfig fields (TrainConfig.policy)."""


@dataclass(frozen=True)
class TrainSpec:
    """What a row trains, under which budget: everything its cache key depends on."""

    policy: PolicyConfig
    steps: int
    episodes: int | None = None
    """Train on the first N training episodes (None: all)."""
    budget_minutes: float = 0.0
    """Wall-clock training budget per run (0: none; the step count is the budget)."""

    def train_config(self) -> Any:
        from langpolicy.train import TrainConfig

        return TrainConfig(
            steps=self.steps,
            policy=self.policy,
            state_noise=SHIPPED_STATE_NOISE[0],
            state_noise_walk=SHIPPED_STATE_NOISE[1],
            loss_steps=SHIPPED_LOSS_STEPS,
        )

    def payload(self, data: str) -> dict[str, Any]:
        train = self.train_config().to_dict()
        for name, off in LATER_TRAIN_FIELDS.items():  # keys of runs made before them stay
            if train.get(name) == off:
                del train[name]
        for name, off in LATER_POLICY_FIELDS.items():
            if train["policy"].get(name) == off:
                del train["policy"][name]
        out = {
            "version": RUNS_VERSION,
            "train": train,
            "episodes": self.episodes,
            "budget_minutes": self.budget_minutes,
            "data": data,
        }
        revision = VARIANTS[self.policy.variant].revision
        if revision != 1:  # only then, so that unchanged variants keep their runs' keys
            out["variant_revision"] = revision
        return out

    def key(self, data: str) -> str:
        """16 hex digits of the sha256 of the payload (config, budget, data digest)."""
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
    """Train (or continue) the run to `spec.steps` or its budget; returns done.json.

    The budget counts the wall time of every session of this run (budget.json); training
    goes in chunks of eval_every steps, so a chunk always ends with a validation.
    """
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
    used = float((_read(run / "budget.json") or {}).get("used_s", 0.0))
    budget_s = 60.0 * spec.budget_minutes
    reason = "steps"
    while trainer.step < cfg.steps:
        if budget_s and used >= budget_s:
            reason = "budget"
            break
        end = min(cfg.steps, (trainer.step // cfg.eval_every + 1) * cfg.eval_every)
        if budget_s:  # the trainer stops itself within the chunk when the budget runs out
            trainer.cfg = replace(cfg, budget_minutes=(budget_s - used) / 60.0)
        t0 = time.perf_counter()
        trainer.run(until=end)
        used += time.perf_counter() - t0
        _write(run / "budget.json", {"used_s": used, "step": trainer.step})
        if trainer.step < end:
            reason = "budget"
            break
    if not (out / "best.safetensors").is_file():
        trainer.save("best")
    n_eps = len({int(s["seed"]) for s in subset}) if subset and "seed" in subset[0] else None
    done = {
        "step": trainer.step,
        "steps": cfg.steps,
        "used_s": round(used, 1),
        "stopped_by": reason,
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


def evaluate_run(
    run: Path,
    ev: EvalSpec,
    episodes: int,
    detector: Path | None,
    workers: int,
    progress: bool,
) -> tuple[dict[str, Any], bool]:
    """The run's metrics for one evaluation (cached under run/eval/<name>/ with a stamp of
    the checkpoint, the detector, the seeds and the episode count); (metrics, was cached)."""
    from langpolicy.evaluate.evaluate import evaluate_seeds, write_results

    model = run / "train" / "best.safetensors"
    if not model.is_file():
        raise ReproduceError(f"{run} has no trained checkpoint to evaluate ({model})")
    stamp, directory = _eval_stamp(run, ev, episodes, detector)
    cached = evaluated(directory, stamp)
    if cached is not None:
        return cached, True
    use_detector = detector if ev.perception == "detector" else None
    flags = CONDITIONS[ev.condition]
    result = evaluate_seeds(
        model,
        EVAL_SEED,
        episodes,
        workers=workers,
        perception=ev.perception,
        detector=use_detector,
        mode=ev.mode,
        heldout_words=flags.get("heldout_words", False),
        illumination=flags.get("illumination", False),
        push=flags.get("push", False),
        progress=progress,
    )
    write_results(result, directory)
    _write(directory / "stamp.json", stamp)  # last: a killed evaluation is redone
    metrics: dict[str, Any] = result["metrics"]
    return metrics, False


def cached_row(
    run: Path, ev: EvalSpec, episodes: int, detector: Path | None
) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """(done.json, metrics) of a row finished earlier (trained and evaluated exactly so),
    without training or evaluating anything; None if either is missing."""
    done = trained(run)
    if done is None or not (run / "train" / "best.safetensors").is_file():
        return None
    stamp, directory = _eval_stamp(run, ev, episodes, detector)
    metrics = evaluated(directory, stamp)
    return None if metrics is None else (done, metrics)


def _eval_stamp(
    run: Path, ev: EvalSpec, episodes: int, detector: Path | None
) -> tuple[dict[str, Any], Path]:
    """What an evaluation's cache must match (checkpoint, detector, seeds, episodes, mode,
    condition, perception), and where it lives."""
    model = run / "train" / "best.safetensors"
    use_detector = detector if ev.perception == "detector" else None
    if ev.perception == "detector" and detector is None:
        raise ReproduceError(f"evaluation {ev.name} needs the detector")
    stamp = {
        "seed": EVAL_SEED,
        "episodes": episodes,
        "mode": ev.mode,
        "condition": ev.condition,
        "perception": ev.perception,
        "model": file_digest(model),
        "detector": file_digest(use_detector),
    }
    return stamp, run / "eval" / ev.name
