"""The `langpolicy` command line: wiring only, the logic lives in the package."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from langpolicy.errors import LangPolicyError


def _seed(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed must be an integer, got {text!r}") from None


def cmd_scene(args: argparse.Namespace) -> int:
    from langpolicy.sim.env import EnvConfig, TabletopEnv
    from langpolicy.sim.scene import sample_scene

    scene = sample_scene(args.seed)
    env = TabletopEnv(EnvConfig(lighting="heldout" if args.illumination else None))
    _, info = env.reset(options={"scene": scene})
    payload = {
        "seed": scene.seed,
        "objects": env.ground_truth(),
        "task": {"cup": scene.task.cup, "bowl": scene.task.bowl, "quantity": scene.task.quantity},
    }
    if args.image:
        from PIL import Image

        path = Path(args.image)
        path.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(info["image"]).save(path)
    env.close()
    print(json.dumps(payload, indent=2))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """Until the policy lands: render a random scene and print its objects."""
    import numpy as np

    seed = args.seed if args.seed is not None else int(np.random.default_rng().integers(0, 900_000))
    ns = argparse.Namespace(seed=seed, image=args.image, illumination=False)
    return cmd_scene(ns)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="langpolicy",
        description="Language-conditioned imitation learning for robot manipulation.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("scene", help="print a seed's scene as JSON (and render it)")
    p.add_argument("--seed", type=_seed, required=True, help="scene seed (integer)")
    p.add_argument("--image", metavar="PATH", help="write the 569x320 RGB render as PNG")
    p.add_argument(
        "--illumination", action="store_true", help="render under the held-out lighting range"
    )
    p.set_defaults(func=cmd_scene)

    p = sub.add_parser("demo", help="the main job: a random scene, rendered and described")
    p.add_argument("--seed", type=_seed, default=None)
    p.add_argument("--image", metavar="PATH", default="langpolicy-demo/scene.png")
    p.set_defaults(func=cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except LangPolicyError as err:
        print(f"langpolicy {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
