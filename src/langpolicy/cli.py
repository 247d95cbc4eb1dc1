"""The `langpolicy` command line: wiring only, the logic lives in the package."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from langpolicy import __version__
from langpolicy.cli_args import Parser, no_progress_arg, positive_int, seed_arg, workers_arg
from langpolicy.cli_data import add_data_parsers
from langpolicy.cli_ground import add_ground_parsers
from langpolicy.cli_pipeline import add_pipeline_parsers
from langpolicy.cli_policy import add_policy_parsers
from langpolicy.cli_protocol import add_policy_spec_args, policy_spec
from langpolicy.cli_scale import add_backend_args, add_device_arg, backend_of
from langpolicy.cli_serve import add_serve_parsers
from langpolicy.constants import TEST_SEED_START
from langpolicy.errors import LangPolicyError
from langpolicy.shipped import SHIPPED_POLICY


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


def _model(path: str | None) -> Path:
    model = Path(path) if path else SHIPPED_POLICY
    if not model.is_file():
        from langpolicy.errors import InvalidInputError

        raise InvalidInputError(
            f"no policy at {model}; train one with `langpolicy policy train` and pass --model"
        )
    return model


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job: a random scene, a generated command, the film and plots, the result."""
    import numpy as np

    from langpolicy.evaluate.command import run_command
    from langpolicy.evaluate.runner import generated_texts
    from langpolicy.sim.scene import sample_scene

    seed = args.seed
    if seed is None:
        seed = int(np.random.default_rng().integers(TEST_SEED_START, 2 * TEST_SEED_START))  # unseen
    pick, pour = generated_texts(sample_scene(seed))
    print(f'scene {seed}: "{pick}", then "{pour}"')
    report = run_command(
        _model(args.model),
        pick,
        pour,
        seed,
        args.out,
        perception=args.perception,
        detector=args.detector,
        status=_status,
        progress=not args.no_progress,
    )
    for line in report.lines:
        print(line)
    print(f"wrote {', '.join(report.summary['files'].values())}")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from langpolicy.cli_ground import EXIT_REFUSED, ask_terminal
    from langpolicy.evaluate.command import RefusedError, run_command

    ask = ask_terminal if sys.stdin.isatty() and not args.force else None
    try:
        report = run_command(
            _model(args.model),
            args.text,
            args.then,
            args.seed,
            args.out,
            video=not args.no_video,
            perception=args.perception,
            detector=args.detector,
            force=args.force,
            ask=ask,
            status=_status,
            progress=not args.no_progress,
            device=args.device,
        )
    except (RefusedError, EOFError) as err:
        groundings = getattr(err, "groundings", {})
        for g in groundings.values():
            if not g.ok:
                print(f"{g.subtask}: {g.message}")
        print("nothing moved; rephrase, or pass --force to act anyway")
        return EXIT_REFUSED
    for line in report.lines:
        print(line)
    print(f"wrote {', '.join(report.summary['files'].values())}")
    return 0


def _status(line: str) -> None:
    logging.getLogger("langpolicy").info(line)


def cmd_evaluate(args: argparse.Namespace) -> int:
    from langpolicy.evaluate.evaluate import check_out_dir, evaluate_seeds, print_table
    from langpolicy.evaluate.tasks import read_tasks

    check_out_dir(args.out)  # before any work
    tasks = read_tasks(args.tasks, args.heldout_words) if args.tasks else None
    model, policy, policy_args = policy_spec(args, None if args.policy else _model(args.model))
    result = evaluate_seeds(
        model,
        args.seed,
        args.episodes,
        workers=args.workers,
        perception=args.perception,
        detector=args.detector,
        mode=args.mode,
        heldout_words=args.heldout_words,
        illumination=args.illumination,
        push=args.push,
        allow_validation=args.validation,
        expert_filter=not args.no_expert_filter,
        tasks=tasks,
        video_dir=Path(args.out) / "videos" if args.video else None,
        out=args.out,
        grounding=args.grounding,
        progress=not args.no_progress,
        policy=policy,
        policy_args=policy_args,
        backend=backend_of(args),
        device=args.device,
    )
    print_table(result["metrics"])
    return 0


def _perception_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--perception",
        choices=("detector", "oracle"),
        default="detector",
        help="candidates from the detector or the simulator's ground truth",
    )
    p.add_argument("--detector", default=None, metavar="PATH", help="default: the shipped one")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="langpolicy",
        description="Language-conditioned imitation learning for robot manipulation.",
    )
    parser.add_argument("--version", action="version", version=f"langpolicy {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="debug messages too")
    parser.add_argument(
        "-q", "--quiet", action="store_true", help="only warnings and errors; no progress bars"
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("scene", help="print a seed's scene as JSON (and render it)")
    p.add_argument("--seed", type=seed_arg, required=True, help="scene seed (integer)")
    p.add_argument("--image", metavar="PATH", help="write the 569x320 RGB render as PNG")
    p.add_argument(
        "--illumination", action="store_true", help="render under the held-out lighting range"
    )
    p.set_defaults(func=cmd_scene)

    p = sub.add_parser("demo", help="the main job: the shipped policy on a random new scene")
    p.add_argument(
        "--seed", type=seed_arg, default=None, help="scene seed (default: a random test seed)"
    )
    p.add_argument("--model", default=None, help="policy (default: the shipped one)")
    p.add_argument("--out", default="langpolicy-demo", metavar="DIR", help="output directory")
    _perception_args(p)
    no_progress_arg(p)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("run", help="give the robot a sentence and watch what it does and why")
    p.add_argument("text", help='the pick command, e.g. "pick up the green cup"')
    p.add_argument(
        "--then",
        default=None,
        help="the pour command (default: the pour clause of TEXT when it says the whole task, "
        "'pick up the red cup, then pour some into the pink bowl'; else generated)",
    )
    p.add_argument("--seed", type=seed_arg, required=True, help="scene seed")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--model", default=None, help="policy (default: the shipped one)")
    p.add_argument("--no-video", action="store_true", help="no episode.mp4 (faster)")
    no_progress_arg(p)
    p.add_argument(
        "--force",
        action="store_true",
        help="act even on a sentence that fits no object or several (default: say so, exit 3)",
    )
    _perception_args(p)
    add_device_arg(p)
    p.set_defaults(func=cmd_run)

    add_policy_parsers(sub)

    p = sub.add_parser("evaluate", help="closed-loop evaluation on test scenes")
    p.add_argument("--model", default=None, help="policy (default: the shipped one)")
    p.add_argument("--episodes", type=positive_int, default=100, metavar="N")
    p.add_argument("--seed", type=seed_arg, default=TEST_SEED_START, metavar="S")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (resumable)")
    workers_arg(p)
    no_progress_arg(p)
    p.add_argument(
        "--mode",
        choices=("cl", "gt"),
        default="cl",
        help="cl: the policy gets the simulated state; gt: the demonstration's states",
    )
    _perception_args(p)
    p.add_argument(
        "--illumination", action="store_true", help="scenes under the held-out lighting range"
    )
    p.add_argument("--push", action="store_true", help="push the arm at 30%% of its way to the cup")
    p.add_argument(
        "--heldout-words", action="store_true", help="sentences use the held-out synonyms"
    )
    p.add_argument(
        "--tasks",
        default=None,
        metavar="FILE.jsonl",
        help="episodes one per line: seed, optional cup, bowl, quantity, pick_text, pour_text "
        "(replaces --seed and --episodes)",
    )
    p.add_argument("--video", action="store_true", help="write DIR/videos/<episode>.mp4")
    p.add_argument(
        "--grounding",
        choices=("instruction", "check", "off"),
        default="instruction",
        help="instruction (default): refuse sentences that fit no object or several, the "
        "policy reads the grounded target's description; check: refuse, the policy reads "
        "the sentence; off: no grounding (the paper's protocol)",
    )
    p.add_argument(
        "--validation",
        action="store_true",
        help="allow validation seeds (900000-999999) for model selection",
    )
    p.add_argument(
        "--no-expert-filter",
        action="store_true",
        help="do not skip seeds whose expert demonstration fails",
    )
    add_policy_spec_args(p)
    add_backend_args(p)
    add_device_arg(p)
    p.set_defaults(func=cmd_evaluate)

    add_data_parsers(sub)

    add_pipeline_parsers(sub)
    add_ground_parsers(sub)
    add_serve_parsers(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.quiet and hasattr(args, "no_progress"):
        args.no_progress = True
    _configure_logging(args.verbose, args.quiet)
    try:
        return int(args.func(args))
    except LangPolicyError as err:
        print(f"langpolicy {args.command}: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # an output path under a file, a full disk, no permission
        print(f"langpolicy {args.command}: error: {_os_error(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:  # Ctrl-C: one line, what was kept if the command says
        detail = f"; {err}" if str(err) else ""
        print(f"\nlangpolicy {args.command}: interrupted{detail}", file=sys.stderr)
        return 130


def _os_error(err: OSError) -> str:
    """'cannot write PATH: reason' from an OSError, naming both paths of a two-path one."""
    reason = err.strerror or str(err)
    paths = [p for p in (err.filename, err.filename2) if p is not None]
    return f"{reason}: {' -> '.join(str(p) for p in paths)}" if paths else reason


def _configure_logging(verbose: int, quiet: bool) -> None:
    """The package's log lines ("... loading the policy") on stderr: INFO by default, -q
    WARNING, -v DEBUG; set up afresh on every main() (tests call it many times)."""
    log = logging.getLogger("langpolicy")
    for h in [h for h in log.handlers if getattr(h, "langpolicy_cli", False)]:
        log.removeHandler(h)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("... %(message)s"))
    handler.langpolicy_cli = True  # type: ignore[attr-defined]
    log.addHandler(handler)
    log.setLevel(logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO)
    log.propagate = False


if __name__ == "__main__":
    sys.exit(main())
