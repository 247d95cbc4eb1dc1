"""Trajectory-only against ours, read off the run-time path on validation demonstrations.

Table 2's "Trj only" row (ours with L_t alone) gets seq 0.00 where the paper's got 0.28. Our
runner ends a sub-task when the run-time phase reaches 0.95; with L_phi and L_delta off,
nothing ties phi to the progress through the demonstration (L_t reaches phi and delta only
through the primitive's next target). This trains both on the same data, seed and steps and
feeds each the validation demonstrations' own states (GT feeding, no simulator), recording
for every sub-task: whether the attention's top candidate is the target, delta_phi x (T - 1)
(the pace: 1 at the demonstration's), and the step at which the run-time phase (with the
monotone floor, and again with floor 0) first reaches 0.95, as a share of the
demonstration's length (1.0: on time; "never": the sub-task would run to its step limit).

    python benchmarks/trj_only_phase.py --data TRAIN VAL --out DIR [--episodes 200]
        [--steps 2000] [--seed 0] [--json out.json]

Training is resumable per variant (DIR/<variant>/). Prints a table and ends with
`name: value` lines.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from langpolicy.provenance import stamped
from langpolicy.reproduce.scale import SHIPPED_RECIPE
from small_training import training_parser

VARIANTS = ("loss-trajectory-only", "ours")
STOP = 0.95
"""The runner's stop rule (a sub-task ends at phi >= 0.95)."""


def train(variant: str, out: Path, samples: list[Any], val: list[Any], steps: int,
          seed: int) -> Path:  # fmt: skip
    from langpolicy.reproduce.runs import TrainSpec
    from langpolicy.train import Trainer

    run = out / variant
    if not (run / "done").is_file():
        spec = TrainSpec(replace(SHIPPED_RECIPE, variant=variant), steps)
        cfg = replace(spec.train_config(), seed=seed, eval_every=250, checkpoint_every=250)
        trainer = Trainer(cfg, samples, val, run, log=print, progress=False)
        if (run / "last.safetensors").is_file() and (run / "state.pt").is_file():
            trainer.resume()
        trainer.run()
        if not (run / "best.safetensors").is_file():
            trainer.save("best")
        (run / "done").write_text(str(trainer.step))
    return run / "best.safetensors"


def read_off(model: Path, val: list[Any], floor: float | None = None) -> dict[str, Any]:
    """Per sub-task, fed the demonstrations' states: attention accuracy, delta_phi x (T - 1)
    (1: the demonstration's pace) and where the phase reaches STOP; `floor` replaces the
    saved PolicyConfig.phase_floor (None: keep it)."""
    from langpolicy.policy.checkpoint import load_policy

    policy = load_policy(model)
    if floor is not None:
        policy.config = replace(policy.config, phase_floor=floor)
    out: dict[str, dict[str, list[float]]] = {}
    for s in val:
        states = np.asarray(s["states"], dtype=np.float64)
        attention = policy.reset(np.asarray(s["F"]), np.asarray(s["candidate_mask"]),
                                 s["sentence"], states[0])  # fmt: skip
        with torch.no_grad():
            pace = float(policy.controller.delta_phi(policy._e)) * (len(states) - 1)
        stop = None
        for t, state in enumerate(states):
            if policy.act(state).phi >= STOP:
                stop = t
                break
        rec = out.setdefault(s["subtask"], {"hit": [], "stop": [], "pace": []})
        rec["pace"].append(pace)
        rec["hit"].append(float(int(np.argmax(attention)) == int(s["attention_label"])))
        rec["stop"].append(float("inf") if stop is None else stop / (len(states) - 1))
    summary: dict[str, Any] = {}
    for sub, rec in out.items():
        stops = np.asarray(rec["stop"])
        finite = stops[np.isfinite(stops)]
        summary[sub] = {
            "n": len(stops),
            "attention_accuracy": float(np.mean(rec["hit"])),
            "pace_median": float(np.median(rec["pace"])),
            "stop_median": float(np.median(stops)) if len(finite) else None,
            "stop_early": float(np.mean(stops < 0.8)),
            "stop_never": float(np.mean(~np.isfinite(stops))),
        }
    return summary


def main() -> None:
    from langpolicy.reproduce.runs import first_episodes
    from langpolicy.train import load_samples

    ap = training_parser(__doc__)
    args = ap.parse_args()
    torch.set_num_threads(1)
    samples = first_episodes(load_samples([args.data[0]], "train"), args.episodes)
    val = load_samples([args.data[1]], "validation")
    found: dict[str, Any] = {}
    for v in VARIANTS:
        model = train(v, Path(args.out), samples, val, args.steps, args.seed)
        for floor in (None, 0.0):
            found[v if floor is None else f"{v}, floor 0"] = read_off(model, val, floor)
    print(f"{'variant':30} {'sub':5} {'n':>4} {'att acc':>7} {'pace':>5} {'stop med':>8} "
          f"{'<0.8T':>6} {'never':>6}")  # fmt: skip
    for v, subs in found.items():
        for sub, r in subs.items():
            med = "–" if r["stop_median"] is None else f"{r['stop_median']:.2f}"
            print(f"{v:30} {sub:5} {r['n']:4d} {r['attention_accuracy']:7.2f} "
                  f"{r['pace_median']:5.2f} {med:>8} {r['stop_early']:6.2f} "
                  f"{r['stop_never']:6.2f}")  # fmt: skip
    if args.json:
        Path(args.json).write_text(
            json.dumps(stamped({"args": vars(args), "found": found}), indent=2)
        )
    for v, subs in found.items():
        for sub, r in subs.items():
            print(f"{v}_{sub}_pace: {r['pace_median']:.2f}")
            print(f"{v}_{sub}_stop_never: {r['stop_never']:.2f}")


if __name__ == "__main__":
    main()
