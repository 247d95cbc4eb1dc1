"""The controller GRU's training backends at the model's sizes: which is faster, and that
they agree.

For each hidden size (7: the paper's; 16; 32: the shipped policy's; 64) and each backend of
langpolicy.policy.gru ("kernel": the compiled recurrence; "torch": nn.GRU), times the
recurrence alone (forward + backward of a 350-step batch of 64) and the whole training
step of ours (forward + backward + Adam, the shipped recipe's sampled losses and the
losses at every step; benchmarks/train_speed.py's measure), each the median of --rounds
rounds that alternate between the backends. Also gives each backend's largest relative
error on the outputs and gradients against nn.GRU in double precision. Prints a table, writes
benchmarks/results/gru_backends.json, ends with `name: value` lines: the speed ratio
kernel / torch per hidden size and task, and the largest relative errors.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from langpolicy.policy import gru_native
from langpolicy.policy.augment import StateNoise
from langpolicy.policy.gru import GRU_BACKENDS, gru_sequence
from langpolicy.provenance import stamped
from langpolicy.reproduce.scale import SHIPPED_LOSS_STEPS, SHIPPED_RECIPE, SHIPPED_STATE_NOISE

sys.path.insert(0, str(Path(__file__).parent))
from train_speed import measure

HIDDEN = (7, 16, 32, 64)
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


def _grads(gru: nn.GRU, x: torch.Tensor, h0: torch.Tensor, backend: str) -> list[torch.Tensor]:
    out = gru_sequence(gru, x, h0, backend=backend)
    weight = torch.linspace(-1.0, 1.0, out.numel(), dtype=out.dtype).view_as(out)
    grads = torch.autograd.grad((out * weight).sum(), [x, h0, *gru.parameters()])
    return [out.detach(), *grads]


def relative_errors(hidden: int) -> dict[str, float]:
    """max |backend - exact| / max |exact| over the output and each gradient, with `exact`
    nn.GRU in double precision; and the same between the two backends."""
    torch.manual_seed(1)
    gru = nn.GRU(7, hidden, batch_first=True)
    x = torch.randn(8, STEPS, 7, requires_grad=True)
    h0 = torch.randn(1, 8, hidden, requires_grad=True)
    exact = nn.GRU(7, hidden, batch_first=True).double()
    exact.load_state_dict({k: v.double() for k, v in gru.state_dict().items()})
    xd, hd = (t.detach().double().requires_grad_() for t in (x, h0))
    want = _grads(exact, xd, hd, "torch")
    got = {b: _grads(gru, x, h0, b) for b in GRU_BACKENDS}

    def worst(a: list[torch.Tensor], b: list[torch.Tensor]) -> float:
        return max(
            float((p.double() - q.double()).abs().max() / q.double().abs().max())
            for p, q in zip(a, b, strict=True)
        )

    errors = {f"{b}_vs_double": worst(g, want) for b, g in got.items()}
    errors["kernel_vs_torch"] = worst(got["kernel"], got["torch"])
    return errors


TASKS = ("recurrence", "train, 16 loss steps", "train, every step")


def timed(task: str, hidden: int, backend: str, seconds: float) -> float:
    """Sequences/s of one round."""
    """Sequences/s of one of TASKS with the controller GRU at `hidden` units on `backend`.
    """
    if task == "recurrence":
        return recurrence(hidden, backend, seconds)
    config = dataclasses.replace(SHIPPED_RECIPE, controller_hidden=hidden)
    noise = StateNoise(*SHIPPED_STATE_NOISE)
    steps = SHIPPED_LOSS_STEPS if task == "train, 16 loss steps" else 0
    return measure(BATCH, STEPS, seconds, config, noise, steps, backend)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", default="benchmarks/results/gru_backends.json")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if gru_native.kernel() is None:
        raise SystemExit("no C compiler: only one backend to measure")
    rows = []
    print(f"{'hidden':>6} {'task':<22} {'kernel':>9} {'torch':>9} {'ratio':>6}  sequences/s")
    for hidden in HIDDEN:
        for task in TASKS:
            # the backends alternate, round by round, so that a loaded machine's drift falls
            # on both; each backend's median round counts
            runs: dict[str, list[float]] = {b: [] for b in GRU_BACKENDS}
            for _ in range(args.rounds):
                for b in GRU_BACKENDS:
                    runs[b].append(timed(task, hidden, b, args.seconds))
            speed = {b: float(np.median(v)) for b, v in runs.items()}
            ratio = speed["kernel"] / speed["torch"]
            rows.append({"hidden": hidden, "task": task, **speed, "ratio": ratio, "rounds": runs})
            print(
                f"{hidden:>6} {task:<22} {speed['kernel']:9.0f} {speed['torch']:9.0f} {ratio:6.2f}"
            )
    errors = {h: relative_errors(h) for h in HIDDEN}
    print(f"{'hidden':>6} relative error of output and gradients (350 steps)")
    for h, e in errors.items():
        print(f"{h:>6} " + "  ".join(f"{k} {v:.1e}" for k, v in e.items()))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    payload = {"threads": args.threads, "batch": BATCH, "steps": STEPS, "rows": rows}
    out.write_text(json.dumps(stamped({**payload, "relative_errors": errors}), indent=2))
    for r in rows:
        key = str(r["task"]).replace(", ", "_").replace(" ", "_")
        print(f"kernel_over_torch_h{r['hidden']}_{key}: {r['ratio']:.2f}")
    for key in ("kernel_vs_double", "torch_vs_double", "kernel_vs_torch"):
        print(f"{key}_largest_relative_error: {max(e[key] for e in errors.values()):.2e}")


if __name__ == "__main__":
    main()
