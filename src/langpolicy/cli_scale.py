"""The command line's scale options: --backend/--ray-address (generate, evaluate,
reproduce) and --device (policy train, detector train, evaluate, run). Wiring only: the
logic lives in langpolicy.parallel and langpolicy.device."""

from __future__ import annotations

import argparse

from langpolicy.device import DEVICES
from langpolicy.parallel import BACKENDS, Backend


def add_backend_args(p: argparse.ArgumentParser) -> None:
    """--backend local|ray and --ray-address auto|HOST:PORT."""
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local: processes of this machine (default); ray: Ray tasks (pip install "
        "'langpolicy[ray]'), see docs/scale.md",
    )
    p.add_argument(
        "--ray-address",
        default=None,
        metavar="auto|HOST:PORT",
        help="with --backend ray: the cluster to join (default: start Ray on this machine)",
    )


def backend_of(args: argparse.Namespace) -> Backend:
    """The Backend the parsed --backend/--ray-address give (BackendError if they disagree)."""
    return Backend(args.backend, args.ray_address)


def add_device_arg(p: argparse.ArgumentParser) -> None:
    """--device cpu|cuda|auto."""
    p.add_argument(
        "--device",
        choices=DEVICES,
        default="cpu",
        help="cpu (default), cuda (refused where CUDA is absent) or auto (cuda if present)",
    )
