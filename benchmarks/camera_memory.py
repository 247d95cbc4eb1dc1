"""Camera set-up time and the memory a process keeps per camera made and closed.

Each way of making cameras runs in a fresh spawned process (so one does not inherit the
other's GL state): N cameras of one scene, each drawing one RGB frame, then closed (or
dropped, for the shared context). Memory is the process's resident set growth over the
N, after one warm-up camera; time is the mean construction time after the first.

Prints a table, writes benchmarks/results/camera_memory.json, and ends with the headline
lines `shared_rss_growth_mb`, `renderer_rss_growth_mb` (over the N cameras; the shared
context's growth is bounded by its renewal, so it does not grow with N past a few dozen),
`shared_make_ms`, `renderer_make_ms`.
"""

from __future__ import annotations

import argparse
import gc
import json
import multiprocessing as mp
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from langpolicy.provenance import stamped

WAYS: dict[str, tuple[bool, bool]] = {  # name: (the shared context, closed)
    "shared, closed": (True, True),
    "shared, dropped": (True, False),
    "mujoco.Renderer, closed": (False, True),
}


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def _measure(shared: bool, close: bool, n: int) -> dict[str, float]:
    from langpolicy.sim import mujoco
    from langpolicy.sim.camera import Camera
    from langpolicy.sim.scene import sample_scene
    from langpolicy.sim.world import World

    world = World(sample_scene(0))

    def one() -> float:
        t0 = time.perf_counter()
        if shared:
            cam = Camera(world.model)
            made = time.perf_counter() - t0
            cam.rgb(world.data)
        else:
            cam = mujoco.Renderer(world.model, height=320, width=569)
            made = time.perf_counter() - t0
            cam.update_scene(world.data, camera="main")
            cam.render()
        if close:
            cam.close()
        del cam
        gc.collect()
        return made

    first = one()
    rss0 = _rss_mb()
    made = [one() for _ in range(n)]
    grown = _rss_mb() - rss0
    return {
        "cameras": n,
        "first_make_ms": 1e3 * first,
        "make_ms": 1e3 * sum(made) / n,
        "rss_growth_mb": grown,
        "mb_per_camera": grown / n,
    }


COLUMNS = (  # header, key, width, format
    ("n", "cameras", 5, "d"),
    ("first ms", "first_make_ms", 9, ".0f"),
    ("make ms", "make_ms", 8, ".1f"),
    ("RSS +MB", "rss_growth_mb", 8, ".1f"),
    ("MB/camera", "mb_per_camera", 10, ".3f"),
)


def _table(rows: dict[str, dict[str, float]]) -> list[str]:
    head = f"{'cameras':<26}" + "".join(f" {h:>{w}}" for h, _, w, _ in COLUMNS)
    body = [
        f"{way:<26}" + "".join(f" {r[k]:>{w}{fmt}}" for _, k, w, fmt in COLUMNS)
        for way, r in rows.items()
    ]
    return [head, *body]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cameras", type=int, default=200)
    parser.add_argument("--out", default="benchmarks/results/camera_memory.json")
    args = parser.parse_args()
    if args.cameras < 1:
        parser.error(f"--cameras must be >= 1, got {args.cameras}")

    ctx = mp.get_context("spawn")
    rows = {}
    for way, (shared, close) in WAYS.items():
        with ctx.Pool(1) as pool:
            rows[way] = pool.apply(_measure, (shared, close, args.cameras))

    for line in _table(rows):
        print(line)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(stamped({"rows": rows}), indent=2) + "\n")
    shared, renderer = rows["shared, closed"], rows["mujoco.Renderer, closed"]
    print(f"shared_rss_growth_mb: {shared['rss_growth_mb']:.1f}")
    print(f"renderer_rss_growth_mb: {renderer['rss_growth_mb']:.1f}")
    print(f"shared_make_ms: {shared['make_ms']:.1f}")
    print(f"renderer_make_ms: {renderer['make_ms']:.1f}")


if __name__ == "__main__":
    main()
