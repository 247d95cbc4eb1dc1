"""The `ground` and `grounder` subcommands, and the question `run` puts to a person:
wiring only, like langpolicy.cli."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from langpolicy.cli_args import seed_arg

if TYPE_CHECKING:
    from langpolicy.grounding.resolve import Grounding

EXIT_REFUSED = 3
"""`run`'s exit status when a sentence fits no object or several and nothing moved."""


def cmd_ground(args: argparse.Namespace) -> int:
    from langpolicy.errors import InvalidInputError
    from langpolicy.evaluate.ground_command import GroundQuery, GroundService, read_queries
    from langpolicy.grounding.parser import load_grounder
    from langpolicy.policy.checkpoint import load_policy

    if (args.tasks is None) == (args.text is None):
        raise InvalidInputError("give either TEXT with --seed and --subtask, or --tasks FILE")
    if args.text is not None and (args.seed is None or args.subtask is None):
        raise InvalidInputError("TEXT needs --seed S and --subtask pick|pour")
    from langpolicy.cli import _model

    # the whole file is read and checked before the policy loads or anything is written
    queries = (
        list(read_queries(args.tasks))
        if args.tasks
        else [GroundQuery(args.seed, args.subtask, args.text)]
    )
    policy = load_policy(_model(args.model)) if not args.no_attention else None
    grounder = load_grounder(args.grounder) if args.grounder else None
    service = GroundService(args.perception, args.detector, policy, grounder)
    if args.tasks is None:
        print(json.dumps(service.ground_json(queries[0]), indent=2))
        return 0
    out = Path(args.out) if args.out else None
    lines = [json.dumps(service.ground_json(q)) for q in queries]
    if out is None:
        print("\n".join(lines))
    else:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(out.name + ".tmp")
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
        tmp.replace(out)
        print(f"wrote {len(lines)} groundings to {out}")
    return 0


def cmd_grounder_train(args: argparse.Namespace) -> int:
    from langpolicy.grounding.train import GrounderTrainConfig, train_grounder

    cfg = GrounderTrainConfig(
        sentences=args.sentences,
        epochs=args.epochs,
        seed=args.seed,
        hidden=args.hidden,
        members=args.members,
        **({} if args.context is None else {"context": args.context}),
    )
    record = train_grounder(cfg, args.out, progress=not args.no_progress)
    print(json.dumps({k: record[k] for k in ("val_accuracy", "seconds")}, indent=2))
    return 0


def ask_terminal(grounding: Grounding) -> str:
    """Put the grounding's question on the terminal and read the answer."""
    print(grounding.message, file=sys.stderr)
    for k, (oid, phrase) in enumerate(grounding.choices, 1):
        print(f"  {k}. {phrase} ({oid})", file=sys.stderr)
    prompt = "choose a number, or type a new sentence"
    print(f"{prompt}: ", end="", file=sys.stderr, flush=True)
    line = sys.stdin.readline()
    if not line:
        raise EOFError("no answer")
    return line.strip()


def add_ground_parsers(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from langpolicy.cli import _perception_args

    p = sub.add_parser(
        "ground",
        help="resolve a sentence against a scene without moving the robot (JSON out)",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("text", nargs="?", default=None, help='e.g. "grab the green cup"')
    p.add_argument("--seed", type=seed_arg, default=None, help="scene seed")
    p.add_argument("--subtask", choices=("pick", "pour"), default=None)
    p.add_argument(
        "--tasks",
        default=None,
        metavar="FILE.jsonl",
        help='lines {"seed": S, "subtask": "pick"|"pour", "text": "..."}; one JSON line out each',
    )
    p.add_argument("--out", default=None, metavar="FILE", help="with --tasks (default: stdout)")
    p.add_argument("--model", default=None, help="policy for the attention (default: shipped)")
    p.add_argument("--no-attention", action="store_true", help="do not load the policy")
    p.add_argument(
        "--grounder", default=None, metavar="FILE", help="grounder (default: the shipped one)"
    )
    _perception_args(p)
    p.set_defaults(func=cmd_ground)

    p = sub.add_parser("grounder", help="train the sentence grounder")
    gsub = p.add_subparsers(dest="grounder_command", required=True)
    q = gsub.add_parser(
        "train",
        help="train the slot parser on the generator's labelled references",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    q.add_argument("--out", required=True, metavar="FILE.safetensors")
    q.add_argument("--sentences", type=int, default=24_000)
    q.add_argument("--epochs", type=int, default=6)
    q.add_argument("--hidden", type=int, default=64)
    q.add_argument("--seed", type=int, default=0, help="member m draws with seed + m")
    q.add_argument("--members", type=int, default=4, help="parsers in the ensemble")
    q.add_argument(
        "--context",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="a BiGRU over the token states before the slot attention (default: the "
        "GrounderTrainConfig default)",
    )
    q.add_argument("--no-progress", action="store_true", help="no progress bar")
    q.set_defaults(func=cmd_grounder_train)
