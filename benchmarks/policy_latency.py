"""Inference latency of one control step (`act`) on one CPU thread: the paper's single model
and the shipped policy (an ensemble of four of them, or the file given with --model).

Prints a small table, writes benchmarks/results/policy_latency.json, ends with `act_ms: X`
(the shipped policy's mean).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from langpolicy.policy.base import PolicyModule
from langpolicy.policy.checkpoint import load_policy
from langpolicy.policy.language import WordTable
from langpolicy.policy.model import LanguagePolicy, PolicyConfig
from langpolicy.provenance import stamped

SHIPPED = Path(__file__).parents[1] / "src" / "langpolicy" / "assets" / "policy.safetensors"


def measure(policy: PolicyModule, steps: int) -> dict[str, float]:
    features = np.random.default_rng(0).random((6, 5)).astype(np.float32)
    features[:, 0] = np.round(features[:, 0] * 22) / 22  # valid class indices
    mask = np.ones(6, dtype=bool)
    state = np.zeros(7)
    t0 = time.perf_counter()
    policy.reset(features, mask, "pick up the red cup", state)
    reset_ms = (time.perf_counter() - t0) * 1000
    for _ in range(50):
        policy.act(state)
    times = []
    for _ in range(steps):
        t = time.perf_counter()
        out = policy.act(state)
        times.append(time.perf_counter() - t)
        state = out.target
    ms = np.array(times) * 1000
    return {
        "reset_ms": reset_ms,
        "act_ms_mean": float(ms.mean()),
        "act_ms_p50": float(np.median(ms)),
        "act_ms_p99": float(np.percentile(ms, 99)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--model", default=str(SHIPPED), help="policy file (default: shipped)")
    parser.add_argument("--out", default="benchmarks/results/policy_latency.json")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    words = WordTable("trainable", ["pick", "up", "the", "red", "cup"], 384)
    single = LanguagePolicy(PolicyConfig(encoder="trainable"), words).eval()
    result = {
        "single": measure(single, args.steps),
        "shipped": measure(load_policy(args.model), args.steps),
        "model": args.model,
    }
    print(f"{'':<14}{'single':>10}{'shipped':>10}")
    for k in result["single"]:
        print(f"{k:<14}{result['single'][k]:10.3f}{result['shipped'][k]:10.3f}")
    out_path = Path(args.out)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(stamped(result), indent=2))
    print(f"act_ms: {result['shipped']['act_ms_mean']:.3f}")


if __name__ == "__main__":
    main()
