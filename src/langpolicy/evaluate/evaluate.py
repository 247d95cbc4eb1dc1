"""Evaluate a policy over many scenes in closed loop, in parallel; write the metrics."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.metrics import rate
from langpolicy.evaluate.runner import STREAM_EVAL_ORDER, EpisodeOutcome, RunnerConfig, run_episode
from langpolicy.sim.success import SUCCESS_CONSTANTS


@dataclass(frozen=True)
class EvalJob:
    model: str
    seeds: tuple[int, ...]
    perception: str = "oracle"
    heldout_words: bool = False
    expert_filter: bool = True


def _worker(job: EvalJob) -> list[dict[str, Any]]:
    import torch

    from langpolicy.perception.oracle import OraclePerception
    from langpolicy.policy.checkpoint import extra_info, load_policy
    from langpolicy.sim.scene import sample_scene
    from langpolicy.sim.seeds import stream

    torch.set_num_threads(1)
    policy = load_policy(job.model)
    extra = extra_info(job.model)
    cfg = RunnerConfig(
        max_pick_steps=int(extra.get("max_pick_steps", 250)),
        max_pour_steps=int(extra.get("max_pour_steps", 320)),
    )
    from langpolicy.expert.rollout import run_expert

    out: list[dict[str, Any]] = []
    for seed in job.seeds:
        scene = sample_scene(seed)
        if job.expert_filter and not run_expert(scene, record_images=False).success:
            out.append({"seed": seed, "skipped": True})
            continue
        if job.perception != "oracle":
            raise InvalidInputError(f"perception {job.perception!r} is not available yet")
        perception = OraclePerception(stream(seed, STREAM_EVAL_ORDER))
        result: EpisodeOutcome = run_episode(
            policy, scene, perception, cfg=cfg, heldout_words=job.heldout_words
        )
        out.append(result.to_json())
    return out


def evaluate_seeds(
    model: str | Path,
    start: int,
    episodes: int,
    *,
    workers: int = 1,
    perception: str = "oracle",
    heldout_words: bool = False,
    allow_validation: bool = False,
    expert_filter: bool = True,
) -> dict[str, Any]:
    """Closed-loop episodes on the first `episodes` seeds from `start` whose expert
    demonstration succeeds (skipped seeds are counted); test seeds only, unless
    `allow_validation` admits validation seeds for model selection."""
    from langpolicy.constants import TEST_SEED_START, VALIDATION_SEED_START

    floor = VALIDATION_SEED_START if allow_validation else TEST_SEED_START
    if start < floor:
        raise InvalidInputError(
            f"evaluation seeds must be >= {floor} ("
            + (
                "validation or test"
                if allow_validation
                else f"test; --validation admits {VALIDATION_SEED_START}..{TEST_SEED_START - 1}"
            )
            + f"), got {start}: training data comes from lower seeds"
        )
    if workers < 1 or episodes < 1:
        raise InvalidInputError(f"workers and episodes must be >= 1, got {workers}, {episodes}")
    kept: list[dict[str, Any]] = []
    skipped: list[int] = []
    next_seed = start
    while len(kept) < episodes:
        want = episodes - len(kept)
        batch = list(range(next_seed, next_seed + want + (want // 20 + 1 if expert_filter else 0)))
        next_seed = batch[-1] + 1
        results = _map(model, batch, workers, perception, heldout_words, expert_filter)
        for e in sorted(results, key=lambda e: e["seed"]):
            if e.get("skipped"):
                skipped.append(int(e["seed"]))
            elif len(kept) < episodes:
                kept.append(e)
    metrics = summarize(kept)
    metrics["n_skipped"] = len(skipped)
    metrics["seeds"] = {"start": start, "skipped": skipped}
    return {"metrics": metrics, "episodes": kept}


def _map(
    model: str | Path,
    seeds: Sequence[int],
    workers: int,
    perception: str,
    heldout_words: bool,
    expert_filter: bool,
) -> list[dict[str, Any]]:
    parts = [tuple(int(s) for s in seeds[i::workers]) for i in range(workers)]
    jobs = [EvalJob(str(model), p, perception, heldout_words, expert_filter) for p in parts if p]
    if len(jobs) == 1:
        return _worker(jobs[0])
    ctx = mp.get_context("spawn")
    os.environ.setdefault("MUJOCO_GL", "egl")
    with ctx.Pool(len(jobs)) as pool:
        return [e for r in pool.map(_worker, jobs) for e in r]


def print_table(m: dict[str, Any]) -> None:
    """The paper's columns, with 95% CIs."""
    print(f"{'metric':<18}{'rate':>7}  {'95% CI':<15}{'n':>5}")
    for key in ("pick", "pour", "seq", "pour_given_pick"):
        r = m[key]
        print(f"{key:<18}{r['rate']:>7.3f}  [{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}]   {r['n']:>5}")
    print(f"{'attention acc.':<18}{m['attention_accuracy']:>7.3f}")
    print(
        f"skipped seeds {m.get('n_skipped', 0)}, blow-ups {m['n_blowup']}, "
        f"time-outs {m['n_timeout']}"
    )


def summarize(episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The success rates over every episode (an episode that never grasps is a failure)."""
    pick = [bool(e["pick_success"]) for e in episodes]
    pour = [bool(e["pour_success"]) for e in episodes]
    seq = [a and b for a, b in zip(pick, pour, strict=True)]
    given = [b for a, b in zip(pick, pour, strict=True) if a]
    attn = [e["pick"]["attended"] == e["cup"] for e in episodes] + [
        e["pour"] is not None and e["pour"]["attended"] == e["bowl"] for e in episodes
    ]
    return {
        "n": len(episodes),
        "pick": rate(pick),
        "pour": rate(pour),
        "seq": rate(seq),
        "pour_given_pick": rate(given),
        "attention_accuracy": float(np.mean(attn)) if attn else 0.0,
        "n_blowup": sum(e["status"] == "blowup" for e in episodes),
        "n_timeout": sum(e["status"] == "timeout" for e in episodes),
        "success_constants": dict(SUCCESS_CONSTANTS),
    }


def write_results(result: dict[str, Any], out: str | Path) -> None:
    """DIR/metrics.json and DIR/episodes.jsonl, written atomically."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    tmp = d / "metrics.json.tmp"
    tmp.write_text(json.dumps(result["metrics"], indent=2))
    tmp.replace(d / "metrics.json")
    tmp = d / "episodes.jsonl.tmp"
    tmp.write_text("".join(json.dumps(e) + "\n" for e in result["episodes"]))
    tmp.replace(d / "episodes.jsonl")
