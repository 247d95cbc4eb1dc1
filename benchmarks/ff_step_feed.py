"""What the FF-step ablation is fed: the robot's state (as shipped) or its own previous target.

Table 2's FF-step row (ours with an MLP f_step([h_t, e]) -> r_{t+1} in place of the motor
primitive) gets seq 0.00 where the paper's got 0.79. The released code fed its controller GRU
its own previous output in training (../shared/FINDINGS.md); ours feeds the robot's states,
which on our servos lag the commands the model is fitted to. This trains two arms on the same
data with the same seed and steps and scores them on the same test scenes:

* ``state``: the variant as registered (GRU input: the observed, perturbed robot state);
* ``own``: one change, the GRU input is the previous target: in training the expert's previous
  command (teacher-forced, with the same perturbation), at run time its own previous output
  (starting from the start state), so it generates its commands as the primitive does,
  without reading the lagging state back.

With --gt, arm ``state`` is also scored in GT mode (fed the demonstration's states), which tells
compounding closed-loop error from a model that cannot fit the steps at all.

    python benchmarks/ff_step_feed.py --data TRAIN VAL --out DIR [--episodes 200]
        [--steps 2000] [--seed 0] [--eval 20] [--gt] [--json out.json]

Training is in-process and resumable per arm (DIR/<arm>/); evaluations are cached per arm
and mode (DIR/<arm>/eval-<mode>/). Prints a table and ends with `name: value` lines.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

from langpolicy.policy import batch as K
from langpolicy.policy.augment import observed_states
from langpolicy.policy.base import ActOutput, check_state, smooth_gripper, step_targets
from langpolicy.policy.variants import ff_step
from langpolicy.provenance import stamped
from langpolicy.reproduce.scale import EVAL_SEED, SHIPPED_RECIPE
from small_training import training_parser

ARMS = ("state", "own")


class OwnOutputFFStep(ff_step.FFStepPolicy):
    """FFStepPolicy whose GRU reads its previous target instead of the robot's state."""

    _prev: np.ndarray | None = None
    calls = 0
    """act() calls in this process: proves the evaluation ran this class, not the parent."""

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        g = self.config.gripper_smoothing
        r = self.normalizer(smooth_gripper(batch[K.STATES], g))
        y = step_targets(batch, r, self.normalizer, self.config.target, g)  # y_0 = r_0
        noise = observed_states(batch, r, self.normalizer, g) - r  # the same perturbation
        # the parent's GRU reads OBSERVED_STATES (raw units, smoothed and normalized again:
        # the gripper channel is smoothed twice, a small extra blur of the input only) and
        # its targets come from STATES / COMMANDS, untouched
        fed = {**batch, K.OBSERVED_STATES: self.normalizer.inverse(y + noise)}
        return super().forward(fed)

    @torch.no_grad()
    def reset(self, features: Any, candidate_mask: Any, sentence: str, state: Any,
              choice: int | None = None) -> np.ndarray:  # fmt: skip
        self._prev = None
        return super().reset(features, candidate_mask, sentence, state, choice)

    @torch.no_grad()
    def act(self, state: np.ndarray, horizon: int = 20) -> ActOutput:
        OwnOutputFFStep.calls += 1
        fed = check_state(state) if self._prev is None else self._prev
        out = super().act(np.asarray(fed, dtype=np.float64), horizon)
        self._prev = out.target.copy()
        return out


@contextlib.contextmanager
def patched(arm: str) -> Iterator[None]:
    """Make build_policy/load_policy build OwnOutputFFStep for variant ff-step (arm own)."""
    if arm != "own":
        yield
        return
    original = ff_step.FFStepPolicy
    ff_step.FFStepPolicy = OwnOutputFFStep  # type: ignore[misc]
    try:
        yield
    finally:
        ff_step.FFStepPolicy = original  # type: ignore[misc]


def train_arm(arm: str, out: Path, train: list[Any], val: list[Any], steps: int,
              seed: int) -> Path:  # fmt: skip
    from dataclasses import replace

    from langpolicy.reproduce.runs import TrainSpec
    from langpolicy.train import Trainer

    run = out / arm
    best = run / "best.safetensors"
    if (run / "done").is_file():
        return best
    spec = TrainSpec(replace(SHIPPED_RECIPE, variant="ff-step"), steps)
    cfg = replace(spec.train_config(), seed=seed, eval_every=250, checkpoint_every=250)
    with patched(arm):
        trainer = Trainer(cfg, train, val, run, log=print, progress=False)
        if (run / "last.safetensors").is_file() and (run / "state.pt").is_file():
            trainer.resume()
        trainer.run()
        if not best.is_file():
            trainer.save("best")
    (run / "done").write_text(
        json.dumps(stamped({"step": trainer.step, "best_val": trainer.best_val}))
    )
    return best


def evaluate_arm(arm: str, model: Path, mode: str, episodes: int) -> dict[str, Any]:
    from langpolicy.evaluate.evaluate import evaluate_seeds

    cache = model.parent / f"eval-{mode}" / "metrics.json"
    if cache.is_file():
        out: dict[str, Any] = json.loads(cache.read_text())
        return out
    with patched(arm):  # workers=1 runs in this process, so the patch holds
        result = evaluate_seeds(model, EVAL_SEED, episodes, workers=1, perception="oracle",
                                mode=mode, progress=False)  # fmt: skip
    if arm == "own" and OwnOutputFFStep.calls == 0:
        raise RuntimeError("the evaluation did not run OwnOutputFFStep (not in-process?)")
    metrics: dict[str, Any] = result["metrics"]
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(stamped(metrics), indent=2))  # metrics has its own too
    return metrics


def main() -> None:
    from langpolicy.reproduce.runs import first_episodes
    from langpolicy.train import load_samples

    ap = training_parser(__doc__)
    ap.add_argument("--eval", type=int, default=20)
    ap.add_argument("--gt", action="store_true", help="also score arm state in GT mode")
    args = ap.parse_args()
    torch.set_num_threads(1)
    out = Path(args.out)
    train = first_episodes(load_samples([args.data[0]], "train"), args.episodes)
    val = load_samples([args.data[1]], "validation")
    models = {arm: train_arm(arm, out, train, val, args.steps, args.seed) for arm in ARMS}
    rows: list[dict[str, Any]] = []
    for arm, mode in (("state", "cl"), ("own", "cl"), *((("state", "gt"),) if args.gt else ())):
        m = evaluate_arm(arm, models[arm], mode, args.eval)
        rows.append({"arm": arm, "mode": mode, "n": m["n"], "pick": m["pick"]["rate"],
                     "pour": m["pour"]["rate"], "seq": m["seq"]["rate"],
                     "mae_pick": m["mae"]["pick"], "dst_pick": m["dst"]["pick"]})  # fmt: skip
        print(f"evaluated {arm} {mode}: seq {m['seq']['rate']:.2f}", flush=True)
    print(f"{'arm':6} {'mode':4} {'n':>3} {'pick':>5} {'pour':>5} {'seq':>5} "
          f"{'MAE pick':>8} {'Dst pick':>8}")  # fmt: skip
    for r in rows:
        print(f"{r['arm']:6} {r['mode']:4} {r['n']:3d} {r['pick']:5.2f} {r['pour']:5.2f} "
              f"{r['seq']:5.2f} {r['mae_pick'] or float('nan'):8.3f} "
              f"{r['dst_pick'] or float('nan'):8.1f}")  # fmt: skip
    payload = stamped({"args": vars(args), "samples": len(train), "rows": rows})
    if args.json:
        Path(args.json).write_text(json.dumps(payload, indent=2) + "\n")
    for r in rows:
        print(f"{r['arm']}_{r['mode']}_seq: {r['seq']:.2f}")
        print(f"{r['arm']}_{r['mode']}_pick: {r['pick']:.2f}")


if __name__ == "__main__":
    main()
