"""Training, acting and detection speed on one device (benchmarks/gpu_check.sh runs it on cuda).

- training: the Trainer (`policy train`'s loop) for `--steps` steps of the shipped recipe
  (loss-steps, state noise, 350-step sequences, batch 64) on synthetic samples, on the
  device (on CUDA the GRU is cuDNN's); sequences/s from the run's own wall clock;
- acting: LanguagePolicy.act per control step (after reset), ms;
- detection: the detector network on one 569x320 camera image (Detector.detect), ms.

Prints a table, writes benchmarks/results/device_speed_<device>.json and ends with
`train_sequences_per_s_<device>`, `act_ms_<device>` and `detector_ms_<device>`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from langpolicy.device import resolve_device
from langpolicy.perception.detector import Detector
from langpolicy.perception.network import DetectorNet, NetworkConfig
from langpolicy.reproduce.scale import SHIPPED_LOSS_STEPS, SHIPPED_RECIPE, SHIPPED_STATE_NOISE
from langpolicy.train import TrainConfig, Trainer

STEPS_T = 350


def synthetic_samples(n: int, seed: int = 0) -> list[dict[str, Any]]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        phase = np.linspace(0, 1, STEPS_T)[:, None]
        states = np.sin(phase * (1 + rng.random(7))).astype(np.float32)
        out.append(
            {
                "states": states,
                "commands": states,
                "sentence": f"pick up the cup {i % 5}",
                "F": rng.random((6, 5)).astype(np.float32),
                "candidate_mask": np.ones(6, bool),
                "attention_label": i % 6,
            }
        )
    return out


def train_speed(device: str, steps: int, batch: int, out: Path, threads: int) -> float:
    policy = dataclasses.replace(SHIPPED_RECIPE, encoder="trainable")
    cfg = TrainConfig(
        steps=steps,
        batch_size=batch,
        eval_every=steps,
        checkpoint_every=steps,
        log_every=max(1, steps // 10),
        loss_steps=SHIPPED_LOSS_STEPS,
        state_noise=SHIPPED_STATE_NOISE[0],
        state_noise_walk=SHIPPED_STATE_NOISE[1],
        policy=policy,
        threads=threads,
    )
    trainer = Trainer(
        cfg,
        synthetic_samples(4 * batch),
        None,
        out,
        log=lambda _: None,
        progress=False,
        device=device,
    )
    trainer.run()
    return steps * batch / trainer.history[-1]["wall_s"]


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def act_ms(trainer_out: Path, device: torch.device, steps: int = 200) -> float:
    from langpolicy.device import policy_on
    from langpolicy.policy.checkpoint import load_policy

    policy = policy_on(load_policy(trainer_out / "last.safetensors"), device.type)
    sample = synthetic_samples(1)[0]
    policy.reset(sample["F"], sample["candidate_mask"], sample["sentence"], sample["states"][0])
    for t in range(10):  # warm-up
        policy.act(sample["states"][t])
    _sync(device)
    t0 = time.perf_counter()
    for t in range(steps):
        policy.act(sample["states"][t % STEPS_T])
    _sync(device)
    return 1000 * (time.perf_counter() - t0) / steps


def detector_ms(device: torch.device, runs: int = 30) -> float:
    torch.manual_seed(0)
    detector = Detector(DetectorNet(NetworkConfig()).to(device).eval())
    image = np.random.default_rng(0).integers(0, 255, (320, 569, 3), dtype=np.uint8)
    for _ in range(3):
        detector.detect(image)
    _sync(device)
    t0 = time.perf_counter()
    for _ in range(runs):
        detector.detect(image)  # its result is read back to the CPU: synchronised
    return 1000 * (time.perf_counter() - t0) / runs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--device", default="cuda", choices=("cpu", "cuda", "auto"))
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--threads", type=int, default=2, help="CPU threads")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    device = resolve_device(args.device)
    with tempfile.TemporaryDirectory(prefix="langpolicy-device-") as tmp:
        sps = train_speed(args.device, args.steps, args.batch, Path(tmp), args.threads)
        act = act_ms(Path(tmp), device)
    det = detector_ms(device)
    name = device.type
    gpu = torch.cuda.get_device_name(0) if device.type == "cuda" else None
    row = {
        "device": name,
        "gpu": gpu,
        "steps": args.steps,
        "batch": args.batch,
        f"train_sequences_per_s_{name}": sps,
        f"act_ms_{name}": act,
        f"detector_ms_{name}": det,
        "torch": torch.__version__,
        "cpu_count": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
    }
    print(
        f"{'device':>6} {'steps':>5} {'batch':>5} {'train seq/s':>11} {'act ms':>7} {'det ms':>7}"
    )
    print(f"{name:>6} {args.steps:>5} {args.batch:>5} {sps:>11.1f} {act:>7.2f} {det:>7.2f}")
    out = Path(args.out or f"benchmarks/results/device_speed_{name}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".tmp").write_text(json.dumps(row, indent=2) + "\n")
    out.with_suffix(".tmp").replace(out)
    print(f"train_sequences_per_s_{name}: {sps:.1f}")
    print(f"act_ms_{name}: {act:.3f}")
    print(f"detector_ms_{name}: {det:.2f}")


if __name__ == "__main__":
    main()
