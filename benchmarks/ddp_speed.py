"""Data-parallel training throughput: 1 process x 1 thread against N DDP processes
(gloo) x 1 thread each, on the same global batch, in one run.

The shipped recipe ("loss-steps": the shipped model settings and state noise, losses at 16
random steps per sequence, the compiled GRU recurrence), 350-step sequences, MiniLM-sized
word vectors. Each configuration runs in fresh spawned processes: 2 warm-up steps, then
`--steps` timed steps of forward + backward (+ the gradient all-reduce) + Adam. Prints a
table, writes benchmarks/results/ddp_speed.json and ends with `name: value` lines, among
them `ddp_speedup` (N processes over 1).
"""

from __future__ import annotations

import argparse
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

    def step() -> None:
        b = dict(base)
        b[K.OBSERVED_STATES] = perturb_states(base[K.STATES], noise, gen)
        b[K.LOSS_STEPS] = sample_loss_steps(base[K.LENGTH], SHIPPED_LOSS_STEPS, gen)
        loss, _ = model(b) if ranks is None else D.sharded_loss(model, b, ranks)
        opt.zero_grad()
        loss.backward()
        opt.step()

    for _ in range(2):
        step()
    D.barrier()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    D.barrier()
    wall = time.perf_counter() - t0
    if rank == 0:
        Path(out).write_text(json.dumps({"wall_s": wall, "sequences_per_s": steps * batch / wall}))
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--procs", type=int, default=2)
    parser.add_argument("--out", default="benchmarks/results/ddp_speed.json")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    rows = {n: measure(n, args.batch, args.steps) for n in (1, args.procs)}
    print(f"{'processes':>9} {'threads':>7} {'batch':>5} {'steps':>5} {'wall s':>7} {'seq/s':>7}")
    for n, r in rows.items():
        print(
            f"{n:>9} {1:>7} {args.batch:>5} {args.steps:>5} {r['wall_s']:>7.1f} "
            f"{r['sequences_per_s']:>7.1f}"
        )
    speedup = rows[args.procs]["sequences_per_s"] / rows[1]["sequences_per_s"]
    summary = {
        "rows": {str(n): r for n, r in rows.items()},
        "batch": args.batch,
        "steps": args.steps,
        "ddp_speedup": speedup,
        "load_average_before": load,
        "cpu_count": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".tmp").write_text(json.dumps(summary, indent=2) + "\n")
    out.with_suffix(".tmp").replace(out)
    print(f"(load average {load:.1f} before the run, {os.cpu_count()} CPUs)")
    print(f"train_sequences_per_s_1x1: {rows[1]['sequences_per_s']:.1f}")
    print(f"train_sequences_per_s_ddp_{args.procs}x1: {rows[args.procs]['sequences_per_s']:.1f}")
    print(f"ddp_speedup: {speedup:.2f}")


if __name__ == "__main__":
    main()
