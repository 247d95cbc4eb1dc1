"""Scripted expert: success rate over many seeds, poured amounts, and replayability.

Prints a table, writes benchmarks/results/expert_eval.json and ends with the headline lines
`expert_success_rate`, `replay_keep_rate`.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
from tqdm import tqdm

from langpolicy.expert.rollout import replay_states, run_expert
from langpolicy.provenance import stamped
from langpolicy.sim.scene import sample_scene


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=500, help="number of scenes")
    parser.add_argument("--start", type=int, default=0, help="first seed")
    parser.add_argument("--replay", type=int, default=100, help="demos to replay")
    parser.add_argument("--out", default="benchmarks/results/expert_eval.json")
    args = parser.parse_args()

    rows = []
    t0 = time.perf_counter()
    for seed in tqdm(range(args.start, args.start + args.seeds), desc="expert", unit="ep"):
        ep = run_expert(sample_scene(seed), record_images=False)
        row = {
            "seed": seed,
            "quantity": ep.scene.task.quantity,
            "status": ep.status,
            "pick": ep.pick.success,
            "pour": ep.pour.success,
            "poured_fraction": ep.poured_fraction,
            "pick_steps": ep.pick.length,
            "pour_steps": ep.pour.length,
        }
        if ep.success and sum("replay_pick" in r for r in rows) < args.replay:
            row["replay_pick"], row["replay_pour"] = replay_states(ep)
        rows.append(row)
    wall = time.perf_counter() - t0

    n = len(rows)
    ok = [r for r in rows if r["pick"] and r["pour"]]
    replayed = [r for r in rows if "replay_pick" in r]
    kept = [r for r in replayed if r["replay_pick"] and r["replay_pour"]]
    frac = {
        q: np.array([r["poured_fraction"] for r in ok if r["quantity"] == q])
        for q in ("some", "all")
    }
    summary = {
        "episodes": n,
        "success_rate": len(ok) / n,
        "pick_rate": sum(r["pick"] for r in rows) / n,
        "failures": {
            s: sum(r["status"] == s for r in rows) for s in ("blowup", "no-plan", "timeout")
        },
        "replayed": len(replayed),
        "replay_keep_rate": len(kept) / max(len(replayed), 1),
        "poured_fraction": {
            q: {
                "p5": float(np.percentile(v, 5)),
                "median": float(np.median(v)),
                "p95": float(np.percentile(v, 95)),
                "share_in_25_65": float(np.mean((v >= 0.25) & (v <= 0.65))),
                "share_ge_90": float(np.mean(v >= 0.9)),
            }
            for q, v in frac.items()
            if v.size
        },
        "wall_s_per_episode": wall / n,
    }
    print(f"{'episodes':<28}{n}")
    print(f"{'expert success (pick+pour)':<28}{summary['success_rate']:.3f}")
    print(f"{'pick success':<28}{summary['pick_rate']:.3f}")
    print(f"{'failures by status':<28}{summary['failures']}")
    for q, st in summary["poured_fraction"].items():
        print(
            f"poured fraction '{q}':{'':<8}p5 {st['p5']:.2f}  median {st['median']:.2f}  "
            f"p95 {st['p95']:.2f}  in 25-65% {st['share_in_25_65']:.2f}  "
            f">=90% {st['share_ge_90']:.2f}"
        )
    print(f"{'replayed demos kept':<28}{len(kept)}/{len(replayed)}")
    print(f"{'wall s per episode':<28}{summary['wall_s_per_episode']:.2f}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(stamped({"summary": summary, "episodes": rows}), indent=2))
    tmp.replace(out)
    print(f"expert_success_rate: {summary['success_rate']:.3f}")
    print(f"replay_keep_rate: {summary['replay_keep_rate']:.3f}")


if __name__ == "__main__":
    main()
