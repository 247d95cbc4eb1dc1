"""Inference latency of one control step (`LanguagePolicy.act`) on one CPU thread.

Prints a small table, writes benchmarks/results/policy_latency.json, ends with `act_ms: X`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from langpolicy.policy.language import WordTable
from langpolicy.policy.model import LanguagePolicy, PolicyConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--out", default="benchmarks/results/policy_latency.json")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    words = WordTable("trainable", ["pick", "up", "the", "red", "cup"], 384)
    policy = LanguagePolicy(PolicyConfig(encoder="trainable"), words).eval()
    features = np.random.default_rng(0).random((6, 5)).astype(np.float32)
    mask = np.ones(6, dtype=bool)
    state = np.zeros(7)
    t0 = time.perf_counter()
    policy.reset(features, mask, "pick up the red cup", state)
    reset_ms = (time.perf_counter() - t0) * 1000
    for _ in range(50):
        policy.act(state)
    times = []
    for _ in range(args.steps):
        t = time.perf_counter()
        out = policy.act(state)
        times.append(time.perf_counter() - t)
        state = out.target
    ms = np.array(times) * 1000
    result = {
        "reset_ms": reset_ms,
        "act_ms_mean": float(ms.mean()),
        "act_ms_p50": float(np.median(ms)),
        "act_ms_p99": float(np.percentile(ms, 99)),
    }
    for k, v in result.items():
        print(f"{k:<14}{v:8.3f}")
    out_path = Path(args.out)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(result, indent=2))
    print(f"act_ms: {result['act_ms_mean']:.3f}")


if __name__ == "__main__":
    main()
