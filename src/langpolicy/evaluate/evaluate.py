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
    out = []
    for seed in job.seeds:
        if job.perception != "oracle":
            raise InvalidInputError(f"perception {job.perception!r} is not available yet")
        perception = OraclePerception(stream(seed, STREAM_EVAL_ORDER))
        result: EpisodeOutcome = run_episode(
            policy, sample_scene(seed), perception, cfg=cfg, heldout_words=job.heldout_words
        )
        out.append(result.to_json())
    return out


def evaluate_seeds(
    model: str | Path,
    seeds: Sequence[int],
    *,
    workers: int = 1,
    perception: str = "oracle",
    heldout_words: bool = False,
) -> dict[str, Any]:
    """Closed-loop episodes on `seeds`; returns {"metrics": ..., "episodes": [...]}."""
    if workers < 1:
        raise InvalidInputError(f"workers must be >= 1, got {workers}")
    parts = [tuple(int(s) for s in seeds[i::workers]) for i in range(workers)]
    jobs = [EvalJob(str(model), p, perception, heldout_words) for p in parts if p]
    if len(jobs) == 1:
        results = [_worker(jobs[0])]
    else:
        ctx = mp.get_context("spawn")
        os.environ.setdefault("MUJOCO_GL", "egl")
        with ctx.Pool(len(jobs)) as pool:
            results = pool.map(_worker, jobs)
    episodes = sorted((e for r in results for e in r), key=lambda e: e["seed"])
    return {"metrics": summarize(episodes), "episodes": episodes}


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
