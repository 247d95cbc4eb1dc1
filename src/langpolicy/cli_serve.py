"""The `serve` subcommand: the web page (wiring only, like langpolicy.cli)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from langpolicy.cli_args import positive_int


def cmd_serve(args: argparse.Namespace) -> int:
    from langpolicy.cli import _model
    from langpolicy.errors import InvalidInputError

    try:
        from langpolicy.serve.server import OFFLINE_ENV
    except ImportError as err:
        raise InvalidInputError(
            f"the web page needs gradio ({err}); install it with `pip install 'langpolicy[serve]'`"
        ) from None
    os.environ.update(OFFLINE_ENV)  # this process serves the page and nothing else
    from langpolicy.serve.server import serve

    detector = Path(args.detector) if args.detector else None
    serve(args.host, args.port, _model(args.model), detector, args.workers)
    return 0


def add_serve_parsers(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "serve",
        help="a web page to command the robot and watch what it understood",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on")
    p.add_argument("--port", type=int, default=7860)
    p.add_argument("--model", default=None, metavar="PATH", help="policy (default: shipped)")
    p.add_argument(
        "--detector", default=None, metavar="PATH", help="detector (default: the shipped one)"
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=2,
        metavar="K",
        help="episodes at once, one process and one core each; the others wait in the queue",
    )
    p.set_defaults(func=cmd_serve)
