"""The detector's training images: benchmark renders with their boxes, in resumable chunks."""

from __future__ import annotations

import json
import multiprocessing as mp
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Final

import h5py
import numpy as np

from langpolicy.constants import TEST_SEED_START
from langpolicy.data.schema import MAX_CANDIDATES
from langpolicy.data.shards import atomic_write, atomic_write_bytes
from langpolicy.errors import InvalidInputError, LangPolicyError
from langpolicy.sim.objects import object_class
from langpolicy.sim.seeds import stream

IMAGES_VERSION: Final[int] = 1
STREAM_IMAGES: Final[int] = 11
FRAME_KINDS: Final[tuple[str, ...]] = ("start", "mid-pick", "pour-start", "perturbed")
"""start: the arm at home (what the pick sub-task sees); mid-pick: the arm over the table;
pour-start: the cup lifted by the expert (what the pour sub-task sees); perturbed: where a
pick with a joint offset left the arm and the cup (a policy's misses)."""


@dataclass(frozen=True)
class ImageSetConfig:
    """What to render; seed `start + i` gives the i-th scene."""

    scenes: int = 6000
    start: int = 300_000
    expert_fraction: float = 0.25
    """Scenes whose expert pick is also run, adding a mid-pick and a pour-start frame."""
    train_lighting_fraction: float = 0.6
    """Scenes under lighting and colours drawn from the training range; the rest under the
    default lights (what evaluation uses)."""
    chunk_size: int = 250
    size: tuple[int, int] = (160, 284)
    """(h, w) the images are stored at: the detector's input size."""

    def __post_init__(self) -> None:
        if self.scenes < 1 or self.chunk_size < 1:
            raise InvalidInputError(
                f"scenes and chunk_size must be >= 1, got {self.scenes}, {self.chunk_size}"
            )
        if self.start < 0 or self.start + self.scenes > TEST_SEED_START:
            raise InvalidInputError(
                f"detector images must come from seeds below {TEST_SEED_START} (test seeds), "
                f"got {self.start}..{self.start + self.scenes - 1}"
            )
        for name in ("expert_fraction", "train_lighting_fraction"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise InvalidInputError(f"{name} must be in [0, 1], got {v}")

    @property
    def n_chunks(self) -> int:
        return -(-self.scenes // self.chunk_size)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["size"] = list(self.size)
        return d


@dataclass
class Frame:
    image: np.ndarray  # (h, w, 3) uint8 at the detector's input size
    boxes: np.ndarray  # (K, 4) float32 normalized
    classes: np.ndarray  # (K,) int16
    seed: int
    kind: int


@dataclass
class View:
    """A full-resolution camera image with the visible objects' ids and boxes."""

    image: np.ndarray  # (320, 569, 3) uint8
    ids: list[str]
    boxes: np.ndarray  # (K, 4) float32 normalized
    kind: int

    @property
    def classes(self) -> np.ndarray:
        return np.array([object_class(i).index for i in self.ids], dtype=np.int16)


def _view(env: Any, kind: int) -> View:
    visible = [o for o in env.ground_truth() if o["bbox"] is not None]
    boxes = np.array([o["bbox"] for o in visible], dtype=np.float32).reshape(-1, 4)
    return View(env.render(), [str(o["id"]) for o in visible], boxes, kind)


def scene_views(
    seed: int, env: Any, rng: np.random.Generator, expert_fraction: float
) -> list[View]:
    """The views of one scene (see FRAME_KINDS) in `env`: the start view, and with
    probability `expert_fraction` a mid-pick and a pour-start (or perturbed) view."""
    from langpolicy.expert.ik import IKSolver
    from langpolicy.expert.planner import plan_pick
    from langpolicy.sim.scene import sample_scene

    scene = sample_scene(seed)
    state, _ = env.reset(options={"scene": scene})
    views = [_view(env, 0)]
    if rng.random() >= expert_fraction:
        return views
    perturbed = bool(rng.random() < 0.4)
    try:
        commands = plan_pick(scene, IKSolver(env.world.model), state[:6], rng)
    except LangPolicyError:
        return views
    if perturbed:  # a constant joint offset: the grasp misses, bumps or tips the cup
        commands = commands.copy()
        commands[:, :6] += rng.normal(0.0, 0.06, 6)
    mid = int(rng.integers(len(commands) // 4, 3 * len(commands) // 4))
    for k, command in enumerate(commands):
        _, _, terminated, truncated, info = env.step(command)
        if terminated or truncated:
            return views
        if k == mid:
            views.append(_view(env, 1))
        if info["pick_success"] and not perturbed:
            break
    views.append(_view(env, 3 if perturbed else 2))
    return views


def render_scene_frames(seed: int, cfg: ImageSetConfig, envs: dict[bool, Any]) -> list[Frame]:
    """The stored frames of one scene; `envs` maps "under training-range lights" -> env."""
    from langpolicy.perception.preprocess import downsample

    rng = stream(seed, STREAM_IMAGES)
    env = envs[bool(rng.random() < cfg.train_lighting_fraction)]
    return [
        Frame(downsample(v.image, cfg.size), v.boxes, v.classes, seed, v.kind)
        for v in scene_views(seed, env, rng, cfg.expert_fraction)
    ]


def _write_chunk(path: Path, frames: list[Frame], cfg: ImageSetConfig) -> None:
    n = len(frames)
    boxes = np.zeros((n, MAX_CANDIDATES, 4), dtype=np.float32)
    classes = np.full((n, MAX_CANDIDATES), -1, dtype=np.int16)
    for i, f in enumerate(frames):
        boxes[i, : len(f.boxes)] = f.boxes
        classes[i, : len(f.classes)] = f.classes

    def write(tmp: Path) -> None:
        with h5py.File(tmp, "w") as h:
            h.attrs["version"] = IMAGES_VERSION
            h.attrs["config"] = json.dumps(cfg.to_dict())
            h.create_dataset(
                "images",
                data=np.stack([f.image for f in frames]),
                chunks=(1, *cfg.size, 3),
                compression="lzf",
            )
            h["boxes"] = boxes
            h["classes"] = classes
            h["seeds"] = np.array([f.seed for f in frames], dtype=np.int64)
            h["kinds"] = np.array([f.kind for f in frames], dtype=np.int8)

    atomic_write(path, write)


def _render_chunk(job: tuple[int, ImageSetConfig, str]) -> tuple[int, int]:
    index, cfg, out = job
    import torch

    from langpolicy.sim.env import EnvConfig, TabletopEnv

    torch.set_num_threads(1)
    envs = {
        False: TabletopEnv(EnvConfig(), render_mode=None),
        True: TabletopEnv(EnvConfig(lighting="train", appearance=True), render_mode=None),
    }
    first = cfg.start + index * cfg.chunk_size
    last = min(cfg.start + cfg.scenes, first + cfg.chunk_size)
    frames = [f for seed in range(first, last) for f in render_scene_frames(seed, cfg, envs)]
    _write_chunk(chunk_path(Path(out), index), frames, cfg)
    for env in envs.values():
        env.close()
    return index, len(frames)


def chunk_path(root: Path, index: int) -> Path:
    return root / f"images-{index:05d}.h5"


def _chunk_ok(path: Path) -> bool:
    try:
        with h5py.File(path, "r") as h:
            return int(h.attrs["version"]) == IMAGES_VERSION and len(h["images"]) > 0
    except (OSError, KeyError):
        return False


def render_image_set(
    out: str | Path, cfg: ImageSetConfig, workers: int = 2, progress: bool = True
) -> int:
    """Render the set into `out` (resumable: finished chunks are kept); returns frame count."""
    from tqdm import tqdm

    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    manifest = root / "images.json"
    if manifest.exists():
        saved = json.loads(manifest.read_text())
        if saved != cfg.to_dict():
            raise InvalidInputError(
                f"{root} holds an image set made with {saved}; asked for {cfg.to_dict()}: "
                "use another directory"
            )
    else:
        atomic_write_bytes(manifest, json.dumps(cfg.to_dict(), indent=2).encode())
    todo = [i for i in range(cfg.n_chunks) if not _chunk_ok(chunk_path(root, i))]
    jobs = [(i, cfg, str(root)) for i in todo]
    bar = tqdm(
        total=cfg.n_chunks,
        initial=cfg.n_chunks - len(todo),
        desc="images",
        unit="chunk",
        disable=not progress,
    )
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            _render_chunk(job)
            bar.update()
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            for _ in pool.imap_unordered(_render_chunk, jobs):
                bar.update()
    bar.close()
    return sum(n for n in _chunk_sizes(root))


def _chunk_sizes(root: Path) -> Iterator[int]:
    for path in sorted(root.glob("images-*.h5")):
        with h5py.File(path, "r") as h:
            yield len(h["images"])


@dataclass
class ImageSet:
    """An image set in memory."""

    images: np.ndarray  # (N, h, w, 3) uint8
    boxes: np.ndarray  # (N, 6, 4) float32
    classes: np.ndarray  # (N, 6) int16, -1 in padding
    seeds: np.ndarray  # (N,) int64
    kinds: np.ndarray  # (N,) int8 index into FRAME_KINDS

    def __len__(self) -> int:
        return len(self.images)


def load_image_set(root: str | Path) -> ImageSet:
    """Every chunk of a rendered image set; a damaged chunk is an error naming it."""
    paths = sorted(Path(root).glob("images-*.h5"))
    if not paths:
        raise InvalidInputError(
            f"no detector images in {root}; render them with `langpolicy detector images`"
        )
    parts: dict[str, list[np.ndarray]] = {
        k: [] for k in ("images", "boxes", "classes", "seeds", "kinds")
    }
    for path in paths:
        try:
            with h5py.File(path, "r") as h:
                if int(h.attrs["version"]) != IMAGES_VERSION:
                    raise InvalidInputError(
                        f"{path} is image-set version {h.attrs['version']}, expected "
                        f"{IMAGES_VERSION}"
                    )
                for k, v in parts.items():
                    v.append(h[k][()])
        except (OSError, KeyError) as err:
            raise InvalidInputError(f"{path}: damaged detector image chunk ({err})") from err
    return ImageSet(**{k: np.concatenate(v) for k, v in parts.items()})
