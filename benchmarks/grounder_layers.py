"""Which MiniLM layers the slot parser should read, scored on words it never saw.

For each choice of layers (one layer, or a learned softmax mix of several), a slot parser
(`grounding.parser.SlotParser`, the shipped recipe: 24,000 references, 6 epochs, batch 64,
Adam 2e-3) is trained on the parser's training corpus (`lang.slots.sample_reference`) and
scored, slot by slot, on references made with
- `VALIDATION_WORDS` (for choosing: never in training, never held out), and
- the held-out words (reported, not for choosing).
"all" is the share of references with every slot right. Colour words unknown to the parser
are read by the colour survey at run time (`grounding.colors`), so the colour column here
shows the parser alone.

Prints a table, writes benchmarks/results/grounder_layers.json, ends with `name: value`
lines.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from langpolicy.grounding.parser import SlotParser
from langpolicy.lang.encoders import _minilm
from langpolicy.lang.slots import SLOT_VALUES, SLOTS, SUBTASKS, Reference, sample_reference

CHOICES: tuple[tuple[int, ...], ...] = ((1,), (2,), (3,), (6,), (1, 6), (1, 3, 6))
LAYERS = tuple(sorted({layer for c in CHOICES for layer in c}))


def references(n: int, seed: int, **split: bool) -> list[Reference]:
    rng = np.random.default_rng(seed)
    return [sample_reference(rng, SUBTASKS[i % 2], **split) for i in range(n)]  # type: ignore[arg-type]


def encode(refs: list[Reference], chunk: int = 256) -> tuple[dict[int, torch.Tensor], ...]:
    """Every layer in LAYERS at once: ({layer: (N, L, 384) float16}, mask (N, L), labels)."""
    tokenizer, model = _minilm()
    states: dict[int, list[torch.Tensor]] = {layer: [] for layer in LAYERS}
    masks = []
    for start in range(0, len(refs), chunk):
        texts = [r.text for r in refs[start : start + chunk]]
        enc = tokenizer(texts, return_tensors="pt", padding=True, truncation=True, max_length=64)
        with torch.no_grad():
            hidden = model(**enc, output_hidden_states=True).hidden_states
        mask = enc["attention_mask"].clone().bool()
        mask[:, 0] = False  # [CLS]
        mask[torch.arange(len(texts)), enc["attention_mask"].sum(1) - 1] = False  # [SEP]
        for layer in LAYERS:
            states[layer].append(hidden[layer].half())
        masks.append(mask)
    width = max(m.shape[1] for m in masks)

    def pad(t: torch.Tensor) -> torch.Tensor:
        extra = width - t.shape[1]
        return nn.functional.pad(t, (0, 0, 0, extra) if t.ndim == 3 else (0, extra))

    joined = {layer: torch.cat([pad(t) for t in ts]) for layer, ts in states.items()}
    labels = torch.tensor([[SLOT_VALUES[k].index(r.labels[k]) for k in SLOTS] for r in refs])
    return joined, torch.cat([pad(m) for m in masks]), labels  # type: ignore[return-value]


class LayerMix(nn.Module):
    """A slot parser over a softmax-weighted sum of MiniLM layers (one layer: that layer)."""

    def __init__(self, layers: tuple[int, ...]) -> None:
        super().__init__()
        self.layers = layers
        self.weights = nn.Parameter(torch.zeros(len(layers)))
        self.parser = SlotParser(64)

    def forward(
        self, states: dict[int, torch.Tensor], mask: torch.Tensor
    ) -> tuple[list[torch.Tensor], torch.Tensor]:
        w = torch.softmax(self.weights, 0)
        mixed = sum(w[i] * states[layer].float() for i, layer in enumerate(self.layers))
        return self.parser(mixed, mask)


def train(layers: tuple[int, ...], data: tuple, epochs: int, seed: int) -> LayerMix:
    states, mask, labels = data
    torch.manual_seed(seed)
    net = LayerMix(layers)
    opt = torch.optim.Adam(net.parameters(), lr=2e-3)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        net.train()
        order = torch.randperm(len(labels), generator=gen)
        for start in range(0, len(order), 64):
            idx = order[start : start + 64]
            logits, _ = net({k: v[idx] for k, v in states.items()}, mask[idx])
            loss = sum(
                nn.functional.cross_entropy(lg, labels[idx, k]) for k, lg in enumerate(logits)
            )
            opt.zero_grad()
            loss.backward()  # type: ignore[union-attr]
            opt.step()
    return net


def accuracy(net: LayerMix, data: tuple) -> dict[str, float]:
    states, mask, labels = data
    net.eval()
    rows = []
    with torch.no_grad():
        for start in range(0, len(labels), 512):
            sl = slice(start, start + 512)
            logits, _ = net({k: v[sl] for k, v in states.items()}, mask[sl])
            rows.append(
                torch.stack([lg.argmax(-1) == labels[sl, k] for k, lg in enumerate(logits)], 1)
            )
    right = torch.cat(rows)
    out = {k: round(float(right[:, j].float().mean()), 3) for j, k in enumerate(SLOTS)}
    out["all"] = round(float(right.all(1).float().mean()), 3)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sentences", type=int, default=24_000)
    parser.add_argument("--eval-sentences", type=int, default=3_000)
    parser.add_argument("--epochs", type=int, default=6)
    parser.add_argument("--out", default="benchmarks/results/grounder_layers.json")
    args = parser.parse_args()
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    train_data = encode(references(args.sentences, 0))
    val = encode(references(args.eval_sentences, 1234, validation=True))
    held = encode(references(args.eval_sentences, 4321, heldout=True))
    results = {}
    for layers in CHOICES:
        net = train(layers, train_data, args.epochs, seed=0)
        results[",".join(map(str, layers))] = {
            "validation_words": accuracy(net, val),
            "heldout_words": accuracy(net, held),
            "mix": [round(float(w), 3) for w in torch.softmax(net.weights.detach(), 0)],
        }
    print(f"{'layers':<8} {'split':<11} " + " ".join(f"{k:>8}" for k in (*SLOTS, "all")))
    for name, r in results.items():
        for split in ("validation_words", "heldout_words"):
            row = " ".join(f"{r[split][k]:>8.3f}" for k in (*SLOTS, "all"))
            print(f"{name:<8} {split.split('_')[0]:<11} {row}")
    record = {"config": vars(args), "results": results, "seconds": round(time.perf_counter() - t0)}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=1))
    best = max(results, key=lambda k: results[k]["validation_words"]["all"])
    print(f"best_on_validation_words: {best}")
    for name, r in results.items():
        print(f"validation_all_layers_{name.replace(',', '_')}: {r['validation_words']['all']}")


if __name__ == "__main__":
    main()
