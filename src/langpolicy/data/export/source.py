"""The episodes of a complete dataset directory, in order, as an exporter reads them."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from langpolicy.data import schema as S
from langpolicy.data.candidates import candidate_slots
from langpolicy.data.columns import open_chunk, read_columns
from langpolicy.data.manifest import load_manifest
from langpolicy.data.record import decode_png
from langpolicy.data.schema import CorruptChunkError, DatasetError
from langpolicy.data.shards import read_chunk_info
from langpolicy.data.video import decode_mp4


@dataclass(frozen=True)
class SourceSubtask:
    """One sub-task of a stored demonstration: the steps and the camera frames."""

    sentence: str
    states: np.ndarray  # (T, 7) float32
    commands: np.ndarray  # (T, 7) float32
    phase: np.ndarray  # (T,) float32
    image_png: bytes  # the start image
    frames_mp4: bytes | None  # a frame before every command, when recorded
    candidates: np.ndarray  # (6, 5) float32: class value and box per visible object, in
    # stored order, zeros in padding (`data.candidates.candidate_slots`)
    target_slot: int  # the row of `candidates` the sentence refers to, -1 if not visible

    @property
    def length(self) -> int:
        return len(self.states)

    def frames(self) -> np.ndarray:
        """(T, H, W, 3) uint8: the recorded frames, else the start image held over the steps."""
        if self.frames_mp4 is not None:
            frames = decode_mp4(self.frames_mp4)
            if len(frames) != self.length:
                raise CorruptChunkError(
                    f"{len(frames)} recorded frames for {self.length} steps ({self.sentence!r})"
                )
            return frames
        image = decode_png(self.image_png)
        return np.broadcast_to(image, (self.length, *image.shape))


@dataclass(frozen=True)
class SourceEpisode:
    """A kept demonstration: its seed and split, the pick then the pour."""

    seed: int
    split: str
    pick: SourceSubtask
    pour: SourceSubtask

    @property
    def length(self) -> int:
        return self.pick.length + self.pour.length


@dataclass(frozen=True)
class SourceDataset:
    """A complete dataset directory checked for export: its manifest and episode count."""

    root: Path
    manifest: dict[str, Any]
    episodes: int
    frames: bool  # a camera frame is stored at every step

    def __iter__(self) -> Iterator[SourceEpisode]:
        for entry in self.manifest["used"]:
            yield from _chunk_episodes(self.root / entry["file"], int(entry["episodes_used"]))


def open_source(root: Path, verify: bool = False) -> SourceDataset:
    """Check that `root` is a complete dataset whose chunks match its manifest.

    Raises DatasetError saying what is wrong (no manifest, incomplete, a damaged chunk).
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root} is not a dataset directory: it does not exist")
    manifest = load_manifest(root)
    if manifest.get("status") != "complete":
        raise DatasetError(
            f"{root} is not complete ({manifest.get('reason') or manifest.get('status')}); "
            "run `langpolicy generate` with its arguments again to finish it"
        )
    frames = set()
    for entry in manifest["used"]:
        path = root / entry["file"]
        info = read_chunk_info(path, verify=verify)
        if info.digest != entry["sha256"]:
            raise CorruptChunkError(f"chunk {path} differs from the one in the manifest")
        with open_chunk(path) as f:
            frames.add(f"pick/{S.FRAMES_MP4}" in f)
    if len(frames) > 1:
        raise DatasetError(f"{root} mixes chunks with and without recorded frames")
    total = sum(int(e["episodes_used"]) for e in manifest["used"])
    return SourceDataset(root, manifest, total, frames == {True})


def _chunk_episodes(path: Path, used: int) -> Iterator[SourceEpisode]:
    with open_chunk(path) as f:
        c = read_columns(f, images=True, frames=True)
    seeds = c[f"{S.G_EPISODE}/{S.SEED}"][:used]
    for e, seed in enumerate(seeds.tolist()):
        subs = []
        for name in S.SUBTASKS:
            g = f"{name}/"
            lo, hi = int(c[g + S.OFFSETS][e]), int(c[g + S.OFFSETS][e + 1])
            frames = c.get(g + S.FRAMES_MP4)
            n = int(c[g + S.N_CANDIDATES][e])
            slots = candidate_slots(
                [str(v) for v in c[g + S.CANDIDATE_ID][e, :n]],
                c[g + S.CANDIDATE_CLASS][e, :n].tolist(),
                c[g + S.CANDIDATE_BBOX][e, :n].tolist(),
                str(c[g + S.TARGET][e]),
                None,
            )
            subs.append(
                SourceSubtask(
                    sentence=str(c[g + S.SENTENCE][e]),
                    states=c[g + S.STATES][lo:hi],
                    commands=c[g + S.COMMANDS][lo:hi],
                    phase=c[g + S.PHASE][lo:hi],
                    image_png=bytes(c[g + S.IMAGE_PNG][e].tobytes()),
                    frames_mp4=None if frames is None else bytes(frames[e].tobytes()),
                    candidates=slots.features,
                    target_slot=slots.label,
                )
            )
        split = str(c[f"{S.G_EPISODE}/{S.SPLIT}"][e])
        yield SourceEpisode(int(seed), split, subs[0], subs[1])
