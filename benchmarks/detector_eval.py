"""Detection rate of a detector on held-out test scenes, under three lights, and its latency.

Renders scenes from test seeds (never used for training images) under the default lights
(what `evaluate` uses), lights drawn from the training range, and the held-out range; each
scene gives its start view and, for half of them, the views of an expert pick (mid-pick,
pour-start or a perturbed miss). An image counts as detected when every visible object is
found with the right class at IoU >= 0.5 and nothing else is reported.

Prints a table, writes benchmarks/results/detector_eval.json, ends with
`detection_rate: X`, `detection_rate_illumination: X`, `detect_ms: X`.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch
from tqdm import tqdm

from langpolicy.perception.detector import load_detector
from langpolicy.perception.images import FRAME_KINDS, scene_views
from langpolicy.perception.scoring import ImageScore, score_image, summarize_scores
from langpolicy.provenance import stamped
from langpolicy.sim.env import EnvConfig, TabletopEnv
from langpolicy.sim.seeds import stream

CONDITIONS = {
    "default": EnvConfig(),
    "train_range": EnvConfig(lighting="train", appearance=True),
    "heldout": EnvConfig(lighting="heldout"),
}
STREAM_BENCH = 12


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--model", default=None, help="detector (default: the shipped one)")
    parser.add_argument("--scenes", type=int, default=200, help="scenes per condition")
    parser.add_argument("--seed", type=int, default=1_000_000)
    parser.add_argument("--expert-fraction", type=float, default=0.5)
    parser.add_argument("--out", default="benchmarks/results/detector_eval.json")
    args = parser.parse_args()
    torch.set_num_threads(1)
    detector = load_detector(args.model)
    result: dict[str, object] = {"model": str(args.model or "shipped"), "scenes": args.scenes}
    times: list[float] = []
    failures: list[dict[str, object]] = []
    for name, env_cfg in CONDITIONS.items():
        env = TabletopEnv(env_cfg, render_mode=None)
        scores: list[ImageScore] = []
        by_kind: dict[str, list[ImageScore]] = {}
        for seed in tqdm(range(args.seed, args.seed + args.scenes), desc=name, unit="scene"):
            for view in scene_views(seed, env, stream(seed, STREAM_BENCH), args.expert_fraction):
                t = time.perf_counter()
                dets = detector.detect(view.image)
                times.append(time.perf_counter() - t)
                s = score_image(dets, view.boxes, view.classes)
                scores.append(s)
                by_kind.setdefault(FRAME_KINDS[view.kind], []).append(s)
                if not s.correct and len(failures) < 30:
                    failures.append(
                        {
                            "condition": name,
                            "seed": seed,
                            "kind": FRAME_KINDS[view.kind],
                            "objects": view.ids,
                            "detections": [d.to_json() for d in dets],
                        }
                    )
        env.close()
        result[name] = {
            **summarize_scores(scores).to_dict(),
            "by_kind": {k: summarize_scores(v).to_dict() for k, v in by_kind.items()},
        }
    ms = np.array(times) * 1000
    result["detect_ms_mean"] = float(ms.mean())
    result["detect_ms_p99"] = float(np.percentile(ms, 99))
    result["failures"] = failures
    print(f"{'condition':<13}{'images':>7}{'rate':>8}{'precision':>11}{'recall':>8}")
    for name in CONDITIONS:
        r = result[name]
        assert isinstance(r, dict)
        print(
            f"{name:<13}{r['n_images']:>7}{r['detection_rate']:>8.3f}"
            f"{r['precision']:>11.4f}{r['recall']:>8.4f}"
        )
        for kind, k in r["by_kind"].items():
            print(f"  {kind:<11}{k['n_images']:>7}{k['detection_rate']:>8.3f}")
    print(f"detect ms: mean {ms.mean():.2f}, p99 {np.percentile(ms, 99):.2f} (one thread)")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(stamped(result), indent=2))
    train_range = result["train_range"]
    heldout = result["heldout"]
    assert isinstance(train_range, dict) and isinstance(heldout, dict)
    print(f"detection_rate: {train_range['detection_rate']:.4f}")
    print(f"detection_rate_illumination: {heldout['detection_rate']:.4f}")
    print(f"detect_ms: {ms.mean():.2f}")


if __name__ == "__main__":
    main()
