"""The controller GRU's training backends at the model's sizes: which is faster, and that
they agree.

For each hidden size (7: the paper's; 16; 32: the shipped policy's) and each backend of
langpolicy.policy.gru ("kernel": the compiled recurrence; "torch": nn.GRU), times the
recurrence alone (forward + backward of a 350-step batch of 64) and the whole training
step of ours (forward + backward + Adam, the shipped recipe's sampled losses and the
losses at every step; benchmarks/train_speed.py's measure). Also gives the largest
difference between the backends' outputs and gradients. Prints a table, writes
benchmarks/results/gru_backends.json, ends with `name: value` lines: the speed ratio
kernel / torch per hidden size and task, and the largest difference.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import torch
from torch import nn

from langpolicy.policy import gru_native
from langpolicy.policy.augment import StateNoise
from langpolicy.policy.gru import GRU_BACKENDS, gru_sequence
from langpolicy.provenance import stamped
from langpolicy.reproduce.scale import SHIPPED_LOSS_STEPS, SHIPPED_RECIPE, SHIPPED_STATE_NOISE

sys.path.insert(0, str(Path(__file__).parent))
from train_speed import measure

HIDDEN = (7, 16, 32)
BATCH, STEPS = 64, 350


def recurrence(hidden: int, backend: str, seconds: float) -> float:
    """Sequences/s of the recurrence's forward + backward alone."""
    torch.manual_seed(0)
    gru = nn.GRU(7, hidden, batch_first=True)
    x = torch.randn(BATCH, STEPS, 7, requires_grad=True)
    h0 = torch.zeros(1, BATCH, hidden, requires_grad=True)
    n, start = -2, 0.0
    while n < 0 or time.perf_counter() - start < seconds:
        gru_sequence(gru, x, h0, backend=backend).square().sum().backward()
        n += 1
        if n == 0:  # after two warm-up rounds
            start = time.perf_counter()
    return n * BATCH / (time.perf_counter() - start)


def largest_difference(hidden: int) -> float:
    """max |kernel - torch| over the outputs and every gradient."""
    torch.manual_seed(1)
    gru = nn.GRU(7, hidden, batch_first=True)
    x = torch.randn(8, STEPS, 7, requires_grad=True)
    h0 = torch.randn(1, 8, hidden, requires_grad=True)
    got = []
    for backend in GRU_BACKENDS:
        out = gru_sequence(gru, x, h0, backend=backend)
        weight = torch.linspace(-1.0, 1.0, out.numel()).view_as(out)
        grads = torch.autograd.grad((out * weight).sum(), [x, h0, *gru.parameters()])
        got.append([out.detach(), *grads])
    return max(float((a - b).abs().max()) for a, b in zip(*got, strict=True))


TASKS = ("recurrence", "train, 16 loss steps", "train, every step")


def timed(task: str, hidden: int, backend: str, seconds: float) -> float:
    """Sequences/s of one of TASKS with the controller GRU at `hidden` units on `backend`."""
    if task == "recurrence":
        return recurrence(hidden, backend, seconds)
    config = dataclasses.replace(SHIPPED_RECIPE, controller_hidden=hidden)
    noise = StateNoise(*SHIPPED_STATE_NOISE)
    steps = SHIPPED_LOSS_STEPS if task == "train, 16 loss steps" else 0
    return measure(BATCH, STEPS, seconds, config, noise, steps, backend)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", default="benchmarks/results/gru_backends.json")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if gru_native.kernel() is None:
        raise SystemExit("no C compiler: only one backend to measure")
    rows = []
    print(f"{'hidden':>6} {'task':<22} {'kernel':>9} {'torch':>9} {'ratio':>6}  sequences/s")
    for hidden in HIDDEN:
        for task in TASKS:
            speed = {b: timed(task, hidden, b, args.seconds) for b in GRU_BACKENDS}
            ratio = speed["kernel"] / speed["torch"]
            rows.append({"hidden": hidden, "task": task, **speed, "ratio": ratio})
            print(
                f"{hidden:>6} {task:<22} {speed['kernel']:9.0f} {speed['torch']:9.0f} {ratio:6.2f}"
            )
    diff = max(largest_difference(h) for h in HIDDEN)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    payload = {"threads": args.threads, "batch": BATCH, "steps": STEPS, "rows": rows}
    out.write_text(json.dumps(stamped({**payload, "largest_difference": diff}), indent=2))
    for r in rows:
        key = str(r["task"]).replace(", ", "_").replace(" ", "_")
        print(f"kernel_over_torch_h{r['hidden']}_{key}: {r['ratio']:.2f}")
    print(f"backends_largest_difference: {diff:.2e}")


if __name__ == "__main__":
    main()
