"""A torch Dataset over a dataset directory (one item per sub-task) and its collate function."""

from __future__ import annotations

import os
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from langpolicy.data import schema as S
from langpolicy.data.candidate_file import (
    ORACLE,
    CandidateTable,
    candidate_file_path,
    read_candidate_file,
)
from langpolicy.data.candidates import CandidateSlots, candidate_slots
from langpolicy.data.columns import Columns, read_columns
from langpolicy.data.manifest import load_manifest
from langpolicy.data.record import decode_png
from langpolicy.data.schema import CorruptChunkError, DatasetError
from langpolicy.data.shards import ChunkInfo, read_chunk_info
from langpolicy.errors import InvalidInputError, unknown
from langpolicy.lang.tokenize import tokenize
from langpolicy.sim.seeds import SPLIT_RANGES, split_of

STREAM_CANDIDATES: Final[int] = 6
"""Candidate slot order of an item: ``np.random.default_rng([seed, 6, subtask, order_seed])``."""
Item = dict[str, Any]
LIST_KEYS: Final[tuple[str, ...]] = (
    "sentence",
    "tokens",
    "candidate_ids",
    "target",
    "quantity",
    "features",
    "subtask",
    "split",
)


@dataclass(frozen=True)
class DatasetConfig:
    """Which samples a DemonstrationDataset yields and what each holds."""

    split: str | None = None
    """"train", "validation", "test", or None for every episode."""
    subtasks: tuple[str, ...] = S.SUBTASKS
    images: bool = False
    """Decode the sub-task's start image into ``item["image"]`` (3, 320, 569) uint8."""
    shuffle_candidates: bool = True
    order_seed: int = 0
    """Changes every item's candidate order (e.g. per epoch); fixed by default."""
    candidates: str = "oracle"
    """Whose candidates F an item holds: "oracle" (the ground truth stored with each episode,
    in a seeded random order) or the name of a sidecar file DIR/candidates-<name>.h5, e.g.
    "detector" (in the detector's confidence order; see data/candidate_file.py)."""
    verify: bool = True
    """Recompute each chunk's checksum when this process first opens it (reads every byte
    once; a damaged chunk is refused by name). The cost at start-up: docs/reliability.md."""
    cache_chunks: int = 32
    """Chunks whose arrays a process keeps in memory (each worker its own cache)."""

    def __post_init__(self) -> None:
        if self.split is not None and self.split not in SPLIT_RANGES:
            raise unknown("split", self.split, (None, *SPLIT_RANGES))
        bad = [s for s in self.subtasks if s not in S.SUBTASKS]
        if bad or not self.subtasks:
            raise InvalidInputError(
                f"subtasks must be a non-empty subset of {S.SUBTASKS}, got {self.subtasks!r}"
            )
        if self.cache_chunks < 1:
            raise InvalidInputError(f"cache_chunks must be >= 1, got {self.cache_chunks}")


_VERIFIED: dict[tuple[str, int, int], ChunkInfo] = {}
"""Chunks whose checksum this process has verified, by (path, size, mtime): verified once."""
_REDO: Final[str] = (
    "; run `langpolicy generate` with the dataset's arguments again to redo the damaged "
    "chunk (it verifies every chunk and rewrites those that fail)"
)


def _open_chunk(path: Path, verify: bool) -> ChunkInfo:
    """read_chunk_info, verifying the checksum on the first open of this file only."""
    try:
        st = path.stat()
    except OSError as err:
        raise CorruptChunkError(f"chunk {path} cannot be read: {err.strerror}") from None
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if verify and key in _VERIFIED:
        return _VERIFIED[key]
    try:
        info = read_chunk_info(path, verify=verify)
    except CorruptChunkError as err:
        raise CorruptChunkError(f"{err}{_REDO}") from None
    if verify:
        _VERIFIED[key] = info
    return info


class DemonstrationDataset(Dataset[Item]):
    """Sub-task samples of a complete dataset directory (two per episode), split-filtered.

    h5py files are opened lazily and cached per process, so the dataset can be handed to
    DataLoader workers (each opens its own handles after the fork or spawn).
    """

    def __init__(self, root: str | Path, config: DatasetConfig | None = None) -> None:
        self.root = Path(root)
        self.config = config or DatasetConfig()
        manifest = load_manifest(self.root)
        if manifest.get("status") != "complete":
            raise DatasetError(
                f"{self.root} is not complete ({manifest.get('reason') or manifest.get('status')})"
                "; run `langpolicy generate` with its arguments again to finish it"
            )
        self.paths: list[Path] = []
        rows: list[tuple[int, int, int, int]] = []  # chunk, row, subtask, seed
        for c, entry in enumerate(manifest["used"]):
            path = self.root / entry["file"]
            info = _open_chunk(path, self.config.verify)
            if info.digest != entry["sha256"]:
                raise CorruptChunkError(f"chunk {path} differs from the one in the manifest{_REDO}")
            self.paths.append(path)
            for row, seed in enumerate(info.seeds[: int(entry["episodes_used"])]):
                if self.config.split is None or split_of(seed) == self.config.split:
                    for name in self.config.subtasks:
                        rows.append((c, row, S.SUBTASKS.index(name), seed))
        self.index = np.array(rows, dtype=np.int64).reshape(-1, 4)
        self._table: CandidateTable | None = None
        self._table_rows: dict[tuple[int, int], int] = {}
        if self.config.candidates != ORACLE:
            self._table = read_candidate_file(
                candidate_file_path(self.root, self.config.candidates)
            )
            self._table_rows = self._table.index()
            missing = [
                (int(seed), S.SUBTASKS[int(sub)])
                for _, _, sub, seed in self.index
                if (int(seed), int(sub)) not in self._table_rows
            ]
            if missing:
                raise DatasetError(
                    f"candidates-{self.config.candidates}.h5 in {self.root} lacks "
                    f"{len(missing)} sub-tasks (first: seed {missing[0][0]} {missing[0][1]}); "
                    "make it again for this dataset"
                )
        self._pid = -1
        self._files: OrderedDict[int, tuple[h5py.File, Columns]] = OrderedDict()

    def __len__(self) -> int:
        return len(self.index)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_files"] = OrderedDict()  # h5py handles do not travel to workers
        state["_pid"] = -1
        return state

    def _chunk(self, c: int) -> tuple[h5py.File, Columns]:
        if self._pid != os.getpid():  # forked: the parent's handles are not ours
            self._files = OrderedDict()
            self._pid = os.getpid()
        if c in self._files:
            self._files.move_to_end(c)
            return self._files[c]
        try:
            f = h5py.File(self.paths[c], "r")
            entry = (f, read_columns(f, images=False))
        except (OSError, KeyError, ValueError) as err:
            raise CorruptChunkError(f"chunk {self.paths[c]} cannot be read: {err}") from err
        self._files[c] = entry
        while len(self._files) > self.config.cache_chunks:
            _, (old, _) = self._files.popitem(last=False)
            old.close()
        return entry

    def __getitem__(self, i: int) -> Item:
        c, row, sub, seed = (int(v) for v in self.index[i])
        name = S.SUBTASKS[sub]
        f, cols = self._chunk(c)
        g = f"{name}/"
        lo, hi = int(cols[g + S.OFFSETS][row]), int(cols[g + S.OFFSETS][row + 1])
        n = int(cols[g + S.N_CANDIDATES][row])
        if self._table is not None:
            slots = self._table_slots(seed, sub)
        else:
            rng = None
            if self.config.shuffle_candidates:
                rng = np.random.default_rng([seed, STREAM_CANDIDATES, sub, self.config.order_seed])
            slots = candidate_slots(
                [str(v) for v in cols[g + S.CANDIDATE_ID][row, :n]],
                cols[g + S.CANDIDATE_CLASS][row, :n].tolist(),
                cols[g + S.CANDIDATE_BBOX][row, :n].tolist(),
                str(cols[g + S.TARGET][row]),
                rng,
            )
        sentence = str(cols[g + S.SENTENCE][row])
        item: Item = {
            "states": torch.from_numpy(cols[g + S.STATES][lo:hi].copy()),  # (T, 7)
            "commands": torch.from_numpy(cols[g + S.COMMANDS][lo:hi].copy()),  # (T, 7)
            "phase": torch.from_numpy(cols[g + S.PHASE][lo:hi].copy()),  # (T,)
            "length": hi - lo,
            "sentence": sentence,
            "tokens": tokenize(sentence),
            "F": torch.from_numpy(slots.features),  # (6, 5)
            "candidate_mask": torch.from_numpy(slots.mask),  # (6,)
            "attention_label": slots.label,
            "candidate_ids": slots.ids,
            "target": str(cols[g + S.TARGET][row]),
            "quantity": str(cols[g + S.QUANTITY][row]) if name == "pour" else "",
            "features": str(cols[g + S.FEATURES][row]),
            "subtask": name,
            "seed": seed,
            "split": str(cols[f"{S.G_EPISODE}/{S.SPLIT}"][row]),
        }
        if self.config.images:
            png = f[g + S.IMAGE_PNG][row]
            image = decode_png(np.asarray(png))  # (H, W, 3)
            item["image"] = torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1)))
        return item

    def _table_slots(self, seed: int, sub: int) -> CandidateSlots:
        assert self._table is not None
        t, r = self._table, self._table_rows[(seed, sub)]
        return CandidateSlots(
            t.features[r].copy(),
            t.mask[r].copy(),
            int(t.labels[r]),
            tuple(str(i) for i in t.ids[r]),
        )

    def close(self) -> None:
        for f, _ in self._files.values():
            f.close()
        self._files.clear()


def collate(batch: Sequence[Item]) -> dict[str, Any]:
    """Stack items, zero-padding the sequences to the longest; ``mask`` marks real steps."""
    if not batch:
        raise InvalidInputError("collate needs at least one item")
    lengths = torch.tensor([int(b["length"]) for b in batch], dtype=torch.int64)  # (B,)
    t_max = int(lengths.max())
    bsz = len(batch)
    states = torch.zeros(bsz, t_max, S.STATE_DIM)  # (B, T, 7)
    commands = torch.zeros(bsz, t_max, S.STATE_DIM)  # (B, T, 7)
    phase = torch.zeros(bsz, t_max)  # (B, T)
    for i, b in enumerate(batch):
        t = int(b["length"])
        states[i, :t] = b["states"]
        commands[i, :t] = b["commands"]
        phase[i, :t] = b["phase"]
    out: dict[str, Any] = {
        "states": states,
        "commands": commands,
        "phase": phase,
        "mask": torch.arange(t_max)[None, :] < lengths[:, None],  # (B, T) bool
        "lengths": lengths,
        "F": torch.stack([b["F"] for b in batch]),  # (B, 6, 5)
        "candidate_mask": torch.stack([b["candidate_mask"] for b in batch]),  # (B, 6)
        "attention_label": torch.tensor(
            [int(b["attention_label"]) for b in batch], dtype=torch.int64
        ),  # (B,)
        "seed": torch.tensor([int(b["seed"]) for b in batch], dtype=torch.int64),  # (B,)
    }
    for key in LIST_KEYS:
        out[key] = [b[key] for b in batch]
    if all("image" in b for b in batch):
        out["image"] = torch.stack([b["image"] for b in batch])  # (B, 3, H, W) uint8
    return out


def dataset_sentences(roots: Sequence[str | Path]) -> list[str]:
    """The distinct sentences of the training-split episodes of the datasets, in the order
    first met (what a policy trained on them keeps as its sentence bank)."""
    seen: dict[str, None] = {}
    for root in roots:
        ds = DemonstrationDataset(root, DatasetConfig(split="train", shuffle_candidates=False))
        for i in range(len(ds)):
            seen.setdefault(ds[i]["sentence"], None)
        ds.close()
    if not seen:
        raise DatasetError(f"no training-split episodes in {', '.join(map(str, roots))}")
    return list(seen)
