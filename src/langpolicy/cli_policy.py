"""The `policy` subcommands (train, export, ensemble): wiring only, like langpolicy.cli."""

from __future__ import annotations

import argparse
import json
from typing import Any

from langpolicy.cli_args import positive_int
from langpolicy.cli_scale import add_device_arg
from langpolicy.lang.encoders import ENCODERS


def _rank_argv(args: argparse.Namespace) -> list[str]:
    """The `policy train` arguments each DDP process gets (all but --ddp)."""
    argv = ["--data", *args.data, "--out", args.out, "--encoder", args.encoder]
    argv += ["--device", args.device] + (["--resume"] if args.resume else [])
    if args.val_data:
        argv += ["--val-data", *args.val_data]
    if args.glove:
        argv += ["--glove", args.glove]
    return argv + (["--set", *args.set] if args.set else [])


def cmd_policy_train(args: argparse.Namespace) -> int:
    from langpolicy.policy.model import PolicyConfig
    from langpolicy.train import TrainConfig, train_on_dataset

    if args.ddp:
        from langpolicy.distributed import launch

        return launch(args.ddp, _rank_argv(args))
    cfg = TrainConfig(policy=PolicyConfig(encoder=args.encoder)).with_overrides(args.set or [])
    trainer = train_on_dataset(
        args.data,
        args.out,
        cfg,
        val_data=args.val_data or (),
        resume=args.resume,
        glove_path=args.glove,
        device=args.device,
    )
    if not trainer.is_main:
        return 0
    last = trainer.history[-1] if trainer.history else {}
    print(json.dumps({"step": trainer.step, "best_val_loss": trainer.best_val, **last}, indent=2))
    return 0


def cmd_policy_export(args: argparse.Namespace) -> int:
    from langpolicy.policy.checkpoint import export_policy

    given = {
        "phase_floor": args.phase_floor,
        "phase_ceiling": args.phase_ceiling,
        "snap_sentence": args.snap_sentence,
        "commit_attention": args.commit_attention,
    }
    runtime = {k: v for k, v in given.items() if v is not None}
    bank = None
    if args.sentence_bank:
        from langpolicy.data.dataset import dataset_sentences

        bank = dataset_sentences(args.sentence_bank)
    policy = export_policy(args.model, args.out, runtime, bank)
    c = policy.config
    print(
        f"wrote {args.out} (phase_floor {c.phase_floor}, phase_ceiling {c.phase_ceiling}, "
        f"snap_sentence {c.snap_sentence}, commit_attention {c.commit_attention}, "
        f"{len(policy.bank)} training sentences)"
    )
    return 0


def cmd_policy_ensemble(args: argparse.Namespace) -> int:
    from langpolicy.policy.checkpoint import ensemble_policies

    ensemble = ensemble_policies(args.models, args.out)
    print(f"wrote {args.out} (an ensemble of {len(ensemble.members)} policies)")
    return 0


def add_policy_parsers(sub: Any) -> None:
    """Add `policy train|export|ensemble` to the top-level subparsers."""
    p = sub.add_parser("policy", help="train the language-conditioned policy")
    psub = p.add_subparsers(dest="policy_command", required=True)
    q = psub.add_parser("train", help="train on dataset directories (resumable)")
    q.add_argument("--data", nargs="+", required=True, metavar="DIR")
    q.add_argument(
        "--val-data",
        nargs="*",
        default=None,
        metavar="DIR",
        help="validation datasets (default: the validation split of --data)",
    )
    q.add_argument("--out", required=True, metavar="RUN")
    q.add_argument("--encoder", default="minilm", choices=ENCODERS)
    q.add_argument("--glove", default=None, metavar="PATH", help="GloVe text file")
    q.add_argument(
        "--set",
        nargs="*",
        metavar="KEY=VALUE",
        help="config overrides, e.g. steps=4000 batch_size=64 policy.controller_hidden=32",
    )
    q.add_argument("--resume", action="store_true", help="continue RUN/last exactly")
    add_device_arg(q)
    q.add_argument(
        "--ddp",
        type=positive_int,
        default=None,
        metavar="N",
        help="data-parallel training in N processes of this machine (torchrun; "
        "see docs/scale.md); the global batch_size is split between them",
    )
    q.set_defaults(func=cmd_policy_train)
    q = psub.add_parser(
        "export", help="copy a trained policy (e.g. to ship it), changing run-time settings"
    )
    q.add_argument("model", metavar="MODEL", help="a trained .safetensors policy")
    q.add_argument("--out", required=True, metavar="PATH")
    q.add_argument(
        "--phase-floor",
        type=float,
        default=None,
        help="least phase progress per step, as a share of delta_phi (run time only)",
    )
    q.add_argument(
        "--phase-ceiling",
        type=float,
        default=None,
        help="most phase progress per step, as a share of delta_phi; 0: no limit (run time only)",
    )
    q.add_argument(
        "--snap-sentence",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="for a sentence with words never trained on, the controller reads the mean "
        "embedding of the nearest training sentences (run time only; needs the sentences)",
    )
    q.add_argument(
        "--commit-attention",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="the controller reads the most attended candidate alone, not the attention's "
        "blend of candidates (run time only)",
    )
    q.add_argument(
        "--sentence-bank",
        nargs="+",
        metavar="DATA_DIR",
        help="the training dataset(s) whose sentences the policy keeps (for --snap-sentence)",
    )
    q.set_defaults(func=cmd_policy_export)
    q = psub.add_parser(
        "ensemble",
        help="join trained policies into one file that acts with their mean target",
    )
    q.add_argument("models", nargs="+", metavar="MODEL", help="two or more trained policies")
    q.add_argument("--out", required=True, metavar="PATH")
    q.set_defaults(func=cmd_policy_ensemble)
