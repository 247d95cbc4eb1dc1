"""Data-parallel training throughput: 1 process x 1 thread against N DDP processes
(gloo) x 1 thread each, on the same global batch, in one run.

The shipped recipe ("loss-steps": the shipped model settings and state noise, losses at 16
random steps per sequence, the compiled GRU recurrence), 350-step sequences, MiniLM-sized
word vectors. Each configuration runs in fresh spawned processes: 2 warm-up steps, then
`--steps` timed steps of forward + backward (+ the gradient all-reduce) + Adam. A third
row runs N independent single processes at once, each on the whole batch, without DDP:
their summed sequences/s is what the cores give to N trainings side by side, the ceiling
of any data-parallel scheme on this machine. Prints a table, writes
benchmarks/results/ddp_speed.json and ends with `name: value` lines, among them
`ddp_speedup` (N DDP processes over 1) and `independent_speedup` (N side by side over 1).
Each row also gives rank 0's milliseconds a step in making the batch, the forward (under
DDP with the loss denominators' all-reduces), the backward (with the gradient all-reduce)
and Adam: where DDP's time goes.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import socket
import tempfile
import time
from pathlib import Path

import torch
import torch.multiprocessing as mp

from langpolicy import distributed as D
from langpolicy.policy import batch as K
from langpolicy.policy.augment import StateNoise, perturb_states
from langpolicy.policy.language import WordTable
from langpolicy.policy.losses import sample_loss_steps
from langpolicy.policy.model import LanguagePolicy
from langpolicy.provenance import stamped
from langpolicy.reproduce.scale import SHIPPED_LOSS_STEPS, SHIPPED_RECIPE, SHIPPED_STATE_NOISE
from train_speed import WORD_DIM, synthetic_batch


def _rank(rank: int, world: int, port: int, batch: int, steps: int, out: str) -> None:
    torch.set_num_threads(1)
    os.environ.update(RANK=str(rank), WORLD_SIZE=str(world), MASTER_ADDR="127.0.0.1")
    os.environ["MASTER_PORT"] = str(port)
    ranks = D.from_env(torch.device("cpu"))
    torch.manual_seed(0)
    policy = LanguagePolicy(
        SHIPPED_RECIPE, WordTable("minilm", [f"w{i}" for i in range(200)], WORD_DIM)
    )
    model = policy if ranks is None else D.wrap(policy, torch.device("cpu"))
    opt = torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=1e-3)
    base, gen = synthetic_batch(batch, 350, 200), torch.Generator().manual_seed(0)
    noise = StateNoise(*SHIPPED_STATE_NOISE)

    phases = dict.fromkeys(("batch", "forward", "backward", "adam"), 0.0)

    def step() -> None:
        t = [time.perf_counter()]
        b = dict(base)
        b[K.OBSERVED_STATES] = perturb_states(base[K.STATES], noise, gen)
        b[K.LOSS_STEPS] = sample_loss_steps(base[K.LENGTH], SHIPPED_LOSS_STEPS, gen)
        t.append(time.perf_counter())
        loss, _ = model(b) if ranks is None else D.sharded_loss(model, b, ranks)
        t.append(time.perf_counter())
        opt.zero_grad()
        loss.backward()  # under DDP: with the gradient all-reduce
        t.append(time.perf_counter())
        opt.step()
        t.append(time.perf_counter())
        for k, (a, z) in zip(phases, itertools.pairwise(t), strict=True):
            phases[k] += z - a

    for _ in range(2):
        step()
    phases.update(dict.fromkeys(phases, 0.0))
    D.barrier()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    D.barrier()
    wall = time.perf_counter() - t0
    if rank == 0:
        rate = {
            "wall_s": wall,
            "sequences_per_s": steps * batch / wall,
            "ms_per_step": {k: 1000 * v / steps for k, v in phases.items()},
        }
        Path(out).write_text(json.dumps(stamped(rate)))
    D.shutdown()


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def measure(world: int, batch: int, steps: int) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "r.json")
        mp.spawn(_rank, args=(world, _port(), batch, steps, out), nprocs=world, join=True)
        return dict(json.loads(Path(out).read_text()))


def _solo(i: int, batch: int, steps: int, outs: list[str]) -> None:
    _rank(0, 1, _port(), batch, steps, outs[i])


def measure_independent(n: int, batch: int, steps: int) -> dict[str, float]:
    """n single processes at once, no DDP: their summed sequences/s and the slowest wall."""
    with tempfile.TemporaryDirectory() as tmp:
        outs = [str(Path(tmp) / f"r{i}.json") for i in range(n)]
        mp.spawn(_solo, args=(batch, steps, outs), nprocs=n, join=True)
        rates = [json.loads(Path(o).read_text()) for o in outs]
    return {
        "wall_s": max(r["wall_s"] for r in rates),
        "sequences_per_s": sum(r["sequences_per_s"] for r in rates),
        "per_process_sequences_per_s": [r["sequences_per_s"] for r in rates],
        "ms_per_step": rates[0]["ms_per_step"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--procs", type=int, default=2)
    parser.add_argument("--out", default="benchmarks/results/ddp_speed.json")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    rows = {str(n): measure(n, args.batch, args.steps) for n in (1, args.procs)}
    rows[f"{args.procs} independent"] = measure_independent(args.procs, args.batch, args.steps)
    print(
        f"{'processes':>15} {'threads':>7} {'batch':>5} {'steps':>5} {'wall s':>7} {'seq/s':>7}"
        "   ms a step (rank 0): batch / forward / backward / adam"
    )
    for n, r in rows.items():
        ms = r.get("ms_per_step", {})
        print(
            f"{n:>15} {1:>7} {args.batch:>5} {args.steps:>5} {r['wall_s']:>7.1f} "
            f"{r['sequences_per_s']:>7.1f}   " + " / ".join(f"{v:.1f}" for v in ms.values())
        )
    one = rows["1"]["sequences_per_s"]
    speedup = rows[str(args.procs)]["sequences_per_s"] / one
    independent = rows[f"{args.procs} independent"]["sequences_per_s"] / one
    summary = {
        "rows": rows,
        "batch": args.batch,
        "steps": args.steps,
        "ddp_speedup": speedup,
        "independent_speedup": independent,
        "load_average_before": load,
        "cpu_count": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".tmp").write_text(json.dumps(stamped(summary), indent=2) + "\n")
    out.with_suffix(".tmp").replace(out)
    print(f"(load average {load:.1f} before the run, {os.cpu_count()} CPUs)")
    print(f"train_sequences_per_s_1x1: {one:.1f}")
    ddp = rows[str(args.procs)]["sequences_per_s"]
    print(f"train_sequences_per_s_ddp_{args.procs}x1: {ddp:.1f}")
    print(f"ddp_speedup: {speedup:.2f}")
    print(f"independent_speedup: {independent:.2f}")


if __name__ == "__main__":
    main()
