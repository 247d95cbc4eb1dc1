"""Grounding on the held-out split: test scenes, held-out words, the detector in the loop.

For each test scene (seeds from 1,000,000; `--validation`: from 900,000) the first camera
image goes through perception (the shipped detector by default), then each sentence through
the grounder:
- valid: the generator's pick and pour sentences for the seed's task (held-out words);
  right when grounded "ok" to the task's object, refused when not "ok";
- no-match: a description of a cup and of a bowl absent from the scene
  (`describe_no_match`); detected when grounded "no_match";
- ambiguous: a description that fits two or more cups / bowls (`describe_ambiguous`, where
  the scene allows one); detected when grounded "ambiguous";
- spatial: "pick up the cup on the far left" / "pour some into the central bowl" (the
  position words of `lang.slots.POSITION_WORDS`, held out unless `--training-words`) where
  two or more seen objects of the kind stand apart; right when grounded "ok" to the seen
  object standing there (left to right in the image);
- negated: "pick up the cup that is not red" (`lang.slots.NEGATION`, its held-out phrasing
  "except" unless `--training-words`) where excluding one value leaves one seen object of
  the kind; right when grounded "ok" to it;
- object: "pick up the candle" / "pour some into the red tray", a thing that is neither a
  cup nor a bowl (the held-out things of `lang.noun_words.NOUN_KIND_HELDOUT`; with
  `--validation` its validation things; `--training-words`: the corpus's own other nouns),
  half the time with the colour of a seen object of the kind; detected when grounded
  "no_match" (`object_detected`, apart from `no_match_detected`);
- container: "grab the red demitasse" / "pour some into the small casserole", the task's
  object in its minimal description with a held-out cup or bowl noun of the same lists
  (not with `--training-words`); right when grounded "ok" to it (`container_right`).
`ground_ms` times the detector's inference on the image + parsing + matching per
sentence, on one thread (the render, and the simulator's truth that names the ids, are
not timed).

Prints a table, writes benchmarks/results/grounding_eval.json, ends with `name: value` lines.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from langpolicy.evaluate.perception import make_perception
from langpolicy.evaluate.runner import STREAM_EVAL_ORDER, generated_descriptions
from langpolicy.grounding.parser import load_grounder
from langpolicy.grounding.resolve import canonical_instruction, ground, seen_from_slots
from langpolicy.lang.describe import describe_ambiguous, describe_no_match
from langpolicy.lang.noun_words import NOUN_KIND_HELDOUT, NOUN_KIND_VALIDATION
from langpolicy.lang.slot_words import NEGATION, OTHER_NOUNS, POSITION_WORDS
from langpolicy.provenance import cpu_model, stamped
from langpolicy.sim.env import TabletopEnv
from langpolicy.sim.scene import sample_scene
from langpolicy.sim.seeds import TEST_SEED_START, VALIDATION_SEED_START, stream


def _cases(scene: Any, heldout: bool) -> list[dict[str, Any]]:
    classes = [o.cls for o in scene.objects]
    pick, pour = generated_descriptions(scene, heldout)
    cases = [
        {"case": "valid", "subtask": "pick", "text": pick.text, "expect": scene.task.cup},
        {"case": "valid", "subtask": "pour", "text": pour.text, "expect": scene.task.bowl,
         "quantity": scene.task.quantity},
    ]  # fmt: skip
    rng = np.random.default_rng([scene.seed, 77])
    for subtask, kind in (("pick", "cup"), ("pour", "bowl")):
        q = scene.task.quantity if kind == "bowl" else None
        for name, make in (("no_match", describe_no_match), ("ambiguous", describe_ambiguous)):
            d = make(classes, kind, rng, q, heldout)
            if d is not None:
                cases.append(
                    {"case": name, "subtask": subtask, "text": d.text, "matches": d.matches}
                )
    return cases


def _spatial_cases(slots: Any, heldout: bool, rng: np.random.Generator) -> list[dict[str, Any]]:
    seen = seen_from_slots(slots.ids, slots.features, slots.mask)
    cases = []
    for subtask, kind in (("pick", "cup"), ("pour", "bowl")):
        mine = sorted((o for o in seen if o.cls.kind == kind), key=lambda o: o.x)
        where = {"left": mine[:1], "right": mine[-1:], "middle": mine[1:-1]}
        for value, there in where.items():
            if len(mine) < 2 or len(there) != 1 or there[0].id.startswith("unmatched"):
                continue
            c = POSITION_WORDS[value]
            words = c.heldout_words if heldout else c.words
            w = words[int(rng.integers(len(words)))]
            phrase = f"the {kind} {w}" if " " in w else f"the {w} {kind}"
            text = f"pick up {phrase}" if subtask == "pick" else f"pour some into {phrase}"
            cases.append({"case": "spatial", "subtask": subtask, "text": text,
                          "expect": there[0].id})  # fmt: skip
    return cases


def _negated_cases(slots: Any, heldout: bool, rng: np.random.Generator) -> list[dict[str, Any]]:
    """ "pick up the cup that is not red" where excluding one value of one feature leaves
    exactly one seen object of the kind (the phrasings of `lang.slots.NEGATION`, its
    held-out one unless `--training-words`)."""
    seen = seen_from_slots(slots.ids, slots.features, slots.mask)
    cases = []
    for subtask, kind in (("pick", "cup"), ("pour", "bowl")):
        mine = [o for o in seen if o.cls.kind == kind]
        if any(o.id.startswith("unmatched") for o in mine):
            continue
        options = []
        for f in ("color", "size", "shape"):
            for v in sorted({str(o.cls.features()[f]) for o in mine} - {"None"}):
                left = [o for o in mine if o.cls.features()[f] != v]
                if len(left) == 1:
                    options.append((v, left[0].id))
        if not options:
            continue
        v, target = options[int(rng.integers(len(options)))]
        patterns = NEGATION.heldout_words if heldout else NEGATION.words
        phrase = patterns[int(rng.integers(len(patterns)))].format(noun=kind, word=v)
        text = f"pick up {phrase}" if subtask == "pick" else f"pour some into {phrase}"
        cases.append({"case": "negated", "subtask": subtask, "text": text, "expect": target})
    return cases


def _object_cases(
    slots: Any, nouns: tuple[str, ...], rng: np.random.Generator
) -> list[dict[str, Any]]:
    """ "pick up the candle", "pour some into the red tray": a noun for something no tabletop
    holds, half the time with the colour of a seen object of the sub-task's kind, so the
    colour alone would fit."""
    seen = seen_from_slots(slots.ids, slots.features, slots.mask)
    cases = []
    for subtask, kind in (("pick", "cup"), ("pour", "bowl")):
        noun = nouns[int(rng.integers(len(nouns)))]
        colors = sorted({str(o.cls.color) for o in seen if o.cls.kind == kind})
        if colors and rng.random() < 0.5:
            noun = f"{colors[int(rng.integers(len(colors)))]} {noun}"
        text = f"pick up the {noun}" if subtask == "pick" else f"pour some into the {noun}"
        cases.append({"case": "object", "subtask": subtask, "text": text})
    return cases


def _container_cases(
    scene: Any, slots: Any, nouns: Mapping[str, tuple[str, ...]], rng: np.random.Generator
) -> list[dict[str, Any]]:
    """ "grab the red demitasse", "pour some into the small casserole": the task's object in
    its minimal description with a cup or bowl noun the parser never saw."""
    seen = seen_from_slots(slots.ids, slots.features, slots.mask)
    cases = []
    for subtask, kind, target in (
        ("pick", "cup", scene.task.cup),
        ("pour", "bowl", scene.task.bowl),
    ):
        mine = [o for o in seen if o.cls.kind == kind]
        there = [o for o in mine if o.id == target]
        if not there:  # perception missed the object: nothing to describe it by
            continue
        q = scene.task.quantity if subtask == "pour" else None
        noun = nouns[kind][int(rng.integers(len(nouns[kind])))]
        text = re.sub(rf"\b{kind}\b", noun, canonical_instruction(subtask, there[0], mine, q))
        cases.append({"case": "container", "subtask": subtask, "text": text, "expect": target})
    return cases


def run(
    scenes: int,
    perception_name: str,
    heldout: bool,
    grounder_path: str | None,
    start: int,
    noun_threshold: float | None = None,
) -> dict:
    grounder = load_grounder(grounder_path)
    if noun_threshold is not None:  # 0: no unseen noun is refused, as before the classifier
        labels = grounder.nouns.labels if noun_threshold > 0 else {}
        grounder = grounder.with_nouns(
            dataclasses.replace(grounder.nouns, threshold=noun_threshold, labels=labels)
        )
    env = TabletopEnv(render_mode=None)
    # choosing on validation scenes uses the validation nouns, never the held-out ones
    lists = NOUN_KIND_VALIDATION if start == VALIDATION_SEED_START else NOUN_KIND_HELDOUT
    nouns = lists["thing"] if heldout else OTHER_NOUNS.words
    rows: list[dict[str, Any]] = []
    times: list[float] = []
    for seed in range(start, start + scenes):
        scene = sample_scene(seed)
        env.reset(options={"scene": scene})
        image = env.render()
        perception = make_perception(perception_name, stream(seed, STREAM_EVAL_ORDER))
        # the ids come from matching boxes to the simulator's truth (a segmentation render):
        # evaluation's bookkeeping, not part of what a robot runs, so it is not timed
        slots = perception.candidates(env, image, "")
        detector = getattr(perception, "detector", None)
        spatial = _spatial_cases(slots, heldout, np.random.default_rng([seed, 78]))
        negated = _negated_cases(slots, heldout, np.random.default_rng([seed, 79]))
        objects = _object_cases(slots, nouns, np.random.default_rng([seed, 80]))
        containers = (
            _container_cases(scene, slots, lists, np.random.default_rng([seed, 81]))
            if heldout
            else []
        )
        for case in [*_cases(scene, heldout), *spatial, *negated, *objects, *containers]:
            t0 = time.perf_counter()
            if detector is not None:
                detector.detect(image)
            seen = seen_from_slots(slots.ids, slots.features, slots.mask)
            g = ground(grounder.parse(case["text"]), case["subtask"], seen)
            times.append(time.perf_counter() - t0)
            rows.append({**case, "seed": seed, "status": g.status, "target": g.target,
                         "quantity_read": g.quantity, "message": g.message,
                         "got_matches": list(g.matches)})  # fmt: skip
    return summarize(rows, times)


def _share(flags: list[bool]) -> float:
    return float(np.mean(flags)) if flags else float("nan")


def _detected(rows: list[dict[str, Any]], case: str) -> float:
    return _share([r["status"] == case for r in rows if r["case"] == case])


def summarize(rows: list[dict[str, Any]], times: list[float]) -> dict[str, Any]:
    valid = [r for r in rows if r["case"] == "valid"]
    pours = [r for r in valid if r["subtask"] == "pour"]
    objects = [r for r in rows if r["case"] == "object"]
    out: dict[str, Any] = {
        "n": {
            c: sum(r["case"] == c for r in rows)
            for c in ("valid", "no_match", "ambiguous", "spatial", "negated", "object",
                      "container")
        },
        "no_match_detected": _detected(rows, "no_match"),
        "ambiguous_detected": _detected(rows, "ambiguous"),
        "object_detected": _share([r["status"] == "no_match" for r in objects]),
        "false_refusal": _share([r["status"] != "ok" for r in valid]),
        "valid_right": _share([r["status"] == "ok" and r["target"] == r["expect"] for r in valid]),
        "quantity_right": _share([r["quantity_read"] == r["quantity"] for r in pours]),
        "ground_ms": 1000 * float(np.mean(times)),
        "ground_ms_p99": 1000 * float(np.percentile(times, 99)),
    }  # fmt: skip
    spatial = [r for r in rows if r["case"] == "spatial"]
    out["spatial_right"] = _share(
        [r["status"] == "ok" and r["target"] == r["expect"] for r in spatial]
    )
    for case in ("negated", "container"):
        chosen = [r for r in rows if r["case"] == case]
        out[f"{case}_right"] = _share(
            [r["status"] == "ok" and r["target"] == r["expect"] for r in chosen]
        )
    for sub in ("pick", "pour"):
        for case in ("no_match", "ambiguous"):
            flags = [r["status"] == case for r in rows if r["case"] == case and r["subtask"] == sub]
            out[f"{case}_detected_{sub}"] = _share(flags)
        vs = [r for r in valid if r["subtask"] == sub]
        out[f"false_refusal_{sub}"] = _share([r["status"] != "ok" for r in vs])
    out["errors"] = [r for r in rows if not _right(r)][:200]
    out["rows"] = rows
    return out


def _right(r: dict[str, Any]) -> bool:
    """For the error list: the case's object, and for a valid pour also its amount."""
    if r["case"] in ("valid", "spatial", "negated", "container"):
        amount = r["case"] != "valid" or r["subtask"] != "pour"
        amount = amount or r["quantity_read"] == r["quantity"]
        return r["status"] == "ok" and r["target"] == r["expect"] and amount
    if r["case"] == "object":
        return r["status"] == "no_match"
    return r["status"] == r["case"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scenes", type=int, default=200)
    parser.add_argument("--perception", choices=("detector", "oracle"), default="detector")
    parser.add_argument("--training-words", action="store_true", help="no held-out words")
    parser.add_argument("--grounder", default=None, help="default: the shipped one")
    parser.add_argument(
        "--validation", action="store_true", help="validation scenes (from 900,000): choosing"
    )
    parser.add_argument(
        "--noun-threshold",
        type=float,
        default=None,
        help="P(container) below which an unseen noun is refused (default: the shipped one; "
        "0: never, as before grounding.noun_kind)",
    )
    parser.add_argument("--out", default="benchmarks/results/grounding_eval.json")
    parser.add_argument(
        "--rows", default=None, help="also write every sentence's grounding here (JSON)"
    )
    args = parser.parse_args()
    start = VALIDATION_SEED_START if args.validation else TEST_SEED_START
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    result = run(args.scenes, args.perception, not args.training_words, args.grounder, start,
                 args.noun_threshold)  # fmt: skip
    result["config"] = {**vars(args), "cpu": cpu_model(), "torch_threads": 1,
                        "wall_s": round(time.perf_counter() - t0, 1)}  # fmt: skip
    keys = ("no_match_detected", "ambiguous_detected", "object_detected", "false_refusal",
            "valid_right", "quantity_right", "spatial_right", "negated_right",
            "container_right", "ground_ms")  # fmt: skip
    print(f"{'split':<10}{'n valid':>8}{'n no-match':>11}{'n ambig.':>9}{'n spatial':>10}"
          f"{'n negated':>10}{'n object':>9}{'n container':>12}")  # fmt: skip
    n = result["n"]
    print(f"{'held-out' if not args.training_words else 'training':<10}"
          f"{n['valid']:>8}{n['no_match']:>11}{n['ambiguous']:>9}{n['spatial']:>10}"
          f"{n['negated']:>10}{n['object']:>9}{n['container']:>12}")  # fmt: skip
    for sub in ("pick", "pour"):
        print(f"  {sub}: no-match {result[f'no_match_detected_{sub}']:.3f}, ambiguous "
              f"{result[f'ambiguous_detected_{sub}']:.3f}, false refusal "
              f"{result[f'false_refusal_{sub}']:.3f}")  # fmt: skip
    rows = result.pop("rows")
    if args.rows:
        Path(args.rows).write_text(json.dumps(stamped({"config": result["config"], "rows": rows})))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(stamped(result), indent=2))
    for k in keys:
        print(f"{k}: {result[k]:.4f}" if k != "ground_ms" else f"{k}: {result[k]:.2f}")


if __name__ == "__main__":
    main()
