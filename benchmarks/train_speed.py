"""Training throughput of the full policy: sequences/s for forward + backward + Adam.

350-step sequences (the reference's cap), MiniLM-sized word vectors (384-d), 6 candidates,
three recipes: "loss-steps" (the shipped model settings and state noise, heads and losses at
16 random steps per sequence: what `langpolicy reproduce` trains every row with),
"all-steps" (the same with the losses at every step, as the shipped policy was trained) and
"paper" (the paper's sizes); each with the compiled GRU recurrence and, for comparison, with
nn.GRU. Prints a table, writes benchmarks/results/train_speed.json, ends with
`train_sequences_per_s: X` (the loss-steps recipe at the shipped policy's batch size, with
the compiled recurrence where this machine has a C compiler) and
`train_sequences_per_s_all_steps: X`.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import torch

from langpolicy.policy import batch as K
from langpolicy.policy import gru_native
from langpolicy.policy.augment import StateNoise, perturb_states
from langpolicy.policy.gru import BACKEND_ENV
from langpolicy.policy.language import WordTable
from langpolicy.policy.losses import sample_loss_steps
from langpolicy.policy.model import LanguagePolicy, PolicyConfig
from langpolicy.provenance import stamped
from langpolicy.reproduce.scale import SHIPPED_LOSS_STEPS, SHIPPED_RECIPE, SHIPPED_STATE_NOISE
from langpolicy.train import TrainConfig

WORD_DIM = 384


def synthetic_batch(b: int, t: int, vocab: int) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    lengths = torch.full((b,), t)
    return {
        K.WORD_IDS: torch.randint(1, vocab + 1, (b, 15), generator=g),
        K.WORD_MASK: torch.ones(b, 15, dtype=torch.bool),
        K.FEATURES: torch.rand(b, 6, 5, generator=g),
        K.CANDIDATE_MASK: torch.ones(b, 6, dtype=torch.bool),
        K.ATTENTION_LABEL: torch.randint(0, 6, (b,), generator=g),
        K.STATES: torch.rand(b, t, 7, generator=g),
        K.COMMANDS: torch.rand(b, t, 7, generator=g),
        K.MASK: torch.ones(b, t, dtype=torch.bool),
        K.LENGTH: lengths,
    }


def measure(
    b: int,
    t: int,
    seconds: float,
    config: PolicyConfig,
    noise: StateNoise,
    loss_steps: int,
    backend: str,
) -> float:
    """Sequences/s of forward + backward + Adam with the controller GRU on `backend`."""
    os.environ[BACKEND_ENV] = backend  # what gru_sequence reads (policy.gru)
    torch.manual_seed(0)
    words = WordTable("minilm", [f"w{i}" for i in range(200)], WORD_DIM)
    policy = LanguagePolicy(config, words)
    opt = torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=1e-3)
    batch = synthetic_batch(b, t, 200)
    gen = torch.Generator().manual_seed(0)

    def step_batch() -> dict[str, torch.Tensor]:
        out = dict(batch)
        if noise.active:
            out[K.OBSERVED_STATES] = perturb_states(batch[K.STATES], noise, gen)
        if loss_steps:
            out[K.LOSS_STEPS] = sample_loss_steps(batch[K.LENGTH], loss_steps, gen)
        return out

    for _ in range(2):  # warm-up
        loss, _ = policy(step_batch())
        opt.zero_grad()
        loss.backward()
        opt.step()
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        loss, _ = policy(step_batch())
        opt.zero_grad()
        loss.backward()
        opt.step()
        n += 1
    return n * b / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", default="benchmarks/results/train_speed.json")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    used = TrainConfig().batch_size  # the shipped policy trained at the default, 64
    shipped = StateNoise(*SHIPPED_STATE_NOISE)
    kernel = gru_native.kernel() is not None
    recipes = {
        "loss-steps": (SHIPPED_RECIPE, shipped, SHIPPED_LOSS_STEPS),
        "all-steps": (SHIPPED_RECIPE, shipped, 0),
        "paper": (PolicyConfig(), StateNoise(), 0),
    }
    rows = []
    print(f"{'recipe':<10} {'loss steps':>10} {'GRU':>9} {'batch':>5}  sequences/s (350 steps)")
    for name, (config, noise, loss_steps) in recipes.items():
        for native in (True, False) if kernel else (False,):
            for b in sorted({32, 64, 128, used}):
                backend = "kernel" if native else "torch"
                sps = measure(b, 350, args.seconds, config, noise, loss_steps, backend)
                gru = "compiled" if native else "nn.GRU"
                rows.append(
                    {
                        "recipe": name,
                        "loss_steps": loss_steps,
                        "gru": gru,
                        "batch": b,
                        "steps": 350,
                        "sequences_per_s": sps,
                    }
                )
                print(f"{name:<10} {loss_steps or 'all':>10} {gru:>9} {b:>5}  {sps:8.0f}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            stamped({"threads": args.threads, "rows": rows, "batch_used": used, "kernel": kernel}),
            indent=2,
        )
    )

    def headline(recipe: str) -> float:
        return float(
            next(
                r["sequences_per_s"]
                for r in rows
                if r["batch"] == used
                and r["recipe"] == recipe
                and (r["gru"] == "compiled") == kernel
            )
        )

    print(f"train_sequences_per_s: {headline('loss-steps'):.0f}")
    print(f"train_sequences_per_s_all_steps: {headline('all-steps'):.0f}")


if __name__ == "__main__":
    main()
