"""Two evaluation runs on the seeds both kept: pick, pour, seq (Wilson 95% CIs), time-outs.

    python benchmarks/compare_policies.py RUN_A RUN_B [--names ours example] \
        [--out benchmarks/results/compare_policies.json]

Each RUN is a `langpolicy evaluate --out` directory; its episodes.jsonl is summarized
(`evaluate.metrics.summarize`) on the seeds both runs hold, so a shorter run is compared
with the same scenes of a longer one. Prints a table, writes JSON, ends with `name: value`
lines.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from langpolicy.evaluate.metrics import summarize
from langpolicy.provenance import stamped

KEYS = ("pick", "pour", "seq")


def episodes(run: Path) -> dict[int, dict[str, Any]]:
    rows = [json.loads(x) for x in (run / "episodes.jsonl").read_text().splitlines() if x]
    return {int(r["seed"]): r for r in rows}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("runs", nargs=2, type=Path, metavar="RUN")
    p.add_argument("--names", nargs=2, default=["a", "b"], metavar="NAME")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/compare_policies.json"))
    args = p.parse_args()
    runs = [episodes(r) for r in args.runs]
    seeds = sorted(set(runs[0]) & set(runs[1]))
    if not seeds:
        raise SystemExit("the two runs share no seed")
    result: dict[str, Any] = {"seeds": {"n": len(seeds), "first": seeds[0], "last": seeds[-1]}}
    print(f"{len(seeds)} common seeds, {seeds[0]}..{seeds[-1]}")
    print(f"{'policy':<10}" + "".join(f"{k:>22}" for k in KEYS) + f"{'time-outs':>11}")
    for name, run, path in zip(args.names, runs, args.runs, strict=True):
        m = summarize([run[s] for s in seeds])
        result[name] = {"run": str(path), **{k: m[k] for k in KEYS}, "n_timeout": m["n_timeout"]}
        cells = "".join(
            f"{m[k]['rate']:>8.3f} [{m[k]['ci95'][0]:.2f}, {m[k]['ci95'][1]:.2f}]" for k in KEYS
        )
        print(f"{name:<10}{cells}{m['n_timeout']:>11}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(stamped(result), indent=2))
    for name in args.names:
        for k in KEYS:
            print(f"{name}_{k}: {result[name][k]['rate']:.3f}")


if __name__ == "__main__":
    main()
