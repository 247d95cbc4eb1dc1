"""Evaluate a policy over many scenes in closed loop, in parallel; write the metrics."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from tqdm import tqdm

from langpolicy.errors import InvalidInputError, unknown
from langpolicy.evaluate.metrics import joint_mae, summarize
from langpolicy.evaluate.tasks import TaskSpec, resolve

MODES: Final[tuple[str, ...]] = ("cl", "gt")
__all__ = ["EvalSettings", "evaluate_seeds", "print_table", "summarize", "write_results"]


@dataclass(frozen=True)
class EvalSettings:
    """How every episode of an evaluation runs."""

    model: str
    perception: str = "oracle"
    detector: str | None = None
    mode: str = "cl"
    """"cl": the policy gets the simulated state; "gt": the demonstration's recorded states."""
    heldout_words: bool = False
    illumination: bool = False
    push: bool = False
    expert_filter: bool = True
    """Skip seeds whose expert demonstration fails (they are counted)."""
    expert: bool = True
    """Run the expert's demonstration of each task (MAE, GT mode) even without the filter."""
    video_dir: str | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise unknown("mode", self.mode, MODES)
        if self.mode == "gt" and not self.expert_filter:
            raise InvalidInputError(
                "--mode gt feeds the expert demonstration's states, so it needs seeds whose "
                "demonstration succeeds; drop --no-expert-filter"
            )


@dataclass(frozen=True)
class EpisodeItem:
    index: int
    spec: TaskSpec
    name: str


class _Evaluator:
    """One process's policy, runner config and perception; runs one episode per call."""

    def __init__(self, settings: EvalSettings) -> None:
        from langpolicy.evaluate.runner import RunnerConfig
        from langpolicy.policy.checkpoint import extra_info, load_policy
        from langpolicy.sim.variation import Push

        self.settings = settings
        self.policy = load_policy(settings.model)
        extra = extra_info(settings.model)
        self.cfg = RunnerConfig(
            max_pick_steps=int(extra.get("max_pick_steps", 250)),
            max_pour_steps=int(extra.get("max_pour_steps", 320)),
            lighting="heldout" if settings.illumination else None,
            push=Push() if settings.push else None,
        )

    def run(self, item: EpisodeItem) -> dict[str, Any]:
        from langpolicy.evaluate.perception import make_perception
        from langpolicy.evaluate.runner import STREAM_EVAL_ORDER, run_episode
        from langpolicy.expert.rollout import run_expert
        from langpolicy.sim.seeds import stream
        from langpolicy.viz.video import EpisodeFilm

        s = self.settings
        task = resolve(item.spec, s.heldout_words)
        seed = task.scene.seed
        demo = None
        if s.expert or s.expert_filter or s.mode == "gt":
            demo = run_expert(task.scene, record_images=False)
            if s.expert_filter and not demo.success:
                return {"index": item.index, "seed": seed, "skipped": True}
        perception = make_perception(s.perception, stream(seed, STREAM_EVAL_ORDER), s.detector)
        film = (
            EpisodeFilm({"pick": task.pick_text, "pour": task.pour_text}) if s.video_dir else None
        )
        gt = (
            None
            if s.mode == "cl" or demo is None
            else {"pick": demo.pick.states, "pour": demo.pour.states}
        )
        outcome = run_episode(
            self.policy,
            task.scene,
            perception,
            pick_text=task.pick_text,
            pour_text=task.pour_text,
            cfg=self.cfg,
            observer=film,
            gt_states=gt,
        )
        mae: dict[str, float | None] = {"pick": None, "pour": None}
        if demo is not None and demo.success:
            mae["pick"] = joint_mae(outcome.pick.states, demo.pick.states)
            if outcome.pour is not None:
                mae["pour"] = joint_mae(outcome.pour.states, demo.pour.states)
        record = outcome.to_json()
        record.update(
            index=item.index,
            perception=perception.name,
            pick_features=task.pick_features,
            pour_features=task.pour_features,
            expert_success=None if demo is None else demo.success,
            mae=mae,
        )
        if film is not None and s.video_dir is not None and film.frames:
            path = Path(s.video_dir) / f"{item.name}.mp4"
            film.write(path)
            record["video"] = str(path)
        return record


_PROCESS: _Evaluator | None = None


def _init_process(settings: EvalSettings) -> None:
    import torch

    global _PROCESS
    torch.set_num_threads(1)
    _PROCESS = _Evaluator(settings)


def _run_item(item: EpisodeItem) -> dict[str, Any]:
    assert _PROCESS is not None, "the pool initializer did not run"
    return _PROCESS.run(item)


@contextmanager
def _runner(settings: EvalSettings, workers: int) -> Iterator[Any]:
    """A function mapping items to records (unordered): in process, or on a spawn pool."""
    if workers == 1:
        local = _Evaluator(settings)
        yield lambda items: map(local.run, items)
        return
    os.environ.setdefault("MUJOCO_GL", "egl")
    ctx = mp.get_context("spawn")
    with ctx.Pool(workers, initializer=_init_process, initargs=(settings,)) as pool:
        yield lambda items: pool.imap_unordered(_run_item, items)


def evaluate_seeds(
    model: str | Path,
    start: int,
    episodes: int,
    *,
    workers: int = 1,
    perception: str = "oracle",
    detector: str | Path | None = None,
    mode: str = "cl",
    heldout_words: bool = False,
    illumination: bool = False,
    push: bool = False,
    allow_validation: bool = False,
    expert_filter: bool = True,
    expert: bool = True,
    tasks: Sequence[TaskSpec] | None = None,
    video_dir: str | Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Episodes on the first `episodes` seeds from `start` whose expert demonstration
    succeeds (skipped seeds are counted), or on the given `tasks` (one episode each, the
    same filter applies); test seeds only, unless `allow_validation` admits validation
    seeds for model selection. Returns {"metrics", "episodes"}."""
    settings = EvalSettings(
        str(model),
        perception,
        None if detector is None else str(detector),
        mode,
        heldout_words,
        illumination,
        push,
        expert_filter,
        expert,
        None if video_dir is None else str(video_dir),
    )
    if workers < 1 or episodes < 1:
        raise InvalidInputError(f"workers and episodes must be >= 1, got {workers}, {episodes}")
    seeds = [t.seed for t in tasks] if tasks is not None else [start]
    for seed in seeds:
        _check_seed(seed, allow_validation)
    if tasks is not None and not tasks:
        raise InvalidInputError("tasks is empty; give at least one episode")
    kept: list[dict[str, Any]] = []
    skipped: list[int] = []
    want_total = len(tasks) if tasks is not None else episodes
    bar = tqdm(total=want_total, desc="evaluate", unit="ep", disable=not progress)
    with _runner(settings, workers) as run_items:
        if tasks is not None:
            items = [EpisodeItem(i, t, f"{t.seed}-line{i + 1}") for i, t in enumerate(tasks)]
            results = _collect(run_items(items), bar, want_total)
            kept = [e for e in results if not e.get("skipped")]
            skipped = [int(e["seed"]) for e in results if e.get("skipped")]
        else:
            next_seed = start
            while len(kept) < episodes:
                want = episodes - len(kept)
                extra = want // 20 + 1 if expert_filter else 0
                batch = range(next_seed, next_seed + want + extra)
                next_seed = batch[-1] + 1
                items = [EpisodeItem(s - start, TaskSpec(s), str(s)) for s in batch]
                for e in _collect(run_items(items), bar, want):
                    if e.get("skipped"):
                        skipped.append(int(e["seed"]))
                    elif len(kept) < episodes:
                        kept.append(e)
    bar.close()
    metrics = summarize(kept)
    metrics["n_skipped"] = len(skipped)
    metrics["seeds"] = {"start": seeds[0] if tasks is None else None, "skipped": skipped}
    metrics["config"] = {
        k: v for k, v in vars(settings).items() if k not in ("model", "video_dir")
    } | {"model": str(model), "tasks": tasks is not None}
    return {"metrics": metrics, "episodes": kept}


def _collect(records: Iterator[dict[str, Any]], bar: Any, cap: int) -> list[dict[str, Any]]:
    """Every record, in item order; the bar counts the episodes kept (up to `cap`)."""
    out, done = [], 0
    for e in records:
        out.append(e)
        if not e.get("skipped") and done < cap:
            done += 1
            bar.update(1)
        else:
            bar.set_postfix(skipped=sum(bool(r.get("skipped")) for r in out))
    return sorted(out, key=lambda e: int(e["index"]))


def _check_seed(seed: int, allow_validation: bool) -> None:
    from langpolicy.constants import TEST_SEED_START, VALIDATION_SEED_START

    floor = VALIDATION_SEED_START if allow_validation else TEST_SEED_START
    if seed < floor:
        raise InvalidInputError(
            f"evaluation seeds must be >= {floor} ("
            + (
                "validation or test"
                if allow_validation
                else f"test; --validation admits {VALIDATION_SEED_START}..{TEST_SEED_START - 1}"
            )
            + f"), got {seed}: training data comes from lower seeds"
        )


def _num(value: float | None, fmt: str = ".3f") -> str:
    return "-" if value is None else format(value, fmt)


def print_table(m: dict[str, Any]) -> None:
    """The paper's Table 1 row (Pick Pour Seq Dtc PIn QDif MAE Dst, pour success by feature
    set), then the rates with their 95% CIs."""
    cols = ["Pick", "Pour", "Seq", "Dtc", "PIn", "QDif", "MAE", "Dst"]
    cols += [("None" if f == "none" else f) for f in m["by_features"]]
    values = [
        _num(m["pick"]["rate"], ".2f"),
        _num(m["pour"]["rate"], ".2f"),
        _num(m["seq"]["rate"], ".2f"),
        f"{_num(m['dtc']['pick'], '.2f')}/{_num(m['dtc']['pour'], '.2f')}",
        _num(m["pin"]["mean"], ".2f"),
        _num(m["qdif"]["rate"], ".2f"),
        f"{_num(m['mae']['pick'], '.2f')}/{_num(m['mae']['pour'], '.2f')}",
        f"{_num(m['dst']['pick'], '.1f')}/{_num(m['dst']['pour'], '.1f')}",
    ]
    values += [_num(v["rate"], ".2f") for v in m["by_features"].values()]
    widths = [max(len(c), len(v)) + 1 for c, v in zip(cols, values, strict=True)]
    print("".join(c.rjust(w) for c, w in zip(cols, widths, strict=True)))
    print("".join(v.rjust(w) for v, w in zip(values, widths, strict=True)))
    print("(Dtc, MAE in rad, Dst in cm: pick/pour; feature-set columns: pour success)")
    print(f"\n{'metric':<22}{'rate':>7}  {'95% CI':<15}{'n':>5}")
    for key in ("pick", "pour", "seq", "pour_given_pick", "qdif"):
        r = m[key]
        print(f"{key:<22}{r['rate']:>7.3f}  [{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}]   {r['n']:>5}")
    for key, label in (("dtc", "dtc"), ("attention_accuracy", "attention acc.")):
        print(f"{label:<22}pick {_num(m[key]['pick'])}  pour {_num(m[key]['pour'])}")
    for key, label in (("mae", "mae (rad)"), ("dst", "dst (cm)")):
        n = m[key]["n"]
        print(
            f"{label:<22}pick {_num(m[key]['pick'])} (n {n['pick']})  "
            f"pour {_num(m[key]['pour'])} (n {n['pour']})"
        )
    print(f"{'pin':<22}{_num(m['pin']['mean'])} (n {m['pin']['n']})")
    by = ", ".join(
        f"{k} {_num(v['rate'], '.2f')} (n {v['n']})" for k, v in m["by_features"].items()
    )
    print(f"{'pour by feature set':<22}{by}")
    print(
        f"skipped seeds {m.get('n_skipped', 0)}, blow-ups {m['n_blowup']}, "
        f"time-outs {m['n_timeout']}"
    )


def write_results(result: dict[str, Any], out: str | Path) -> None:
    """DIR/metrics.json and DIR/episodes.jsonl, written atomically."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    tmp = d / "metrics.json.tmp"
    tmp.write_text(json.dumps(result["metrics"], indent=2))
    tmp.replace(d / "metrics.json")
    tmp = d / "episodes.jsonl.tmp"
    tmp.write_text("".join(json.dumps(e) + "\n" for e in result["episodes"]))
    tmp.replace(d / "episodes.jsonl")
