"""Closed-loop evaluation speed: 100 episodes of the shipped policy on 2 workers.

Prints a small table, writes benchmarks/results/eval_speed.json and ends with
`eval_100_episodes_s: X`. The expert seed filter and the expert's reference demonstrations
(MAE, GT mode) are off here: the expert is timed separately (benchmarks/expert_eval.py).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from langpolicy.cli import SHIPPED_POLICY
from langpolicy.evaluate.evaluate import evaluate_seeds
from langpolicy.provenance import stamped


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--model", default=str(SHIPPED_POLICY))
    parser.add_argument("--perception", default="oracle", choices=("oracle", "detector"))
    parser.add_argument("--out", default="benchmarks/results/eval_speed.json")
    args = parser.parse_args()
    t0 = time.perf_counter()
    result = evaluate_seeds(
        args.model,
        1_000_000,
        args.episodes,
        workers=args.workers,
        perception=args.perception,
        expert_filter=False,
        expert=False,
    )
    wall = time.perf_counter() - t0
    m = result["metrics"]
    steps = sum(e["pick"]["steps"] + (e["pour"] or {}).get("steps", 0) for e in result["episodes"])
    rows = {
        "episodes": m["n"],
        "workers": args.workers,
        "perception": args.perception,
        "wall_s": wall,
        "control_steps": steps,
        "steps_per_s": steps / wall,
        "seq": m["seq"]["rate"],
    }
    for k, v in rows.items():
        print(f"{k:<15}{v:>12.2f}" if isinstance(v, float) else f"{k:<15}{v:>12}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(stamped(rows), indent=2))
    print(f"eval_100_episodes_s: {wall * 100 / max(m['n'], 1):.1f}")


if __name__ == "__main__":
    main()
