"""`langpolicy generate` and `langpolicy dataset`: wiring only, the logic lives in `data/`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from langpolicy.cli_args import no_progress_arg, positive_int, seed_arg, workers_arg
from langpolicy.cli_export import add_export_parsers
from langpolicy.cli_scale import add_backend_args, backend_of
from langpolicy.constants import TEST_SEED_START


def _shard_arg(text: str) -> object:
    from langpolicy.data.generate import parse_shard
    from langpolicy.errors import InvalidInputError

    try:
        return parse_shard(text)
    except InvalidInputError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def cmd_generate(args: argparse.Namespace) -> int:
    """Generate (or resume) a dataset of expert demonstrations."""
    from langpolicy.data.generate import GenerateConfig, ShardSpec, generate

    cfg = GenerateConfig(
        out=Path(args.out),
        episodes=args.episodes,
        seed=args.seed,
        workers=args.workers,
        shard=args.shard or ShardSpec(),
        chunk_size=args.chunk_size,
        allow_test_seeds=args.allow_test_seeds,
        heldout_words=args.heldout_words,
        progress=not args.no_progress,
        backend=backend_of(args),
        frames=args.frames,
    )
    result = generate(cfg)
    rate = (result.attempted - result.new_failures) / result.wall_s if result.wall_s else 0.0
    state = "complete" if result.complete else f"incomplete: {result.reason}"
    print(
        f"dataset {result.out}: {state}; {result.episodes} episodes, "
        f"{result.failures} expert failures\n"
        f"this run: {result.attempted} seeds attempted, {result.new_failures} failed, "
        f"chunks written {list(result.chunks_written)}"
        + (f" (redone {list(result.chunks_redone)})" if result.chunks_redone else "")
        + f", {result.wall_s:.1f} s, {rate:.2f} episodes/s"
    )
    return 0


def cmd_dataset_stats(args: argparse.Namespace) -> int:
    """Print a dataset's statistics and write its contact sheet."""
    from langpolicy.data.stats import compute_stats, contact_sheet, format_stats

    stats = compute_stats(Path(args.dir), verify=args.verify)
    print(format_stats(stats))
    if not args.no_contact_sheet:
        print(f"contact sheet: {contact_sheet(Path(args.dir))}")
    return 0


def cmd_dataset_merge(args: argparse.Namespace) -> int:
    """Merge shard directories into one dataset directory."""
    from langpolicy.data.merge import merge

    asm = merge([Path(s) for s in args.sources], Path(args.out))
    state = "complete" if asm.complete else f"incomplete: {asm.reason}"
    print(f"dataset {args.out}: {state}; {asm.episodes} episodes, {asm.failures} expert failures")
    return 0


def add_data_parsers(sub: Any) -> None:
    """`generate` and `dataset {stats, merge, export}` under the main parser's `sub`."""
    p = sub.add_parser(
        "generate",
        help="generate (or resume) a dataset: the first N seeds >= S whose expert succeeds",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="dataset directory")
    p.add_argument("--episodes", type=positive_int, required=True, metavar="N")
    workers_arg(p)
    p.add_argument("--seed", type=seed_arg, default=0, metavar="S", help="first seed (default 0)")
    p.add_argument("--shard", type=_shard_arg, default=None, metavar="i/n", help="0-based shard")
    p.add_argument(
        "--chunk-size", type=positive_int, default=50, metavar="C", help="seeds per file"
    )
    p.add_argument(
        "--allow-test-seeds", action="store_true", help=f"allow seeds >= {TEST_SEED_START}"
    )
    p.add_argument("--heldout-words", action="store_true", help="sentences use held-out words")
    p.add_argument(
        "--frames",
        action="store_true",
        help="also record the camera before every command (mp4 per sub-task; about 3x slower)",
    )
    no_progress_arg(p)
    add_backend_args(p)
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser("dataset", help="inspect or merge datasets")
    dsub = p.add_subparsers(dest="dataset_command", required=True)
    q = dsub.add_parser("stats", help="print statistics and write DIR/contact_sheet.png")
    q.add_argument("dir", metavar="DIR")
    q.add_argument(
        "--verify",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="recompute every chunk checksum (the default; --no-verify skips it)",
    )
    q.add_argument("--no-contact-sheet", action="store_true")
    q.set_defaults(func=cmd_dataset_stats)
    q = dsub.add_parser("merge", help="copy the chunks of shard directories into one")
    q.add_argument("sources", nargs="+", metavar="SRC")
    q.add_argument("--out", required=True, metavar="DIR")
    q.set_defaults(func=cmd_dataset_merge)
    add_export_parsers(dsub)
