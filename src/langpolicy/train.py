"""One readable training loop for the language-conditioned policy (resumable, logged)."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from langpolicy import distributed as D
from langpolicy.device import resolve_device
from langpolicy.errors import InvalidInputError
from langpolicy.policy import batch as K
from langpolicy.policy.augment import StateNoise, perturb_states, word_offsets
from langpolicy.policy.base import PolicyModule
from langpolicy.policy.checkpoint import (
    RUNTIME_SETTINGS,
    load_training_checkpoint,
    save_policy,
    save_training_checkpoint,
)
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.language import WordTable
from langpolicy.policy.losses import sample_loss_steps
from langpolicy.policy.member import load_member
from langpolicy.policy.variants import build_policy
from langpolicy.train_config import TrainConfig as TrainConfig  # re-exported: the recipe

Sample = dict[str, Any]
"""One sub-task sample (langpolicy.data.dataset items): states (T, 7), sentence, F (C, 5),
candidate_mask (C,), attention_label (int; -1 if the target matched no candidate)."""


def collate(samples: Sequence[Sample], words: WordTable) -> dict[str, torch.Tensor]:
    """Pad a list of samples into a policy batch (keys and shapes: langpolicy.policy.batch)."""
    b = len(samples)
    lengths = torch.tensor([len(s["states"]) for s in samples])
    t_max = int(lengths.max())
    states = torch.zeros(b, t_max, 7)
    for i, s in enumerate(samples):
        x = torch.as_tensor(np.asarray(s["states"]), dtype=torch.float32)
        states[i, : len(x)] = x
        states[i, len(x) :] = x[-1]  # edge padding keeps the smoothing and targets sane
    ids, wmask = words.ids([s["sentence"] for s in samples])
    batch = {
        K.WORD_IDS: ids,
        K.WORD_MASK: wmask,
        K.FEATURES: torch.as_tensor(np.stack([s["F"] for s in samples]), dtype=torch.float32),
        K.CANDIDATE_MASK: torch.as_tensor(np.stack([s["candidate_mask"] for s in samples])),
        K.ATTENTION_LABEL: torch.tensor([int(s["attention_label"]) for s in samples]),
        K.STATES: states,
        K.MASK: torch.arange(t_max).unsqueeze(0) < lengths.unsqueeze(1),
        K.LENGTH: lengths,
    }
    if all("commands" in s for s in samples):
        commands = torch.zeros(b, t_max, 7)
        for i, s in enumerate(samples):
            x = torch.as_tensor(np.asarray(s["commands"]), dtype=torch.float32)
            commands[i, : len(x)] = x
            commands[i, len(x) :] = x[-1]
        batch[K.COMMANDS] = commands
    return batch


def training_vocabulary(sentences: Sequence[str]) -> list[str]:
    """Every word of the training sentences (the table's rows)."""
    from langpolicy.lang.tokenize import tokenize

    return sorted({w for s in sentences for w in tokenize(s)})


class Trainer:
    """Owns the model, optimizer and data order; `run()` trains to `steps` or the budget."""

    def __init__(
        self,
        cfg: TrainConfig,
        train: Sequence[Sample] | Dataset[Sample],
        validation: Sequence[Sample] | Dataset[Sample] | None,
        out: str | Path,
        glove_path: str | None = None,
        log: Callable[[str], None] = print,
        extra: dict[str, Any] | None = None,
        progress: bool = True,
        device: str = "cpu",
    ) -> None:
        self.cfg, self.train_set, self.val_set = cfg, train, validation
        self.device = resolve_device(device)
        self.ranks = D.from_env(self.device)  # a torchrun launch: this process is one rank
        self.is_main = self.ranks is None or self.ranks.is_main
        self.progress = progress and self.is_main
        self.extra = dict(extra or {})
        self.out = Path(out)
        self.log = log
        _check_out(self.out)
        self.out.mkdir(parents=True, exist_ok=True)
        samples = [train[i] for i in range(len(train))]  # type: ignore[arg-type]
        if not samples:
            raise InvalidInputError("the training set is empty")
        sentences = [s["sentence"] for s in samples]
        vocab = training_vocabulary(sentences)
        if cfg.init:  # fine-tuning: the model, its words and normalizer are the init's
            self.policy, self.cfg = initial_policy(cfg, vocab)
            self.policy.set_sentence_bank([*self.policy.bank.sentences, *sentences])
        else:
            # the initial weights come from cfg.seed alone; the caller's global torch RNG is
            # left as it was (every later draw of training uses self._gen)
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(cfg.seed)
                words = WordTable.build(cfg.policy.encoder, vocab, glove_path)
                self.policy = build_policy(cfg.policy, words)  # cfg.policy.variant picks it
            self.policy.set_sentence_bank(sentences)  # saved with it
            self.policy.normalizer.fit(np.concatenate([np.asarray(s["states"]) for s in samples]))
        cfg = self.cfg
        if cfg.word_noise > 0 and not self.policy.reads_word_noise:
            raise InvalidInputError(
                f"word_noise={cfg.word_noise}: variant {cfg.policy.variant!r} does not read word "
                "vectors through the semantic model; set word_noise=0"
            )
        self.policy.to(self.device)
        self._model = self.policy if self.ranks is None else D.wrap(self.policy, self.device)
        self._samples = samples
        self.opt = torch.optim.Adam(
            [p for p in self.policy.parameters() if p.requires_grad],
            lr=cfg.lr,
            weight_decay=cfg.weight_decay,
        )
        self.step = 0
        self.best_val = math.inf
        self.history: list[dict[str, float]] = []
        self._gen = torch.Generator().manual_seed(cfg.seed)
        self._order = torch.randperm(len(samples), generator=self._gen)
        self._cursor = 0

    # --- state -----------------------------------------------------------------------
    def _lr(self) -> float:
        c = self.cfg
        progress = min(self.step / c.steps, 1.0)
        return c.lr * (
            c.lr_min_fraction + (1 - c.lr_min_fraction) * 0.5 * (1 + math.cos(math.pi * progress))
        )

    def save(self, name: str = "last") -> None:
        if not self.is_main:  # DDP: rank 0 alone writes (every rank holds the same weights)
            return
        extra = {
            **self.extra,
            "step": self.step,
            "best_val": self.best_val,
            "train": self.cfg.to_dict(),
        }
        if name != "last":
            save_policy(self.policy, self.out / f"{name}.safetensors", extra)
            return
        state = {
            "step": torch.tensor(self.step),
            "best_val": torch.tensor(self.best_val),
            "optimizer": self.opt.state_dict(),
            # the global generator: kept for state files read by versions that restored
            # it; training draws only from data_gen
            "rng_torch": torch.get_rng_state(),
            "data_gen": self._gen.get_state(),
            "order": self._order,
            "cursor": torch.tensor(self._cursor),
        }
        # weights, state and history as one unit: a reader sees the old trio or the new one
        save_training_checkpoint(self.out, self.policy, extra, state, self.history)

    def resume(self) -> None:
        """Continue exactly where `last` stopped: weights, optimizer, RNG and data order
        (refused when last.safetensors and state.pt are not of one save)."""
        saved, state = load_training_checkpoint(self.out, expect=self.cfg.policy)
        self.policy.load_state_dict(saved.state_dict())
        self.opt.load_state_dict(state["optimizer"])
        self._gen.set_state(state["data_gen"])
        self._order = state["order"]
        self._cursor = int(state["cursor"])
        self.step = int(state["step"])
        self.best_val = float(state["best_val"])
        hist = self.out / "history.json"
        self.history = json.loads(hist.read_text()) if hist.is_file() else []

    # --- loop ------------------------------------------------------------------------
    def _next_batch(self) -> dict[str, torch.Tensor]:
        n, bs = len(self._samples), self.cfg.batch_size
        if self._cursor + bs > n:  # new epoch, new order
            self._order = torch.randperm(n, generator=self._gen)
            self._cursor = 0
        idx = self._order[self._cursor : self._cursor + bs].tolist()
        self._cursor += bs
        batch = collate([self._samples[i] for i in idx], self.policy.words)
        noise = StateNoise(self.cfg.state_noise, self.cfg.state_noise_walk)
        if noise.active:  # drawn from the data generator, so --resume repeats it exactly
            batch[K.OBSERVED_STATES] = perturb_states(batch[K.STATES], noise, self._gen)
        if self.cfg.word_noise > 0:  # from the data generator too: --resume repeats it
            table = self.policy.words.embedding.weight.detach()[1:].cpu()  # (N, d), 0 = padding
            batch[K.WORD_NOISE] = word_offsets(
                batch[K.WORD_MASK], table, self.cfg.word_noise, self._gen
            )
        if self.cfg.loss_steps > 0:
            batch[K.LOSS_STEPS] = sample_loss_steps(batch[K.LENGTH], self.cfg.loss_steps, self._gen)
        # drawn on the CPU from the data generator (the same on every device), then moved
        return {k: v.to(self.device) for k, v in batch.items()}

    @torch.no_grad()
    def validate(self) -> dict[str, float]:
        if self.val_set is None or len(self.val_set) == 0:  # type: ignore[arg-type]
            return {}
        self.policy.eval()
        loader = DataLoader(
            self.val_set,  # type: ignore[arg-type]
            batch_size=64,
            shuffle=False,
            collate_fn=lambda s: collate(s, self.policy.words),
        )
        totals: dict[str, float] = {}
        count = 0
        for batch in loader:
            batch = {k: v.to(self.device) for k, v in batch.items()}
            _, info = self.policy(batch)
            nb = int(batch[K.LENGTH].shape[0])
            for k, v in info.items():
                totals[k] = totals.get(k, 0.0) + v * nb
            count += nb
        self.policy.train()
        return {k: v / count for k, v in totals.items()}

    def run(self, until: int | None = None) -> dict[str, float]:
        """Train to `cfg.steps` (or stop early at step `until`, as an interruption would)."""
        from torch.utils.tensorboard import SummaryWriter
        from tqdm import tqdm

        cfg = self.cfg
        torch.set_num_threads(cfg.threads)
        writer = SummaryWriter(str(self.out / "tb")) if self.is_main else None
        start = time.perf_counter()
        bar = tqdm(
            total=cfg.steps, initial=self.step, desc="train", unit="step", disable=not self.progress
        )
        self.policy.train()
        info: Mapping[str, float] = {}
        stop = cfg.steps if until is None else min(until, cfg.steps)
        while self.step < stop:
            for g in self.opt.param_groups:
                g["lr"] = self._lr()
            loss, info = self._loss(self._next_batch())
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.policy.parameters(), cfg.grad_clip)
            self.opt.step()
            self.step += 1
            bar.update(1)
            if self.step % cfg.log_every == 0 and writer is not None:
                for k, v in info.items():
                    writer.add_scalar(f"train/{k}", v, self.step)
                bar.set_postfix(loss=f"{info['loss']:.4f}", att=f"{info['attention_accuracy']:.2f}")
            if self.step % cfg.eval_every == 0 or self.step == cfg.steps:
                val = self.validate() if self.is_main else {}
                for k, v in val.items():
                    if writer is not None:
                        writer.add_scalar(f"val/{k}", v, self.step)
                row = {
                    "step": self.step,
                    "wall_s": time.perf_counter() - start,
                    **{f"train_{k}": v for k, v in info.items()},
                    **{f"val_{k}": v for k, v in val.items()},
                }
                self.history.append(row)
                if val and val["loss"] < self.best_val:
                    self.best_val = val["loss"]
                    self.save("best")
            if self.step % cfg.checkpoint_every == 0 or self.step in (cfg.steps, stop):
                self.save("last")
            if cfg.snapshot_every and self.step % cfg.snapshot_every == 0:
                self.save(f"step-{self.step:06d}")
            if cfg.budget_minutes and self._over_budget(start):
                self.save("last")
                self.log(f"stopped at step {self.step}: budget of {cfg.budget_minutes} min used")
                break
        bar.close()
        if writer is not None:
            writer.close()
        if self.is_main and not (self.out / "best.safetensors").is_file():
            self.save("best")
        D.barrier()  # the others wait until rank 0 has written
        return dict(info)

    def _loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, Mapping[str, float]]:
        """The step's loss: the whole batch here, or this rank's slice of it under DDP."""
        if self.ranks is None:
            return self._model(batch)
        return D.sharded_loss(self._model, batch, self.ranks)

    def _over_budget(self, start: float) -> bool:
        over = time.perf_counter() - start > 60 * self.cfg.budget_minutes
        return over if self.ranks is None else D.any_rank(over)  # one decision for all ranks


def initial_policy(cfg: TrainConfig, vocabulary: Sequence[str]) -> tuple[PolicyModule, TrainConfig]:
    """The trained policy that `cfg.init` names, ready to train on, and `cfg` with its model
    config (run-time settings included). policy.* settings that the command gives must be
    the init's, since the weights are of that model."""
    policy = load_member(cfg.init)
    if cfg.policy != PolicyConfig():
        given, have = cfg.policy.to_dict(), policy.config.to_dict()
        differ = sorted(k for k in given if k not in RUNTIME_SETTINGS and given[k] != have[k])
        if differ:
            raise InvalidInputError(
                f"init={cfg.init} is a model with "
                + ", ".join(f"policy.{k}={have[k]!r}" for k in differ)
                + f"; the settings given say {', '.join(f'{given[k]!r}' for k in differ)} "
                "(leave policy.* out when fine-tuning, or give the init's)"
            )
    policy.words.extend(vocabulary)  # MiniLM only; other encoders mask words they lack
    policy.train()
    return policy, replace(cfg, policy=policy.config)


def _check_out(out: str | Path) -> None:
    if Path(out).exists() and not Path(out).is_dir():
        raise InvalidInputError(f"--out {out} exists and is not a directory")


def step_limits(samples: Sequence[Sample]) -> dict[str, int]:
    """1.5x the longest training demonstration of each sub-task (the evaluation's limits)."""
    out: dict[str, int] = {}
    for name in ("pick", "pour"):
        lengths = [len(s["states"]) for s in samples if s.get("subtask") == name]
        if lengths:
            out[f"max_{name}_steps"] = math.ceil(1.5 * max(lengths))
    return out


def load_samples(
    dirs: Sequence[str | Path], split: str | None, candidates: str = "oracle"
) -> list[Sample]:
    """All sub-task samples of one split from one or more dataset directories."""
    from langpolicy.data.dataset import DatasetConfig, DemonstrationDataset

    out: list[Sample] = []
    for d in dirs:
        ds = DemonstrationDataset(d, DatasetConfig(split=split, candidates=candidates))
        out.extend(ds[i] for i in range(len(ds)))
    return out


def train_on_dataset(
    data: Sequence[str | Path],
    out: str | Path,
    cfg: TrainConfig,
    *,
    val_data: Sequence[str | Path] = (),
    resume: bool = False,
    glove_path: str | None = None,
    progress: bool = True,
    device: str = "cpu",
) -> Trainer:
    """Train on the train split of dataset directories; validate on the validation split of
    `val_data` (or of `data` when none is given). Train and validation never share a scene:
    their seeds come from disjoint ranges (langpolicy.sim.seeds). Under torchrun, each
    process is one rank of data-parallel training (langpolicy.distributed)."""
    _check_out(out)  # before any work
    resolve_device(device)
    train_samples = load_samples(data, "train", cfg.candidates)
    val_samples = load_samples(val_data or data, "validation", cfg.candidates)
    if not train_samples:
        raise InvalidInputError(f"no training samples (train split) in {list(map(str, data))}")
    extra = {"data": [str(Path(d).resolve()) for d in data], **step_limits(train_samples)}
    trainer = Trainer(
        cfg,
        train_samples,
        val_samples or None,
        out,
        glove_path,
        extra=extra,
        progress=progress,
        device=device,
    )
    if resume:
        trainer.resume()
    trainer.run()
    return trainer


if __name__ == "__main__":  # torchrun --nproc-per-node N -m langpolicy.train <policy train args>
    import sys

    from langpolicy.cli import main  # the command line's parsing, for the launched ranks

    sys.exit(main(["policy", "train", *sys.argv[1:]]))
