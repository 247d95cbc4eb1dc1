"""Do torch's reproducibility settings change the shipped policy's closed-loop episode?

One episode (the shipped policy, oracle perception, the generator's sentences for the
seed) is run in a fresh process per setting, and every simulated state of both sub-tasks
is compared with the default run's: the default twice (the same machine repeats itself?),
one torch thread, torch.use_deterministic_algorithms(True), MKL's conditional numerical
reproducibility (MKL_CBWR=COMPATIBLE: one code path on every x86 CPU) and oneDNN capped
at AVX2 (ONEDNN_MAX_CPU_ISA=AVX2). A setting that changes the states here shows that the
default takes a CPU-specific path, which another CPU may not take.

Prints a table, writes benchmarks/results/action_determinism.json, ends with
`name: value` lines.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from langpolicy.provenance import stamped

SETTINGS: dict[str, dict[str, str]] = {
    "default": {},
    "default again": {},
    "1 thread": {"LP_THREADS": "1"},
    "deterministic algorithms": {"LP_DETERMINISTIC": "1"},
    "MKL_CBWR=COMPATIBLE": {"MKL_CBWR": "COMPATIBLE"},
    "ONEDNN_MAX_CPU_ISA=AVX2": {"ONEDNN_MAX_CPU_ISA": "AVX2"},
}


def child(seed: int) -> None:
    """Run the episode in this process; print its states (pick then pour) as JSON."""
    import torch

    import langpolicy

    if os.environ.get("LP_THREADS"):
        torch.set_num_threads(int(os.environ["LP_THREADS"]))
    if os.environ.get("LP_DETERMINISTIC"):
        torch.use_deterministic_algorithms(True)
    from langpolicy.evaluate.runner import generated_texts

    t0 = time.perf_counter()
    pick, pour = generated_texts(langpolicy.make_scene(seed))
    episode = langpolicy.run_episode(pick, pour, seed=seed, perception="oracle")
    states = episode.pick.states + (episode.pour.states if episode.pour else [])
    result = {
        "states": states,
        "seq_success": episode.seq_success,
        "threads": torch.get_num_threads(),
        "wall_s": time.perf_counter() - t0,
    }
    json.dump(result, sys.stdout)  # to the parent, not a results file
    print()


def run(setting: dict[str, str], seed: int) -> dict[str, Any]:
    env = {**os.environ, **setting}
    done = subprocess.run(
        [sys.executable, __file__, "--child", "--seed", str(seed)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    out: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return out


def compare(a: list[list[float]], b: list[list[float]]) -> dict[str, Any]:
    """First step where the states part (None: never), and the largest difference."""
    n = min(len(a), len(b))
    x, y = np.asarray(a[:n]), np.asarray(b[:n])
    differs = np.flatnonzero(np.any(x != y, axis=1))
    first = int(differs[0]) if differs.size else (None if len(a) == len(b) else n)
    return {
        "identical": first is None,
        "first_step_apart": first,
        "max_abs_diff": float(np.max(np.abs(x - y))) if n else 0.0,
        "steps": [len(a), len(b)],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seed", type=int, default=1_000_000)
    parser.add_argument("--out", default="benchmarks/results/action_determinism.json")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.seed)
        return
    runs = {name: run(s, args.seed) for name, s in SETTINGS.items()}
    base = runs["default"]["states"]
    rows = []
    print(f"{'setting':<26}{'threads':>8}{'identical':>10}{'first apart':>12}{'max diff':>11}")
    for name, r in runs.items():
        c = compare(base, r["states"])
        rows.append({"setting": name, "env": SETTINGS[name], "threads": r["threads"],
                     "seq_success": r["seq_success"], "wall_s": r["wall_s"], **c})  # fmt: skip
        first = "-" if c["first_step_apart"] is None else str(c["first_step_apart"])
        print(f"{name:<26}{r['threads']:>8}{c['identical']!s:>10}{first:>12}"
              f"{c['max_abs_diff']:>11.2e}")  # fmt: skip
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(stamped({"seed": args.seed, "rows": rows}), indent=2))
    for r in rows:
        key = r["setting"].lower().replace(" ", "_").replace("=", "_")
        print(f"identical_{key}: {int(r['identical'])}")


if __name__ == "__main__":
    main()
