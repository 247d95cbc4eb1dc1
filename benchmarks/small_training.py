"""The arguments the training experiments share (trj_only_phase.py, ff_step_feed.py): the
tables' data, an output folder, how many episodes and steps, and the training seed."""

from __future__ import annotations

import argparse


def training_parser(doc: str | None) -> argparse.ArgumentParser:
    """A parser with --data TRAIN VAL, --out, --episodes, --steps, --seed and --json."""
    ap = argparse.ArgumentParser(description=(doc or "").split("\n")[0])
    ap.add_argument("--data", nargs=2, required=True, metavar=("TRAIN", "VAL"))
    ap.add_argument("--out", required=True)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    return ap
