"""A behaviour-cloning policy written from scratch, scored on the benchmark like ours.

    langpolicy dataset export DATASET_DIR --format lerobot --out EXPORT_DIR
    python -m examples.bc_policy train EXPORT_DIR --out examples/weights/bc_policy.safetensors
    langpolicy evaluate --policy examples.bc_policy:make_policy --out runs/bc --grounding off

Model (about 0.1 M parameters):

* the sentence is a bag of words over the training sentences' words;
* a scorer MLP rates each candidate slot (class one-hot, box) against the words and the
  sub-task; its softmax is the attention, trained on the target's slot;
* a controller MLP maps (robot state, attended candidate, words, sub-task, time since the
  sub-task started) to the next joint targets + gripper command (the expert's command,
  normalized) and to the phase, 0 -> 1 over the demonstration; the sub-task is done at
  phase >= 0.95. Training adds noise to the input state (the targets stay the expert's),
  so that the policy learns to come back to the demonstrated path.

It learns from the LeRobot export of a dataset, read with pyarrow (frames, each
sub-task's sentence as its task, the candidates as `observation.environment_state`); only
`langpolicy.evaluate.protocol` (the contract) and `langpolicy.lang.tokenize` are used from
langpolicy.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from torch import nn

from langpolicy.evaluate.protocol import Action, Observation
from langpolicy.lang.tokenize import tokenize

WEIGHTS: Final[Path] = Path(__file__).resolve().parent / "weights" / "bc_policy.safetensors"
N_CLASSES: Final[int] = 23
"""Object classes: the candidates' first feature is class index / 22."""
PHASE_DONE: Final[float] = 0.95
TIME_SCALE: Final[float] = 200.0
"""Steps since the sub-task started, divided by this, are an input."""
STATE_NOISE: Final[float] = 0.02
"""Std (rad; gripper units) of the noise added to the input state in training."""


def slot_features(candidates: torch.Tensor) -> torch.Tensor:
    """(..., C, 5) [class / 22, box] -> (..., C, 27) [class one-hot, box]."""
    idx = (candidates[..., 0] * (N_CLASSES - 1)).round().long().clamp(0, N_CLASSES - 1)
    onehot = nn.functional.one_hot(idx, N_CLASSES).to(candidates.dtype)
    present = (candidates.abs().sum(-1, keepdim=True) > 0).to(candidates.dtype)
    return torch.cat([onehot * present, candidates[..., 1:]], dim=-1)


class BCModel(nn.Module):
    """Attention over candidates + an MLP controller; see the module docstring."""

    state_mean: torch.Tensor
    state_std: torch.Tensor

    def __init__(self, vocab: Sequence[str], hidden: int = 256) -> None:
        super().__init__()
        self.vocab = list(vocab)
        self.word_index = {w: i for i, w in enumerate(self.vocab)}
        v = len(self.vocab)
        self.scorer = nn.Sequential(nn.Linear(27 + v + 2, 64), nn.ReLU(), nn.Linear(64, 1))
        self.controller = nn.Sequential(
            nn.Linear(7 + 27 + v + 2 + 1, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, 8),
        )
        self.register_buffer("state_mean", torch.zeros(7))
        self.register_buffer("state_std", torch.ones(7))

    def words(self, sentences: Sequence[str]) -> torch.Tensor:
        """Bag of words (B, V); words outside the vocabulary are dropped."""
        out = torch.zeros(len(sentences), len(self.vocab))
        for b, text in enumerate(sentences):
            for w in tokenize(text):
                if w in self.word_index:
                    out[b, self.word_index[w]] = 1.0
        return out

    def attend(
        self, candidates: torch.Tensor, mask: torch.Tensor, bow: torch.Tensor, sub: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, C, 5), (B, C) bool, (B, V), (B, 2) -> attention logits (B, C), attended (B, 27)."""
        f = slot_features(candidates)
        ctx = torch.cat([bow, sub], -1).unsqueeze(1).expand(-1, f.shape[1], -1)
        logits = self.scorer(torch.cat([f, ctx], -1)).squeeze(-1)
        logits = logits.masked_fill(~mask, -1e9)
        return logits, (logits.softmax(-1).unsqueeze(-1) * f).sum(1)

    def forward(
        self,
        state: torch.Tensor,
        attended: torch.Tensor,
        bow: torch.Tensor,
        sub: torch.Tensor,
        t: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """-> (normalized next target (B, 7), phase logit (B,))."""
        s = (state - self.state_mean) / self.state_std
        out = self.controller(torch.cat([s, attended, bow, sub, t.unsqueeze(-1)], -1))
        return out[:, :7], out[:, 7]

    def target(self, normalized: torch.Tensor) -> torch.Tensor:
        return normalized * self.state_std + self.state_mean


class BCPolicy:
    """The BCModel behind the evaluation protocol (reset / act)."""

    def __init__(self, model: BCModel) -> None:
        self.model = model.eval()
        self.attention: dict[str, float] = {}
        self._ctx: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None
        self._k = 0

    @torch.no_grad()
    def reset(self, instruction: str, observation: Observation) -> None:
        bow = self.model.words([instruction])
        sub = nn.functional.one_hot(torch.tensor([observation["subtask"]]), 2).float()
        cand = torch.as_tensor(np.asarray(observation["candidates"], np.float32))[None]
        mask = torch.as_tensor(np.asarray(observation["candidate_mask"], bool))[None]
        logits, attended = self.model.attend(cand, mask, bow, sub)
        weights = logits.softmax(-1)[0]
        ids = observation["candidate_ids"]
        self.attention = {
            i: float(a) for i, a, m in zip(ids, weights, mask[0], strict=True) if bool(m)
        }
        self._ctx, self._k = (attended, bow, sub), 0

    @torch.no_grad()
    def act(self, observation: Observation) -> Action:
        if self._ctx is None:
            raise RuntimeError("act() before reset()")
        attended, bow, sub = self._ctx
        state = torch.as_tensor(np.asarray(observation["state"], np.float32))[None]
        t = torch.tensor([self._k / TIME_SCALE])
        normalized, phase = self.model(state, attended, bow, sub, t)
        self._k += 1
        target = self.model.target(normalized)[0].double().numpy()
        target[6] = float(np.clip(target[6], 0.0, 1.0))
        return Action(target, bool(torch.sigmoid(phase)[0] >= PHASE_DONE))


def save_model(model: BCModel, path: str | Path, info: Mapping[str, Any]) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    meta = {"vocab": json.dumps(model.vocab), "info": json.dumps(dict(info))}
    tensors = {k: v.contiguous() for k, v in model.state_dict().items()}
    save_file(tensors, str(path), metadata=meta)


def load_model(path: str | Path) -> BCModel:
    from safetensors import safe_open

    with safe_open(str(path), "pt") as fh:
        meta = fh.metadata()
    model = BCModel(json.loads(meta["vocab"]))
    model.load_state_dict(load_file(str(path)))
    return model


def make_policy(weights: str | None = None) -> BCPolicy:
    """The protocol factory: the trained weights (`weights`, default the committed file)."""
    path = Path(weights) if weights else WEIGHTS
    if not path.is_file():
        raise FileNotFoundError(
            f"no weights at {path}; train them: python -m examples.bc_policy train DATASET"
        )
    return BCPolicy(load_model(path))


# --- training ---------------------------------------------------------------------------
ENVIRONMENT_STATE: Final[str] = "observation.environment_state"
"""The export's candidates column: 6 slots x (class / 22, x0, y0, x1, y1), zeros unused."""


def _read_parquet(folder: Path) -> Any:
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = sorted(folder.glob("*/*.parquet"))
    if not files:
        raise FileNotFoundError(f"no parquet files under {folder}")
    return pa.concat_tables(pq.read_table(f) for f in files)


def load_samples(root: str | Path, split: str = "train", seed: int = 0) -> dict[str, Any]:
    """Every frame of every sub-task of one split of a LeRobot export, as flat arrays.

    `root` is what `langpolicy dataset export DATASET --format lerobot --out ROOT` wrote:
    frames in data/, each episode's split in meta/episodes, the sentences in
    meta/tasks.parquet. A sub-task is a run of frames with one episode_index and
    subtask_index. Its candidates (`observation.environment_state`) are put in a random
    slot order drawn from `seed`, since the stored order (the scene's) would tell the
    scorer where the target is."""
    import pyarrow.parquet as pq

    root = Path(root)
    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise FileNotFoundError(
            f"{root} is no LeRobot export (no meta/info.json); make one with "
            f"`langpolicy dataset export DATASET --format lerobot --out {root}`"
        )
    if ENVIRONMENT_STATE not in json.loads(info_path.read_text())["features"]:
        raise ValueError(f"{root} holds no {ENVIRONMENT_STATE}: export it again")
    split_of = dict(
        zip(*_read_parquet(root / "meta" / "episodes").select(["episode_index", "split"])
            .to_pydict().values(), strict=True)
    )  # fmt: skip
    tasks = pq.read_table(root / "meta" / "tasks.parquet").to_pydict()
    task_of = dict(zip(tasks["task_index"], tasks["task"], strict=True))
    table = _read_parquet(root / "data")
    col = {k: table.column(k).to_numpy() for k in ("episode_index", "subtask_index",
           "task_index", "target_candidate", "phase")}  # fmt: skip
    vec = {k: np.stack(table.column(k).to_numpy(zero_copy_only=False)).astype(np.float32)
           for k in ("observation.state", "action", ENVIRONMENT_STATE)}  # fmt: skip
    keep = np.array([split_of[int(e)] == split for e in col["episode_index"]])
    key = col["episode_index"] * 2 + col["subtask_index"]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    runs = [
        (lo, hi) for lo, hi in zip(starts, np.r_[starts[1:], len(key)], strict=True) if keep[lo]
    ]
    rng = np.random.default_rng(seed)
    cols: dict[str, list[Any]] = {k: [] for k in ("state", "target", "phase", "t", "item")}
    items: list[dict[str, Any]] = []
    for i, (lo, hi) in enumerate(runs):
        n = int(hi - lo)
        cols["state"].append(vec["observation.state"][lo:hi])
        cols["target"].append(vec["action"][lo:hi])
        cols["phase"].append(col["phase"][lo:hi].astype(np.float32))
        cols["t"].append(np.arange(n, dtype=np.float32) / TIME_SCALE)
        cols["item"].append(np.full(n, i))
        stored = vec[ENVIRONMENT_STATE][lo].reshape(6, 5)
        present = np.abs(stored).sum(-1) > 0
        order = np.r_[rng.permutation(np.flatnonzero(present)), np.flatnonzero(~present)]
        label = int(col["target_candidate"][lo])
        items.append(
            {
                "sentence": task_of[int(col["task_index"][lo])],
                "sub": int(col["subtask_index"][lo]),
                "F": stored[order],
                "mask": present[order],
                "label": int(np.flatnonzero(order == label)[0]) if label >= 0 else -1,
            }
        )
    if not items:
        raise ValueError(f"{root} holds no {split!r} episode")
    out: dict[str, Any] = {k: np.concatenate(v) for k, v in cols.items()}
    out["items"] = items
    return out


def train(
    root: str | Path, out: str | Path, steps: int = 3000, batch: int = 512, seed: int = 0
) -> dict[str, Any]:
    """Fit a BCModel on the training split of a LeRobot export; writes `out`; returns a
    summary."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    gen = torch.Generator().manual_seed(seed)
    data = load_samples(root, seed=seed)
    items = data["items"]
    vocab = sorted({w for it in items for w in tokenize(it["sentence"])})
    with torch.random.fork_rng():  # the initial weights from `seed`, the global state kept
        torch.manual_seed(seed)
        model = BCModel(vocab)
    state = torch.from_numpy(data["state"])
    model.state_mean.copy_(state.mean(0))
    model.state_std.copy_(state.std(0).clamp(min=1e-3))
    bow = model.words([it["sentence"] for it in items])  # (N_items, V)
    sub = nn.functional.one_hot(torch.tensor([it["sub"] for it in items]), 2).float()
    cand = torch.from_numpy(np.stack([it["F"] for it in items]))
    mask = torch.from_numpy(np.stack([it["mask"] for it in items]))
    label = torch.tensor([it["label"] for it in items])
    target = torch.from_numpy(data["target"])
    phase = torch.from_numpy(data["phase"])
    t = torch.from_numpy(data["t"])
    item_of = torch.from_numpy(data["item"]).long()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    losses: list[float] = []
    for _ in range(steps):
        idx = torch.randint(0, len(state), (batch,), generator=gen)
        it = item_of[idx]
        logits, attended = model.attend(cand[it], mask[it], bow[it], sub[it])
        noisy = state[idx] + STATE_NOISE * torch.randn(batch, 7, generator=gen)
        pred, phase_logit = model(noisy, attended, bow[it], sub[it], t[idx])
        goal = (target[idx] - model.state_mean) / model.state_std
        loss = (
            nn.functional.mse_loss(pred, goal)
            + nn.functional.binary_cross_entropy_with_logits(phase_logit, phase[idx])
            + nn.functional.cross_entropy(logits, label[it], ignore_index=-1)
        )
        opt.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        opt.step()
        losses.append(float(loss.detach()))
    summary = {
        "dataset": str(Path(root).resolve()),
        "sub_tasks": len(items),
        "frames": len(state),
        "steps": steps,
        "batch": batch,
        "seed": seed,
        "final_loss": float(np.mean(losses[-100:])),
        "wall_s": round(time.perf_counter() - t0, 1),
        "cpu_s": round(time.process_time() - cpu0, 1),
        "parameters": sum(p.numel() for p in model.parameters()),
    }
    save_model(model, out, summary)
    return summary


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m examples.bc_policy", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    q = sub.add_parser("train", help="fit the policy on a LeRobot export's train split")
    q.add_argument(
        "dataset", help="a LeRobot export (langpolicy dataset export DIR --format lerobot)"
    )
    q.add_argument("--out", default=str(WEIGHTS), help=f"weights file (default: {WEIGHTS})")
    q.add_argument("--steps", type=int, default=3000, help="optimizer steps (default: 3000)")
    q.add_argument("--seed", type=int, default=0, help="torch generator seed (default: 0)")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    summary = train(args.dataset, args.out, steps=args.steps, seed=args.seed)
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
