"""How well each MiniLM word-vector layer groups the generator's synonyms.

For every synonym class group (pick vs pour verb, cup vs bowl noun, the colours, sizes and
shapes) each single-word *training* synonym is classed by the nearest (cosine) mean of its
group's classes, its own class's mean taken without it (leave one out): the choice of
encoder is made on this score, which uses no held-out word. The held-out words, classed by
the means of all training words, are printed beside it for the record.

Prints a small table, writes benchmarks/results/word_vectors.json, ends with
`word_loo_<encoder>: X` per encoder.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from langpolicy.lang.encoders import MINILM_LAYERS, minilm_word_vectors
from langpolicy.lang.vocabulary import (
    BOWL_NOUNS,
    COLOR_WORDS,
    CUP_NOUNS,
    PICK_VERBS,
    POUR_VERBS,
    SHAPE_WORDS,
    SIZE_WORDS,
    SynonymClass,
)
from langpolicy.provenance import stamped

GROUPS: dict[str, Mapping[str, SynonymClass]] = {
    "verb": {"pick": PICK_VERBS, "pour": POUR_VERBS},
    "noun": {"cup": CUP_NOUNS, "bowl": BOWL_NOUNS},
    "color": COLOR_WORDS,
    "size": SIZE_WORDS,
    "shape": SHAPE_WORDS,
}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def score(layer: int) -> dict[str, object]:
    """Leave-one-out accuracy over training synonyms, and the held-out words' classes."""
    loo_right = loo_n = 0
    heldout: dict[str, str] = {}
    for classes in GROUPS.values():
        names = list(classes)
        vecs = {n: _unit(minilm_word_vectors(_single(classes[n]), layer=layer)) for n in names}
        for n in names:
            for j in range(len(vecs[n])):
                means = {
                    m: (np.delete(vecs[m], j, axis=0) if m == n else vecs[m]).mean(axis=0)
                    for m in names
                }
                guess = max(names, key=lambda m: float(vecs[n][j] @ means[m]))
                loo_right += guess == n
                loo_n += 1
        means = {m: vecs[m].mean(axis=0) for m in names}
        for n in names:
            q = _unit(minilm_word_vectors([classes[n].heldout], layer=layer)[0])
            heldout[classes[n].heldout] = max(names, key=lambda m: float(q @ means[m]))
    own = {c.heldout: n for classes in GROUPS.values() for n, c in classes.items()}
    return {
        "layer": layer,
        "loo": loo_right / loo_n,
        "loo_n": loo_n,
        "heldout_right": sum(heldout[w] == own[w] for w in heldout),
        "heldout_n": len(heldout),
        "heldout_classed_as": heldout,
    }


def _single(cls: SynonymClass) -> list[str]:
    return [w for w in cls.words if " " not in w]  # the table holds words, not phrases


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "word_vectors.json"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    results = {name: score(layer) for name, layer in MINILM_LAYERS.items()}
    print(f"{'encoder':<12} {'layer':>5} {'LOO (training words)':>21} {'held-out right':>15}")
    for name, r in results.items():
        print(
            f"{name:<12} {r['layer']:>5} {r['loo']:>15.2f} (n {r['loo_n']}) "
            f"{r['heldout_right']:>9}/{r['heldout_n']}"
        )
    for name, r in results.items():
        classed = r["heldout_classed_as"]
        assert isinstance(classed, dict)
        print(f"  {name}: " + " ".join(f"{w}->{c}" for w, c in classed.items()))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(stamped(results), indent=2))
    for name, r in results.items():
        print(f"word_loo_{name}: {r['loo']:.2f}")


if __name__ == "__main__":
    main()
