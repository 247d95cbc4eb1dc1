"""The `detector`, `detect` and `reproduce` subcommands: wiring only, like langpolicy.cli."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from langpolicy.cli_args import no_progress_arg, positive_int, seed_arg, workers_arg
from langpolicy.cli_scale import add_backend_args, add_device_arg, backend_of


def cmd_detector_images(args: argparse.Namespace) -> int:
    """Render (or resume) a detector image set."""
    from langpolicy.perception.images import ImageSetConfig, render_image_set

    cfg = ImageSetConfig(scenes=args.scenes, start=args.start)
    n = render_image_set(args.out, cfg, args.workers, progress=not args.no_progress)
    print(f"image set {args.out}: {n} images from {cfg.scenes} scenes (seeds {cfg.start}..)")
    return 0


def cmd_detector_train(args: argparse.Namespace) -> int:
    """Train the detector from scratch (rendering its images first when not given)."""
    from langpolicy.perception.train import DetectorTrainConfig, train_detector

    cfg = DetectorTrainConfig().with_overrides(args.set or [])
    trainer = train_detector(
        args.out,
        cfg,
        images=args.images,
        val_images=args.val_images,
        resume=args.resume,
        workers=args.workers,
        progress=not args.no_progress,
        device=args.device,
    )
    print(
        f"detector {args.out}: step {trainer.step}, {trainer.train_seconds / 60:.1f} min of "
        f"training, best validation detection rate {trainer.best:.3f} -> "
        f"{Path(args.out) / 'best.safetensors'}"
    )
    return 0


def cmd_detector_label(args: argparse.Namespace) -> int:
    """Write the detector's candidates for every sub-task image of dataset directories."""
    from langpolicy.perception.relabel import label_dataset

    for d in args.data:
        path, stats = label_dataset(d, args.model, progress=not args.no_progress)
        print(
            f"{path}: {int(stats['images'])} images, target matched in "
            f"{stats['target_matched']:.4f}, every candidate matched in {stats['all_matched']:.4f}"
        )
    return 0


def cmd_detect(args: argparse.Namespace) -> int:
    """Detect the objects in an image; print them as JSON, best first."""
    import numpy as np
    from PIL import Image, UnidentifiedImageError

    from langpolicy.errors import InvalidInputError
    from langpolicy.perception.detector import load_detector

    path = Path(args.image)
    if not path.is_file():
        raise InvalidInputError(f"image not found: {path}")
    try:
        image = np.asarray(Image.open(path).convert("RGB"))
    except (UnidentifiedImageError, OSError) as err:
        raise InvalidInputError(f"{path} is not a readable image ({err})") from err
    detections = load_detector(args.model).detect(image)
    print(json.dumps([d.to_json() for d in detections], indent=2))
    if args.annotated:
        from langpolicy.viz.detections import draw_detections

        out = Path(args.annotated)
        out.parent.mkdir(parents=True, exist_ok=True)
        draw_detections(image, detections).save(out)
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Run (or continue) the whole pipeline and write DIR/table.md; or, given table1|2|3,
    train and evaluate that table's rows and write RESULTS/tableN.md."""
    from langpolicy.parallel import use_backend

    with use_backend(backend_of(args)):
        return _reproduce(args)


def _reproduce(args: argparse.Namespace) -> int:
    if args.table is None:
        from langpolicy.errors import InvalidInputError
        from langpolicy.reproduce import reproduce

        for flag, value in (
            ("--seeds", args.seeds),
            ("--cached-only", args.cached_only),
            ("--data", args.data),
            ("--detector", args.detector),
            ("--rows", args.rows),
        ):
            if value:
                raise InvalidInputError(f"{flag} applies to table1|table2|table3 only")
        reproduce(args.out, args.scale, workers=args.workers, progress=not args.no_progress)
        return 0
    from langpolicy.reproduce.tables import reproduce_table

    reproduce_table(
        args.table,
        args.out,
        args.scale,
        **({} if args.seeds is None else {"seeds": args.seeds}),
        results_dir=args.results,
        workers=args.workers,
        progress=not args.no_progress,
        data=args.data,
        detector=args.detector,
        rows=args.rows,
        cached_only=args.cached_only,
    )
    return 0


def add_pipeline_parsers(sub: Any) -> None:
    """Add the detector, detect and reproduce subcommands to the `langpolicy` parser."""
    p = sub.add_parser("detector", help="render images for and train the object detector")
    dsub = p.add_subparsers(dest="detector_command", required=True)
    q = dsub.add_parser("images", help="render (or resume) a detector image set")
    q.add_argument("--out", required=True, metavar="DIR")
    q.add_argument("--scenes", type=positive_int, default=6000, metavar="N")
    q.add_argument("--start", type=seed_arg, default=300_000, metavar="S", help="first scene seed")
    workers_arg(q)
    no_progress_arg(q)
    q.set_defaults(func=cmd_detector_images)
    q = dsub.add_parser("train", help="train the detector from scratch (resumable)")
    q.add_argument("--out", required=True, metavar="RUN")
    q.add_argument("--images", default=None, metavar="DIR", help="default: render RUN/images")
    q.add_argument(
        "--val-images", default=None, metavar="DIR", help="default: render RUN/val-images"
    )
    workers_arg(q, "worker processes for rendering")
    q.add_argument(
        "--set", nargs="*", metavar="KEY=VALUE", help="config overrides, e.g. steps=2000 lr=1e-3"
    )
    q.add_argument("--resume", action="store_true", help="continue RUN/last exactly")
    no_progress_arg(q)
    add_device_arg(q)
    q.set_defaults(func=cmd_detector_train)
    q = dsub.add_parser(
        "label", help="the detector's candidates for a dataset's images (for policy training)"
    )
    q.add_argument("--data", nargs="+", required=True, metavar="DIR")
    q.add_argument("--model", default=None, metavar="PATH", help="default: the shipped detector")
    no_progress_arg(q)
    q.set_defaults(func=cmd_detector_label)

    p = sub.add_parser("detect", help="detect the objects in an image (JSON, best first)")
    p.add_argument("image", metavar="IMAGE.png", help="a 569x320 camera image")
    p.add_argument("--model", default=None, metavar="PATH", help="default: the shipped detector")
    p.add_argument("--annotated", default=None, metavar="OUT.png", help="write the boxes drawn")
    p.set_defaults(func=cmd_detect)

    p = sub.add_parser(
        "reproduce",
        help="the whole pipeline (generate, train detector, train policy, evaluate) and the "
        "table, or one of the paper's tables (baselines, ablations, generalization); resumable",
    )
    p.add_argument(
        "table",
        nargs="?",
        choices=("table1", "table2", "table3"),
        help="table1: baselines (GT and CL); table2: ablations and dataset sizes; table3: "
        "held-out lighting and words (default: the pipeline's own table)",
    )
    p.add_argument(
        "--scale",
        required=True,
        choices=("small", "medium", "paper"),
        help="small: ~1 h on 2 cores, normal condition only; medium: the shipped policy's "
        "sizes, 100 episodes per condition; paper: 5000 demonstrations, 200 episodes each",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="runs, data and detector")
    p.add_argument(
        "--seeds",
        type=seed_list,
        default=None,
        metavar="LIST",
        help="tables: the training seeds of every row, e.g. 0-2 (default: 0,1,2); a row's "
        "budget is the scale's steps, never wall clock",
    )
    p.add_argument(
        "--results",
        default="docs/results",
        metavar="DIR",
        help="tables: where tableN.md, .json and .png go (default: docs/results)",
    )
    p.add_argument(
        "--data",
        nargs=2,
        default=None,
        metavar=("TRAIN", "VAL"),
        help="tables: train on these datasets instead of generating the scale's",
    )
    p.add_argument(
        "--detector",
        default=None,
        metavar="PATH",
        help="tables: evaluate with this detector instead of training the scale's",
    )
    p.add_argument(
        "--rows",
        type=row_list,
        default=None,
        metavar="LIST",
        help="tables: train and evaluate only these rows, e.g. 7-11,13 (the others are "
        "taken from the cache where finished); two processes may share a table this way",
    )
    p.add_argument(
        "--cached-only",
        action="store_true",
        help="tables: train and evaluate nothing; write the table from what is finished",
    )
    p.add_argument("--workers", type=positive_int, default=2, metavar="K", help="processes")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_backend_args(p)
    p.set_defaults(func=cmd_reproduce)


def _number_list(text: str, low: int, what: str) -> list[int]:
    """'7-11,13' -> [7, 8, 9, 10, 11, 13], every number >= low (argparse type)."""
    out: list[int] = []
    try:
        for part in text.split(","):
            lo, sep, hi = part.strip().partition("-")
            first, last = int(lo), int(hi) if sep else int(lo)
            if first < low or last < first:
                raise ValueError(part)
            out.extend(range(first, last + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    return out


def row_list(text: str) -> list[int]:
    """'7-11,13' -> [7, 8, 9, 10, 11, 13] (argparse type for --rows)."""
    return _number_list(text, 1, "row numbers from 1 like 7-11,13")


def seed_list(text: str) -> list[int]:
    """'0-2' -> [0, 1, 2] (argparse type for --seeds); repeats are refused by the tables."""
    return _number_list(text, 0, "training seeds from 0 like 0-2 or 0,1,2")
