"""Dataset generation speed: N episodes with K worker processes into a temp directory.

Prints a table, writes benchmarks/results/generate_speed.json, and ends with the headline
line `episodes_per_s`. Wall time includes starting the workers (spawn, imports, EGL).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from langpolicy.data.generate import GenerateConfig, generate
from langpolicy.data.stats import compute_stats
from langpolicy.provenance import stamped

PROJECTED_EPISODES = 10_000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=24)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--chunk-size", type=int, default=50)
    parser.add_argument("--out", default="benchmarks/results/generate_speed.json")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="langpolicy-gen-") as tmp:
        root = Path(tmp) / "ds"
        cfg = GenerateConfig(
            root,
            args.episodes,
            seed=args.seed,
            workers=args.workers,
            chunk_size=args.chunk_size,
            progress=False,
        )
        load_before = os.getloadavg()[0]
        t0 = time.perf_counter()
        result = generate(cfg)
        wall = time.perf_counter() - t0
        stats = compute_stats(root, verify=True)

    rate = result.episodes / wall
    row = {
        "episodes": result.episodes,
        "failures": result.failures,
        "attempted": result.attempted,
        "workers": args.workers,
        "chunk_size": args.chunk_size,
        "wall_s": wall,
        "episodes_per_s": rate,
        "attempts_per_s": result.attempted / wall,
        "bytes_per_episode": stats.bytes_per_episode,
        f"projected_bytes_{PROJECTED_EPISODES}": stats.bytes_per_episode * PROJECTED_EPISODES,
        f"projected_hours_{PROJECTED_EPISODES}": PROJECTED_EPISODES / rate / 3600,
        "pick_steps_mean": sum(stats.lengths["pick"]) / max(1, len(stats.lengths["pick"])),
        "pour_steps_mean": sum(stats.lengths["pour"]) / max(1, len(stats.lengths["pour"])),
        "cpu_count": os.cpu_count(),
        "load_average_1min_before": load_before,
        "machine": platform.processor() or platform.machine(),
    }
    print(
        f"{'episodes':>8} {'failures':>8} {'workers':>7} {'wall s':>7} {'ep/s':>6} "
        f"{'kB/ep':>6} {'10k eps GB':>10} {'10k eps h':>9}"
    )
    print(
        f"{row['episodes']:>8} {row['failures']:>8} {row['workers']:>7} {wall:>7.1f} "
        f"{rate:>6.2f} {stats.bytes_per_episode / 1e3:>6.1f} "
        f"{stats.bytes_per_episode * PROJECTED_EPISODES / 1e9:>10.2f} "
        f"{row[f'projected_hours_{PROJECTED_EPISODES}']:>9.2f}"
    )
    print(
        f"({os.cpu_count()} CPUs, load average {load_before:.1f} before the run; "
        f"wall time includes starting {args.workers} workers)"
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp_out = out.with_suffix(".tmp")
    tmp_out.write_text(json.dumps(stamped(row), indent=2) + "\n")
    tmp_out.replace(out)
    print(f"episodes_per_s: {rate:.2f}")


if __name__ == "__main__":
    main()
