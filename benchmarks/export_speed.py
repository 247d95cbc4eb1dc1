"""Size and time of `langpolicy dataset export --format lerobot` on a dataset directory.

Exports DIR to OUT (replacing it), timing the wall clock and the CPU of this process and
its ffmpeg children; the size of each part of the export; the CPU model and the load
average (a shared machine makes the wall clock long: the CPU time moves less).

Prints a table, writes JSON (default benchmarks/results/export_speed.json), ends with
`name: value` lines.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time
from pathlib import Path

from langpolicy.data.export.lerobot import export_lerobot
from langpolicy.provenance import cpu_model, stamped


def cpu_seconds() -> float:
    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        usage = resource.getrusage(who)
        total += usage.ru_utime + usage.ru_stime
    return total


def folder_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("dir", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--json", type=Path, default=Path("benchmarks/results/export_speed.json"))
    args = parser.parse_args()
    load_before = os.getloadavg()
    cpu0, t0 = cpu_seconds(), time.perf_counter()
    result = export_lerobot(args.dir, args.out, overwrite=True, progress=False)
    wall, cpu = time.perf_counter() - t0, cpu_seconds() - cpu0
    parts = {name: folder_bytes(args.out / name) for name in ("data", "videos", "meta")}
    row = {
        "source": str(args.dir),
        "episodes": result.episodes,
        "frames": result.frames,
        "tasks": result.tasks,
        "camera": result.video_key,
        "bytes": result.bytes,
        "bytes_by_part": parts,
        "source_bytes": folder_bytes(args.dir),
        "wall_s": wall,
        "cpu_s": cpu,
        "cpu_model": cpu_model(),
        "cpu_count": os.cpu_count(),
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
    }
    print(f"{'episodes':>9} {'frames':>8} {'MB':>7} {'data MB':>8} {'video MB':>9} "
          f"{'wall s':>8} {'CPU s':>7}")  # fmt: skip
    mb = {k: v / 1e6 for k, v in parts.items()}
    print(f"{result.episodes:>9} {result.frames:>8} {result.bytes / 1e6:>7.1f} "
          f"{mb['data']:>8.1f} {mb['videos']:>9.1f} {wall:>8.1f} {cpu:>7.1f}")  # fmt: skip
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(stamped(row), indent=2) + "\n")
    print(f"cpu: {row['cpu_model']} ({row['cpu_count']} cores), load {load_before[0]:.1f}")
    print(f"export_episodes: {result.episodes}")
    print(f"export_mb: {result.bytes / 1e6:.1f}")
    print(f"export_wall_s: {wall:.1f}")
    print(f"export_cpu_s: {cpu:.1f}")
    print(f"export_cpu_ms_per_frame: {1e3 * cpu / max(1, result.frames):.2f}")


if __name__ == "__main__":
    main()
