"""Generation speed on each backend: N episodes with 1 and 2 workers, local processes and
Ray tasks, all in one run (so a loaded machine weighs on every figure alike).

Ray is started once (num_cpus = the most workers) and its worker processes warmed up
before the Ray runs; its start is timed apart (`ray_start_s`). Each run's wall time
includes its workers' set-up (simulator, imports). Prints a table, writes
benchmarks/results/backend_speed.json and ends with `name: value` lines, among them
`ray_speedup_2_workers` (2 Ray workers over 1).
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
from langpolicy.parallel import Backend


def _noop() -> int:
    return os.getpid()


def _run(kind: str, workers: int, episodes: int, seed: int) -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="langpolicy-backend-") as tmp:
        cfg = GenerateConfig(
            Path(tmp) / "ds",
            episodes,
            seed=seed,
            workers=workers,
            progress=False,
            backend=Backend(kind),
        )
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        result = generate(cfg)
        wall = time.perf_counter() - t0
    return {
        "backend": kind,
        "workers": workers,
        "episodes": result.episodes,
        "wall_s": wall,
        "episodes_per_s": result.episodes / wall,
        "load_before": load,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--out", default="benchmarks/results/backend_speed.json")
    args = parser.parse_args()

    rows = [_run("local", w, args.episodes, args.seed) for w in args.workers]
    import ray

    t0 = time.perf_counter()
    ray.init(num_cpus=max(args.workers), include_dashboard=False, logging_level="ERROR")
    ray_start = time.perf_counter() - t0
    noop = ray.remote(num_cpus=1)(_noop)
    ray.get([noop.remote() for _ in range(max(args.workers))])  # worker processes up
    rows += [_run("ray", w, args.episodes, args.seed) for w in args.workers]
    ray.shutdown()

    print(f"{'backend':>8} {'workers':>7} {'episodes':>8} {'wall s':>7} {'ep/s':>6} {'load':>5}")
    for r in rows:
        print(
            f"{r['backend']:>8} {r['workers']:>7} {r['episodes']:>8} {r['wall_s']:>7.1f} "
            f"{r['episodes_per_s']:>6.2f} {r['load_before']:>5.1f}"
        )
    rate = {(r["backend"], r["workers"]): r["episodes_per_s"] for r in rows}
    lo, hi = min(args.workers), max(args.workers)
    summary = {
        "rows": rows,
        "ray_start_s": ray_start,
        "cpu_count": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
        "ray_speedup_2_workers": rate[("ray", hi)] / rate[("ray", lo)],
        "local_speedup_2_workers": rate[("local", hi)] / rate[("local", lo)],
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".tmp").write_text(json.dumps(summary, indent=2) + "\n")
    out.with_suffix(".tmp").replace(out)
    print(f"ray_start_s: {ray_start:.1f}")
    for (kind, w), v in sorted(rate.items()):
        print(f"generate_episodes_per_s_{kind}_{w}: {v:.2f}")
    print(f"local_speedup_2_workers: {summary['local_speedup_2_workers']:.2f}")
    print(f"ray_speedup_2_workers: {summary['ray_speedup_2_workers']:.2f}")


if __name__ == "__main__":
    main()
