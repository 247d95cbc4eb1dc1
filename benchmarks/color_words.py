"""What MiniLM knows about colour words, against the colour survey the grounder falls back on.

For each colour word of the generator (training and held-out synonyms of the five tabletop
colours), the nearest colour by
- MiniLM: cosine between the sentence embeddings (mean over tokens, all-MiniLM-L6-v2) of
  "the <word> bowl" and "the <colour> bowl", over the five tabletop colours and six basic
  colours no object has (black, white, grey, brown, orange, purple);
- the survey: `grounding.colors.tabletop_color` (xkcd / CSS sRGB, CIE76 in CIELAB).

Prints a table, writes benchmarks/results/color_words.json, ends with `name: value` lines.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from langpolicy.grounding.colors import tabletop_color
from langpolicy.lang.encoders import _minilm
from langpolicy.lang.vocabulary import COLOR_WORDS
from langpolicy.provenance import stamped

OTHERS = ("black", "white", "grey", "brown", "orange", "purple")


def embed(texts: list[str]) -> torch.Tensor:
    tokenizer, model = _minilm()
    enc = tokenizer(texts, return_tensors="pt", padding=True)
    with torch.no_grad():
        hidden = model(**enc).last_hidden_state
    m = enc["attention_mask"].unsqueeze(-1).float()
    return torch.nn.functional.normalize((hidden * m).sum(1) / m.sum(1), dim=-1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="benchmarks/results/color_words.json")
    args = parser.parse_args()
    names = [*COLOR_WORDS, *OTHERS]
    anchors = embed([f"the {c} bowl" for c in names])
    rows = []
    for color, cls in COLOR_WORDS.items():
        for word, held in [(w, False) for w in cls.words] + [(cls.heldout, True)]:
            sims = (embed([f"the {word} bowl"]) @ anchors.T)[0]
            minilm = names[int(sims.argmax())]
            rows.append({"word": word, "color": color, "heldout": held, "minilm": minilm,
                         "survey": tabletop_color(word)})  # fmt: skip
    print(f"{'word':<12}{'colour':<8}{'split':<10}{'MiniLM':<8}{'survey':<8}")
    for r in rows:
        split = "held-out" if r["heldout"] else "training"
        print(f"{r['word']:<12}{r['color']:<8}{split:<10}{r['minilm']:<8}{r['survey']!s:<8}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(stamped(rows), indent=2))
    for split, held in (("training", False), ("heldout", True)):
        part = [r for r in rows if r["heldout"] == held]
        for source in ("minilm", "survey"):
            right = sum(r[source] == r["color"] for r in part)
            print(f"{source}_{split}_right: {right}/{len(part)}")


if __name__ == "__main__":
    main()
