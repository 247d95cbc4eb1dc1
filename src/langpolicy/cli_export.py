"""The `dataset export` subcommand: wiring only, like langpolicy.cli."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from langpolicy.data.export import FORMATS


def cmd_dataset_export(args: argparse.Namespace) -> int:
    """Export a dataset directory to another tool's format."""
    from langpolicy.data.export import export_dataset

    result = export_dataset(
        args.format,
        Path(args.dir),
        Path(args.out),
        overwrite=args.overwrite,
        progress=not args.no_progress,
        crf=args.crf,
        verify=args.verify,
    )
    print(
        f"exported {result.episodes} episodes ({result.frames} frames, {result.tasks} tasks, "
        f"camera {result.video_key}) to {result.out}: {result.bytes / 1e6:.1f} MB "
        f"in {result.wall_s:.1f} s"
    )
    return 0


def add_export_parsers(dsub: Any) -> None:
    """Add `export` to the `dataset` subcommands."""
    from langpolicy.data.video import DEFAULT_CRF

    q = dsub.add_parser(
        "export",
        help="write a dataset in another tool's format (LeRobotDataset v3.0)",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    q.add_argument("dir", metavar="DIR", help="a complete langpolicy dataset directory")
    q.add_argument("--format", choices=FORMATS, default="lerobot", help="output format")
    q.add_argument("--out", required=True, metavar="OUT", help="output directory")
    q.add_argument(
        "--overwrite", action="store_true", help="replace OUT if it exists and is not empty"
    )
    q.add_argument(
        "--crf", type=int, default=DEFAULT_CRF, help="H.264 quality (0 lossless .. 51 worst)"
    )
    q.add_argument(
        "--verify", action="store_true", help="recompute every chunk checksum before exporting"
    )
    q.add_argument("--no-progress", action="store_true", help="no progress bar")
    q.set_defaults(func=cmd_dataset_export)
