"""Training throughput of the full policy: sequences/s for forward + backward + Adam.

350-step sequences (the reference's cap), MiniLM-sized word vectors (384-d), 6 candidates,
the shipped recipe (its model settings and state noise) and, for reference, the paper's
sizes. Prints a table, writes benchmarks/results/train_speed.json, ends with
`train_sequences_per_s: X` (the shipped recipe at the batch size that trained it).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from langpolicy.policy import batch as K
from langpolicy.policy.augment import StateNoise, perturb_states
from langpolicy.policy.language import WordTable
from langpolicy.policy.model import LanguagePolicy, PolicyConfig
from langpolicy.reproduce.scale import SHIPPED_RECIPE, SHIPPED_STATE_NOISE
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


def measure(b: int, t: int, seconds: float, config: PolicyConfig, noise: StateNoise) -> float:
    torch.manual_seed(0)
    words = WordTable("minilm", [f"w{i}" for i in range(200)], WORD_DIM)
    policy = LanguagePolicy(config, words)
    opt = torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=1e-3)
    batch = synthetic_batch(b, t, 200)
    gen = torch.Generator().manual_seed(0)

    def step_batch() -> dict[str, torch.Tensor]:
        if not noise.active:
            return batch
        return {**batch, K.OBSERVED_STATES: perturb_states(batch[K.STATES], noise, gen)}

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
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", default="benchmarks/results/train_speed.json")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    used = TrainConfig().batch_size  # the shipped policy trained at the default, 64
    shipped = StateNoise(*SHIPPED_STATE_NOISE)
    recipes = {"shipped": (SHIPPED_RECIPE, shipped), "paper": (PolicyConfig(), StateNoise())}
    rows = []
    for name, (config, noise) in recipes.items():
        for b in sorted({16, 32, 64, used}):
            sps = measure(b, 350, args.seconds, config, noise)
            rows.append({"recipe": name, "batch": b, "steps": 350, "sequences_per_s": sps})
            print(f"{name:<8} batch {b:>3} x 350 steps: {sps:8.0f} sequences/s")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps({"threads": args.threads, "rows": rows, "batch_used": used}, indent=2)
    )
    best = next(r for r in rows if r["batch"] == used and r["recipe"] == "shipped")
    print(f"train_sequences_per_s: {best['sequences_per_s']:.0f}")


if __name__ == "__main__":
    main()
