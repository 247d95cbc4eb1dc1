"""`evaluate --policy package.module:factory [--policy-arg k=v ...]`: score any policy."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_policy_spec_args(p: argparse.ArgumentParser) -> None:
    """The flags that name a policy of the protocol instead of a checkpoint."""
    p.add_argument(
        "--policy",
        default=None,
        metavar="MODULE:FACTORY",
        help="score your own policy: FACTORY(**policy args) returns an object with "
        "reset(instruction, observation) and act(observation) "
        "(langpolicy.evaluate.protocol); MODULE is imported from the current directory or "
        "the installed packages (default: none, the --model checkpoint is scored)",
    )
    p.add_argument(
        "--policy-arg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a keyword argument of the --policy factory, repeatable; VALUE is read as JSON "
        "when it parses (numbers, true/false), else as a string (default: none)",
    )


def policy_spec(
    args: argparse.Namespace, model: Path | None
) -> tuple[Path | None, str | None, dict[str, Any]]:
    """(checkpoint, policy spec, factory kwargs) for evaluate_seeds: the spec replaces the
    checkpoint, and --model with --policy is an error."""
    from langpolicy.errors import InvalidInputError
    from langpolicy.evaluate.protocol import parse_policy_args

    if args.policy is None:
        if args.policy_arg:
            raise InvalidInputError("--policy-arg needs --policy MODULE:FACTORY")
        return model, None, {}
    if args.model is not None:
        raise InvalidInputError(
            "give --model (a langpolicy checkpoint) or --policy (MODULE:FACTORY), not both"
        )
    return None, args.policy, parse_policy_args(args.policy_arg)
