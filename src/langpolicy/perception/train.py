"""Training the detector from scratch on rendered images (resumable, logged)."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from langpolicy.device import resolve_device
from langpolicy.errors import InvalidInputError
from langpolicy.overrides import coerce_override, split_override
from langpolicy.perception.detector import Detector, load_detector, save_detector
from langpolicy.perception.images import FRAME_KINDS, ImageSet
from langpolicy.perception.network import DetectorNet, NetworkConfig
from langpolicy.perception.preprocess import from_stored
from langpolicy.perception.scoring import DetectionScores, score_image, summarize_scores
from langpolicy.perception.targets import (
    POSITIVE_RADIUS,
    check_positive_radius,
    decode,
    detection_loss,
    encode_targets,
)
from langpolicy.weights import load_state, save_state


@dataclass(frozen=True)
class DetectorTrainConfig:
    """Training recipe; every field can be overridden on the command line (--set k=v)."""

    steps: int = 3500
    batch_size: int = 32
    lr: float = 2e-3
    """AdamW with linear warm-up and cosine decay."""
    warmup: int = 150
    weight_decay: float = 1e-4
    eval_every: int = 500
    checkpoint_every: int = 250
    log_every: int = 25
    seed: int = 0
    threads: int = 2
    budget_minutes: float = 0.0
    """Stop after this much wall-clock training (0: no limit); resumable like any stop."""
    augment: bool = True
    """Photometric augmentation (image-space gain per image and channel, offset, noise): the
    renders only cover the training lights, a camera in use sees others."""
    arm_view_weight: float = 1.0
    """How often, relative to a start view, an image with the arm over the table (mid-pick,
    pour-start, perturbed) is drawn: the detector's misses are mostly objects the arm hides
    in part, and those views are a third of the default set. 1 draws every image once per epoch;
    otherwise each epoch draws len(set) images with replacement at these weights."""
    positive_radius: float = POSITIVE_RADIUS
    """Heatmap positives: the cells within this many cells of an object's centre along both
    axes (targets.POSITIVE_RADIUS); 0 gives the centre's cell alone, as the detector shipped
    before run4 was trained."""
    network: NetworkConfig = field(default_factory=NetworkConfig)

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "eval_every", "checkpoint_every", "log_every"):
            if getattr(self, name) < 1:
                raise InvalidInputError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.lr > 0:
            raise InvalidInputError(f"lr must be > 0, got {self.lr}")
        check_positive_radius(self.positive_radius)
        if not 0.0 < self.arm_view_weight <= 100.0:
            raise InvalidInputError(
                f"arm_view_weight must be in (0, 100], got {self.arm_view_weight}"
            )

    def with_overrides(self, pairs: Sequence[str]) -> DetectorTrainConfig:
        """Apply `key=value` overrides (training settings only)."""
        cfg = self
        valid = {f.name: f for f in fields(self) if f.name != "network"}
        for pair in pairs:
            key, raw = split_override(pair)
            if key not in valid:
                raise InvalidInputError(
                    f"unknown setting {key!r}; valid: {', '.join(sorted(valid))}"
                )
            cfg = replace(cfg, **{key: coerce_override(key, getattr(cfg, key), raw)})
        return cfg

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["network"] = self.network.to_dict()
        return d


def augment(x: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """Photometric jitter of a batch (B, 3, h, w) in [0, 1]: brightness 0.45-1.6x (log-uniform),
    channel gains 0.75-1.25, offset +-0.06, Gaussian noise sigma 0.02."""
    b = x.shape[0]
    u = torch.rand(b, 5, generator=gen)
    bright = torch.exp(math.log(0.45) + u[:, 0] * (math.log(1.6) - math.log(0.45)))
    chan = 0.75 + 0.5 * torch.rand(b, 3, generator=gen)
    gain = (bright[:, None] * chan).view(b, 3, 1, 1)
    offset = (u[:, 1] * 0.12 - 0.06).view(b, 1, 1, 1)
    noise = torch.randn(x.shape, generator=gen) * 0.02
    return (x * gain + offset + noise).clamp_(0.0, 1.0)


def make_batch(
    images: ImageSet,
    idx: Sequence[int],
    grid: tuple[int, int],
    positive_radius: float = POSITIVE_RADIUS,
) -> tuple[torch.Tensor, ...]:
    """Images (B, 3, h, w) and the targets heat (B, Hg, Wg), cls, size, offset."""
    targets = []
    for i in idx:
        keep = images.classes[i] >= 0
        boxes, classes = images.boxes[i][keep], images.classes[i][keep]
        targets.append(encode_targets(boxes, classes, grid, positive_radius))
    return (
        from_stored(images.images[list(idx)]),
        torch.from_numpy(np.stack([t.heat for t in targets])),
        torch.from_numpy(np.stack([t.cls for t in targets])),
        torch.from_numpy(np.stack([t.size for t in targets])),
        torch.from_numpy(np.stack([t.offset for t in targets])),
    )


def evaluate_image_set(detector: Detector, images: ImageSet, batch: int = 64) -> DetectionScores:
    """Detection rate, precision and recall of `detector` on stored images."""
    net = detector.net.eval()
    scores = []
    with torch.inference_mode():
        for s in range(0, len(images), batch):
            idx = list(range(s, min(s + batch, len(images))))
            dets = decode(net(from_stored(images.images[idx])), detector.decode_config)
            for i, d in zip(idx, dets, strict=True):
                keep = images.classes[i] >= 0
                scores.append(score_image(d, images.boxes[i][keep], images.classes[i][keep]))
    return summarize_scores(scores)


class DetectorTrainer:
    """Owns the network, optimizer and data order; `run()` trains to `steps` or the budget."""

    def __init__(
        self,
        cfg: DetectorTrainConfig,
        train: ImageSet,
        validation: ImageSet | None,
        out: str | Path,
        log: Callable[[str], None] = print,
        progress: bool = True,
        device: str = "cpu",
    ) -> None:
        if len(train) == 0:
            raise InvalidInputError("the detector's training image set is empty")
        self.cfg, self.train, self.val = cfg, train, validation
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.log = log
        self.progress = progress
        self.device = resolve_device(device)
        # the initial weights from cfg.seed alone; the caller's global torch RNG is kept
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed)
            self.net = DetectorNet(cfg.network).to(self.device)
        self.opt = torch.optim.AdamW(
            self.net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay
        )
        self.step = 0
        self.best = -1.0
        self.history: list[dict[str, float]] = []
        self._gen = torch.Generator().manual_seed(cfg.seed)
        self._order = self._epoch_order()
        self._cursor = 0
        self.train_seconds = 0.0

    def _lr(self) -> float:
        c = self.cfg
        if self.step < c.warmup:
            return c.lr * (self.step + 1) / c.warmup
        progress = min((self.step - c.warmup) / max(c.steps - c.warmup, 1), 1.0)
        return c.lr * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * progress)))

    def detector(self) -> Detector:
        return Detector(self.net)

    def save(self, name: str = "last", scores: DetectionScores | None = None) -> None:
        extra = {
            "step": self.step,
            "train_seconds": round(self.train_seconds, 1),
            "train_images": len(self.train),
            "train": self.cfg.to_dict(),
            **({"validation": scores.to_dict()} if scores else {}),
        }
        save_detector(self.detector(), self.out / f"{name}.safetensors", extra)
        self.net.train()
        if name == "last":
            state = {
                "step": torch.tensor(self.step),
                "best": torch.tensor(self.best),
                "train_seconds": torch.tensor(self.train_seconds),
                "optimizer": self.opt.state_dict(),
                # the global generator, kept so that state files stay readable by
                # versions that restored it; training draws only from data_gen
                # the global generator: kept for state files read by versions that restored
                # it; training draws only from data_gen
                "rng_torch": torch.get_rng_state(),
                "data_gen": self._gen.get_state(),
                "order": self._order,
                "cursor": torch.tensor(self._cursor),
            }
            save_state(self.out / "state.pt", state)
            tmp = self.out / "history.json.tmp"
            tmp.write_text(json.dumps(self.history))
            tmp.replace(self.out / "history.json")

    def resume(self) -> None:
        """Continue exactly where `last` stopped: weights, optimizer, RNG and data order."""
        saved = load_detector(self.out / "last.safetensors")
        if saved.config != self.cfg.network:
            raise InvalidInputError(
                f"{self.out} was trained with network {saved.config.to_dict()}, not "
                f"{self.cfg.network.to_dict()}"
            )
        self.net.load_state_dict(saved.net.state_dict())
        state = load_state(self.out / "state.pt")
        self.opt.load_state_dict(state["optimizer"])
        self._gen.set_state(state["data_gen"])
        self._order = state["order"]
        self._cursor = int(state["cursor"])
        self.step = int(state["step"])
        self.best = float(state["best"])
        self.train_seconds = float(state["train_seconds"])
        hist = self.out / "history.json"
        self.history = json.loads(hist.read_text()) if hist.is_file() else []

    def _epoch_order(self) -> torch.Tensor:
        """One epoch's image indices (N,): a permutation, or weighted draws (arm_view_weight)."""
        n = len(self.train)
        if self.cfg.arm_view_weight == 1.0:
            return torch.randperm(n, generator=self._gen)
        start = FRAME_KINDS.index("start")
        weights = torch.where(
            torch.from_numpy(self.train.kinds.astype(np.int64)) == start,
            1.0,
            self.cfg.arm_view_weight,
        )
        return torch.multinomial(weights, n, replacement=True, generator=self._gen)

    def _next_indices(self) -> list[int]:
        n, bs = len(self.train), min(self.cfg.batch_size, len(self.train))
        if self._cursor + bs > n:  # new epoch, new order
            self._order = self._epoch_order()
            self._cursor = 0
        idx = self._order[self._cursor : self._cursor + bs].tolist()
        self._cursor += bs
        return [int(i) for i in idx]

    def run(self, until: int | None = None) -> dict[str, float]:
        """Train to `cfg.steps` (or stop at step `until`, as an interruption would)."""
        from torch.utils.tensorboard import SummaryWriter
        from tqdm import tqdm

        cfg = self.cfg
        torch.set_num_threads(cfg.threads)
        writer = SummaryWriter(str(self.out / "tb"))
        bar = tqdm(
            total=cfg.steps,
            initial=self.step,
            desc="detector",
            unit="step",
            disable=not self.progress,
        )
        stop = cfg.steps if until is None else min(until, cfg.steps)
        info: dict[str, float] = {}
        self.net.train()
        session_start = time.perf_counter()
        while self.step < stop:
            t0 = time.perf_counter()
            for g in self.opt.param_groups:
                g["lr"] = self._lr()
            x, heat, cls, size, offset = make_batch(
                self.train, self._next_indices(), cfg.network.grid, cfg.positive_radius
            )
            if cfg.augment:
                x = augment(x, self._gen)
            x, heat, cls, size, offset = (t.to(self.device) for t in (x, heat, cls, size, offset))
            loss, info = detection_loss(self.net(x), heat, cls, size, offset)
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            info["loss"] = float(loss.detach())
            self.opt.step()
            self.step += 1
            self.train_seconds += time.perf_counter() - t0
            bar.update(1)
            if self.step % cfg.log_every == 0:
                for k, v in info.items():
                    writer.add_scalar(f"train/{k}", v, self.step)
                bar.set_postfix(loss=f"{info['loss']:.3f}")
            if self.step % cfg.eval_every == 0 or self.step == cfg.steps:
                self._validate(writer, info)
            if self.step % cfg.checkpoint_every == 0 or self.step in (cfg.steps, stop):
                self.save("last")
            if cfg.budget_minutes and time.perf_counter() - session_start > 60 * cfg.budget_minutes:
                self.save("last")
                self.log(f"stopped at step {self.step}: budget of {cfg.budget_minutes} min used")
                break
        bar.close()
        writer.close()
        if not (self.out / "best.safetensors").is_file():
            self.save("best")
        return info

    def _validate(self, writer: Any, info: dict[str, float]) -> None:
        row: dict[str, float] = {"step": self.step, "train_seconds": self.train_seconds}
        row.update({f"train_{k}": v for k, v in info.items()})
        scores = None
        if self.val is not None and len(self.val):
            scores = evaluate_image_set(self.detector(), self.val)
            self.net.train()
            for k, v in scores.to_dict().items():
                writer.add_scalar(f"val/{k}", v, self.step)
                row[f"val_{k}"] = v
            if scores.detection_rate >= self.best:
                self.best = scores.detection_rate
                self.save("best", scores)
        self.history.append(row)
        if scores:
            self.log(
                f"step {self.step}: val detection rate {scores.detection_rate:.3f}, "
                f"precision {scores.precision:.3f}, recall {scores.recall:.3f}"
            )


VALIDATION_IMAGES = dict(scenes=300, start=950_000)
"""The validation image set `train_detector` renders: validation seeds, never trained on."""


def train_detector(
    out: str | Path,
    cfg: DetectorTrainConfig,
    *,
    images: str | Path | None = None,
    val_images: str | Path | None = None,
    image_config: Any = None,
    resume: bool = False,
    workers: int = 2,
    progress: bool = True,
    device: str = "cpu",
) -> DetectorTrainer:
    """The whole recipe: render (or reuse) the training and validation images, then train.

    Without `images`, RUN/images is rendered (resumable); without `val_images`, RUN/val-images
    from validation seeds.
    """
    from langpolicy.perception.images import ImageSetConfig, load_image_set, render_image_set

    resolve_device(device)  # before any rendering
    run = Path(out)
    train_dir = Path(images) if images else run / "images"
    if images is None:
        render_image_set(train_dir, image_config or ImageSetConfig(), workers, progress)
    val_dir = Path(val_images) if val_images else run / "val-images"
    if val_images is None:
        val_cfg = ImageSetConfig(**VALIDATION_IMAGES)  # type: ignore[arg-type]
        render_image_set(val_dir, val_cfg, workers, progress)
    trainer = DetectorTrainer(
        cfg,
        load_image_set(train_dir),
        load_image_set(val_dir),
        run,
        progress=progress,
        device=device,
    )
    if resume:
        trainer.resume()
    trainer.run()
    return trainer
