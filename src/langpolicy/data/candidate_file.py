"""Sidecar candidate files: a perception's candidates for every sub-task image of a dataset.

``DIR/candidates-<name>.h5`` replaces the ground-truth candidates of ``DIR`` when a dataset
is opened with ``DatasetConfig(candidates=name)``: e.g. the detector's, so that a policy is
trained on what it will see in use. The file is keyed by (seed, sub-task).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import h5py
import numpy as np

from langpolicy.data.schema import CANDIDATE_DIM, MAX_CANDIDATES, DatasetError
from langpolicy.data.shards import atomic_write

CANDIDATE_FILE_VERSION: Final[int] = 1
ORACLE: Final[str] = "oracle"
"""The name of the ground-truth candidates stored in the dataset itself."""


def candidate_file_path(root: str | Path, name: str) -> Path:
    return Path(root) / f"candidates-{name}.h5"


@dataclass(frozen=True)
class CandidateTable:
    """One perception's candidates for N sub-task images."""

    seeds: np.ndarray  # (N,) int64
    subtasks: np.ndarray  # (N,) int8: index into SUBTASKS
    features: np.ndarray  # (N, 6, 5) float32
    mask: np.ndarray  # (N, 6) bool
    labels: np.ndarray  # (N,) int16: slot of the target, -1 when no candidate matched it
    ids: np.ndarray  # (N, 6) str: matched object id, "unmatched:<class>", "" in padding
    attrs: dict[str, Any]

    def __post_init__(self) -> None:
        n = len(self.seeds)
        shapes = {
            "subtasks": (self.subtasks.shape, (n,)),
            "features": (self.features.shape, (n, MAX_CANDIDATES, CANDIDATE_DIM)),
            "mask": (self.mask.shape, (n, MAX_CANDIDATES)),
            "labels": (self.labels.shape, (n,)),
            "ids": (self.ids.shape, (n, MAX_CANDIDATES)),
        }
        for name, (got, want) in shapes.items():
            if got != want:
                raise DatasetError(f"candidate table {name} has shape {got}, expected {want}")

    def index(self) -> dict[tuple[int, int], int]:
        """(seed, sub-task index) -> row."""
        return {
            (int(s), int(t)): i
            for i, (s, t) in enumerate(zip(self.seeds, self.subtasks, strict=True))
        }


def write_candidate_file(path: str | Path, table: CandidateTable) -> None:
    """Write atomically: a reader sees the old file or the complete new one."""

    def write(tmp: Path) -> None:
        with h5py.File(tmp, "w") as h:
            h.attrs["version"] = CANDIDATE_FILE_VERSION
            h.attrs["info"] = json.dumps(table.attrs)
            h["seeds"] = table.seeds.astype(np.int64)
            h["subtasks"] = table.subtasks.astype(np.int8)
            h["features"] = table.features.astype(np.float32)
            h["mask"] = table.mask.astype(bool)
            h["labels"] = table.labels.astype(np.int16)
            h.create_dataset("ids", data=table.ids.astype(object), dtype=h5py.string_dtype())

    atomic_write(Path(path), write)


def read_candidate_file(path: str | Path) -> CandidateTable:
    p = Path(path)
    if not p.is_file():
        raise DatasetError(
            f"no candidate file {p}; make it with `langpolicy detector label --data {p.parent}`"
        )
    try:
        with h5py.File(p, "r") as h:
            version = int(h.attrs["version"])
            if version != CANDIDATE_FILE_VERSION:
                raise DatasetError(
                    f"{p} is candidate-file version {version}, this langpolicy reads "
                    f"{CANDIDATE_FILE_VERSION}"
                )
            return CandidateTable(
                h["seeds"][()],
                h["subtasks"][()],
                h["features"][()],
                h["mask"][()],
                h["labels"][()],
                h["ids"].asstr()[()],
                json.loads(str(h.attrs["info"])),
            )
    except (OSError, KeyError, ValueError) as err:
        raise DatasetError(f"{p}: damaged candidate file ({err})") from err
