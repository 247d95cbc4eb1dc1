"""Teacher-forced phase diagnostics of a policy on a dataset, per sub-task.

Runs the controller over each demonstration's recorded states and compares its phase phi_t
with the label t / (T - 1), and its delta_phi with 1 / (T - 1). Prints a table, writes JSON,
and ends with `phase_mse_<subtask>: X` and `delta_ratio_<subtask>: X` lines.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from langpolicy.data.dataset import DatasetConfig, DemonstrationDataset
from langpolicy.policy import batch as K
from langpolicy.policy.base import smooth_gripper
from langpolicy.policy.checkpoint import load_policy
from langpolicy.policy.model import LanguagePolicy
from langpolicy.provenance import stamped
from langpolicy.train import collate


def diagnose(policy: LanguagePolicy, data: str, subtask: str, n: int) -> dict[str, float]:
    ds = DemonstrationDataset(data, DatasetConfig(subtasks=(subtask,)))
    items = [ds[i] for i in range(min(n, len(ds)))]
    b = collate(items, policy.words)
    with torch.no_grad():
        words = policy.words(b[K.WORD_IDS])
        e, _, _ = policy.semantic(
            words, b[K.WORD_MASK], policy.encode_features(b[K.FEATURES]), b[K.CANDIDATE_MASK]
        )
        r = policy.normalizer(smooth_gripper(b[K.STATES], policy.config.gripper_smoothing))
        out = policy.controller(r, e)
        phi, delta = out.phi, out.delta  # (B, T), (B,)
    mse, ratio, end = [], [], []
    for i, length in enumerate(b[K.LENGTH].tolist()):
        label = np.arange(length) / (length - 1)
        p = phi[i, :length].numpy()
        mse.append(float(((p - label) ** 2).mean()))
        ratio.append(float(delta[i]) * (length - 1))
        end.append(float(p[-1]))
    return {
        "n": len(items),
        "phase_mse": float(np.mean(mse)),
        "delta_ratio": float(np.mean(ratio)),
        "phi_at_end": float(np.mean(end)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--model", required=True)
    parser.add_argument("--data", required=True, help="a dataset directory (e.g. validation)")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--out", default="benchmarks/results/phase_diagnostics.json")
    args = parser.parse_args()
    policy = load_policy(args.model)
    if not isinstance(policy, LanguagePolicy):
        raise SystemExit(
            f"{args.model} is a {policy.variant!r} policy; this needs ours' controller"
        )
    rows = {s: diagnose(policy, args.data, s, args.episodes) for s in ("pick", "pour")}
    print(f"{'sub-task':<8} {'n':>4} {'phase MSE':>10} {'delta (T-1)':>12} {'phi at end':>11}")
    for s, r in rows.items():
        print(
            f"{s:<8} {r['n']:>4} {r['phase_mse']:>10.4f} {r['delta_ratio']:>12.2f} "
            f"{r['phi_at_end']:>11.2f}"
        )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(stamped({"model": args.model, "data": args.data, "rows": rows}), indent=2)
    )
    for s, r in rows.items():
        print(f"phase_mse_{s}: {r['phase_mse']:.4f}")
        print(f"delta_ratio_{s}: {r['delta_ratio']:.2f}")


if __name__ == "__main__":
    main()
