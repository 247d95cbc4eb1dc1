"""How much the slot parser depends on its training seed, and what the ensemble gives.

Scores the members of an ensemble (`--ensemble FILE`, e.g. the shipped grounder, whose
member m was trained by `langpolicy grounder train` with seed m), or parsers trained here
with each seed of `--seeds` (the shipped recipe: 24,000 references, 6 epochs, one member),
and the ensemble of all of them, slot by slot, on references made with
- `lang.slots.VALIDATION_WORDS` and `POSITION_VALIDATION` (for choosing: never in training,
  never held out), and
- the held-out words (reported, not for choosing).
"all" is the share of references with every slot right (the parser alone: colour words it
never saw are read by the colour survey at run time, so colour shows the parser's guess).
Parsers trained here are kept in `--dir` (a rerun reuses them).

Prints a table, writes benchmarks/results/grounder_seeds.json, ends with `name: value`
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

from langpolicy.grounding.parser import ParserEnsemble, load_grounder
from langpolicy.grounding.train import GrounderTrainConfig, accuracy, encode, train_grounder
from langpolicy.lang.slots import SLOTS, SUBTASKS, Reference, sample_reference
from langpolicy.provenance import cpu_model, stamped


def references(n: int, seed: int, **split: bool) -> list[Reference]:
    rng = np.random.default_rng(seed)
    return [sample_reference(rng, SUBTASKS[i % 2], **split) for i in range(n)]  # type: ignore[arg-type]


def _members(args: argparse.Namespace) -> dict[str, nn.Module]:
    if args.ensemble:
        ensemble = load_grounder(args.ensemble).net
        assert isinstance(ensemble, ParserEnsemble)
        members = {f"seed {m}": one for m, one in enumerate(ensemble.members)}
        return {**members, "ensemble": ensemble}
    Path(args.dir).mkdir(parents=True, exist_ok=True)
    nets: dict[str, nn.Module] = {}
    for seed in args.seeds:
        path = Path(args.dir) / f"grounder-seed{seed}.safetensors"
        if not path.is_file():  # resumable: a parser already trained is kept
            train_grounder(GrounderTrainConfig(seed=seed, members=1), path, progress=False)
        nets[f"seed {seed}"] = load_grounder(path).net
    together = ParserEnsemble(len(nets))
    for m, net in enumerate(nets.values()):
        together.members[m].load_state_dict(net.members[0].state_dict())  # type: ignore[index]
    return {**nets, "ensemble": together}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ensemble", default=None, help="score this file's members")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    parser.add_argument("--eval-sentences", type=int, default=3_000)
    parser.add_argument("--dir", default="benchmarks/results/grounder_seeds")
    parser.add_argument("--out", default="benchmarks/results/grounder_seeds.json")
    args = parser.parse_args()
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    val = encode(references(args.eval_sentences, 1234, validation=True), progress=False)
    held = encode(references(args.eval_sentences, 4321, heldout=True), progress=False)
    results = {}
    for name, net in _members(args).items():
        results[name] = {
            "validation_words": {k: round(v, 3) for k, v in accuracy(net, val).items()},
            "heldout_words": {k: round(v, 3) for k, v in accuracy(net, held).items()},
        }
    print(f"{'parser':<9} {'split':<11} " + " ".join(f"{k:>8}" for k in (*SLOTS, "all")))
    for name, r in results.items():
        for split in ("validation_words", "heldout_words"):
            row = " ".join(f"{r[split][k]:>8.3f}" for k in (*SLOTS, "all"))
            print(f"{name:<9} {split.split('_')[0]:<11} {row}")
    record = {"config": {**vars(args), "cpu": cpu_model()}, "results": results,
              "seconds": round(time.perf_counter() - t0)}  # fmt: skip
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(stamped(record), indent=1))
    singles = [r["validation_words"]["all"] for n, r in results.items() if n != "ensemble"]
    print(f"validation_all_single_min: {min(singles)}")
    print(f"validation_all_single_max: {max(singles)}")
    print(f"validation_all_ensemble: {results['ensemble']['validation_words']['all']}")
    print(f"heldout_all_ensemble: {results['ensemble']['heldout_words']['all']}")


if __name__ == "__main__":
    main()
