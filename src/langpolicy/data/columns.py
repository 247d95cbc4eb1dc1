"""Records <-> chunk columns: padded per-object arrays, concatenated steps with offsets."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Literal

import h5py
import numpy as np

from langpolicy.data import schema as S
from langpolicy.data.schema import (
    Candidate,
    CorruptChunkError,
    EpisodeRecord,
    FailureRecord,
    SceneObject,
    SubtaskSample,
)

Kind = Literal["num", "str", "bytes"]
Columns = dict[str, np.ndarray]


# --- records -> columns -------------------------------------------------------------------
def _strings(values: Iterable[str]) -> np.ndarray:
    items = list(values)
    out = np.empty(len(items), dtype=object)
    out[:] = items
    return out


def _padded(
    rows: Sequence[Sequence[Any]], fill: Any, dtype: Any, tail: tuple[int, ...] = ()
) -> np.ndarray:
    out = np.full((len(rows), S.MAX_CANDIDATES, *tail), fill, dtype=dtype)
    for i, row in enumerate(rows):
        for j, value in enumerate(row):
            out[i, j] = fill if value is None else value
    return out


def _subtask_columns(
    name: str, subs: Sequence[SubtaskSample]
) -> dict[str, tuple[np.ndarray, Kind]]:
    lengths = [len(s.states) for s in subs]
    offsets = np.zeros(len(subs) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum(lengths)
    images = np.empty(len(subs), dtype=object)
    images[:] = [np.frombuffer(s.image_png, dtype=np.uint8) for s in subs]

    def cat(arrays: list[np.ndarray], tail: tuple[int, ...]) -> np.ndarray:
        if not arrays:
            return np.zeros((0, *tail), dtype=np.float32)
        return np.concatenate(arrays).astype(np.float32).reshape(-1, *tail)

    cols: dict[str, tuple[np.ndarray, Kind]] = {
        S.IMAGE_PNG: (images, "bytes"),
        S.N_CANDIDATES: (np.array([len(s.candidates) for s in subs], dtype=np.int8), "num"),
        S.CANDIDATE_ID: (
            _padded([[c.id for c in s.candidates] for s in subs], "", object),
            "str",
        ),
        S.CANDIDATE_CLASS: (
            _padded([[c.class_index for c in s.candidates] for s in subs], -1, np.int16),
            "num",
        ),
        S.CANDIDATE_BBOX: (
            _padded([[c.bbox for c in s.candidates] for s in subs], np.nan, np.float32, (4,)),
            "num",
        ),
        S.TARGET: (_strings(s.target for s in subs), "str"),
        S.TARGET_SLOT: (np.array([s.target_slot for s in subs], dtype=np.int8), "num"),
        S.SENTENCE: (_strings(s.sentence for s in subs), "str"),
        S.FEATURES: (_strings(s.features for s in subs), "str"),
        S.OFFSETS: (offsets, "num"),
        S.STATES: (cat([s.states for s in subs], (S.STATE_DIM,)), "num"),
        S.COMMANDS: (cat([s.commands for s in subs], (S.STATE_DIM,)), "num"),
        S.PHASE: (cat([s.phase for s in subs], ()).reshape(-1), "num"),
        S.SUCCESS: (np.array([s.success for s in subs], dtype=bool), "num"),
    }
    if name == "pour":
        cols[S.QUANTITY] = (_strings(s.quantity for s in subs), "str")
    if any(s.frames_mp4 for s in subs):
        frames = np.empty(len(subs), dtype=object)
        frames[:] = [np.frombuffer(s.frames_mp4, dtype=np.uint8) for s in subs]
        cols[S.FRAMES_MP4] = (frames, "bytes")
    return {f"{name}/{k}": v for k, v in cols.items()}


def chunk_columns(
    episodes: Sequence[EpisodeRecord], failures: Sequence[FailureRecord]
) -> dict[str, tuple[np.ndarray, Kind]]:
    """Every dataset of a chunk file, keyed by its path in the file."""
    eps = sorted(episodes, key=lambda e: e.seed)
    fails = sorted(failures, key=lambda f: f.seed)
    objs = [e.objects for e in eps]
    ep: dict[str, tuple[np.ndarray, Kind]] = {
        S.SEED: (np.array([e.seed for e in eps], dtype=np.int64), "num"),
        S.SPLIT: (_strings(e.split for e in eps), "str"),
        S.TASK_CUP: (_strings(e.task_cup for e in eps), "str"),
        S.TASK_BOWL: (_strings(e.task_bowl for e in eps), "str"),
        S.QUANTITY: (_strings(e.quantity for e in eps), "str"),
        S.N_OBJECTS: (np.array([len(o) for o in objs], dtype=np.int8), "num"),
        S.OBJECT_ID: (_padded([[o.id for o in row] for row in objs], "", object), "str"),
        S.OBJECT_CLASS: (
            _padded([[o.class_index for o in row] for row in objs], -1, np.int16),
            "num",
        ),
        S.OBJECT_POSITION: (
            _padded([[o.position for o in row] for row in objs], np.nan, np.float32, (3,)),
            "num",
        ),
        S.OBJECT_YAW: (_padded([[o.yaw for o in row] for row in objs], np.nan, np.float32), "num"),
        S.OBJECT_BBOX: (
            _padded([[o.bbox for o in row] for row in objs], np.nan, np.float32, (4,)),
            "num",
        ),
        S.POURED_FRACTION: (np.array([e.poured_fraction for e in eps], dtype=np.float32), "num"),
    }
    for key in S.PARTICLE_FIELDS:
        ep[key] = (np.array([e.particles[key] for e in eps], dtype=np.int32), "num")
    fail: dict[str, tuple[np.ndarray, Kind]] = {
        S.SEED: (np.array([f.seed for f in fails], dtype=np.int64), "num"),
        S.FAIL_STATUS: (_strings(f.status for f in fails), "str"),
        S.FAIL_ERROR: (_strings(f.error for f in fails), "str"),
        S.FAIL_PICK: (np.array([f.pick_success for f in fails], dtype=bool), "num"),
        S.FAIL_POUR: (np.array([f.pour_success for f in fails], dtype=bool), "num"),
    }
    cols = {f"{S.G_EPISODE}/{k}": v for k, v in ep.items()}
    cols.update({f"{S.G_FAILURE}/{k}": v for k, v in fail.items()})
    for name in S.SUBTASKS:
        cols.update(_subtask_columns(name, [e.subtask(name) for e in eps]))
    return cols


def open_chunk(path: Path) -> h5py.File:
    """Open a chunk file read-only; CorruptChunkError naming it if HDF5 cannot open it."""
    try:
        return h5py.File(path, "r")
    except (OSError, ValueError) as err:
        raise CorruptChunkError(f"chunk {path} cannot be opened as HDF5: {err}") from err


def read_columns(f: h5py.File, images: bool = False, frames: bool = False) -> Columns:
    """All datasets of an open chunk as numpy arrays (strings as str); the start images and
    the recorded frames only on request."""
    out: Columns = {}

    def visit(name: str, obj: Any) -> None:
        if not isinstance(obj, h5py.Dataset):
            return
        if (name.endswith(S.IMAGE_PNG) and not images) or (
            name.endswith(S.FRAMES_MP4) and not frames
        ):
            return
        if h5py.check_string_dtype(obj.dtype) is not None:
            out[name] = np.asarray(obj.asstr()[()], dtype=object)
        else:
            out[name] = np.asarray(obj[()])

    f.visititems(visit)
    return out


def _box(row: np.ndarray) -> tuple[float, float, float, float] | None:
    if np.isnan(row).any():
        return None
    return (float(row[0]), float(row[1]), float(row[2]), float(row[3]))


def read_records(path: Path) -> tuple[list[EpisodeRecord], list[FailureRecord]]:
    """The records of a chunk file, as written (used to extend a partial chunk)."""
    with open_chunk(path) as f:
        c = read_columns(f, images=True, frames=True)
    ep, fl = S.G_EPISODE, S.G_FAILURE
    episodes = []
    for e, seed in enumerate(c[f"{ep}/{S.SEED}"].tolist()):
        objects = [
            SceneObject(
                str(c[f"{ep}/{S.OBJECT_ID}"][e, j]),
                int(c[f"{ep}/{S.OBJECT_CLASS}"][e, j]),
                tuple(float(v) for v in c[f"{ep}/{S.OBJECT_POSITION}"][e, j]),  # type: ignore[arg-type]
                float(c[f"{ep}/{S.OBJECT_YAW}"][e, j]),
                _box(c[f"{ep}/{S.OBJECT_BBOX}"][e, j]),
            )
            for j in range(int(c[f"{ep}/{S.N_OBJECTS}"][e]))
        ]
        subs = {}
        for name in S.SUBTASKS:
            g = f"{name}/"
            lo, hi = c[g + S.OFFSETS][e], c[g + S.OFFSETS][e + 1]
            cands = [
                Candidate(
                    str(c[g + S.CANDIDATE_ID][e, j]),
                    int(c[g + S.CANDIDATE_CLASS][e, j]),
                    _box(c[g + S.CANDIDATE_BBOX][e, j]) or (0.0, 0.0, 0.0, 0.0),
                )
                for j in range(int(c[g + S.N_CANDIDATES][e]))
            ]
            subs[name] = SubtaskSample(
                image_png=bytes(c[g + S.IMAGE_PNG][e].tobytes()),
                candidates=cands,
                sentence=str(c[g + S.SENTENCE][e]),
                target=str(c[g + S.TARGET][e]),
                features=str(c[g + S.FEATURES][e]),
                states=c[g + S.STATES][lo:hi],
                commands=c[g + S.COMMANDS][lo:hi],
                phase=c[g + S.PHASE][lo:hi],
                success=bool(c[g + S.SUCCESS][e]),
                quantity=str(c[g + S.QUANTITY][e]) if name == "pour" else "",
                frames_mp4=bytes(c[g + S.FRAMES_MP4][e].tobytes())
                if g + S.FRAMES_MP4 in c
                else b"",
            )
        episodes.append(
            EpisodeRecord(
                seed=int(seed),
                split=str(c[f"{ep}/{S.SPLIT}"][e]),
                task_cup=str(c[f"{ep}/{S.TASK_CUP}"][e]),
                task_bowl=str(c[f"{ep}/{S.TASK_BOWL}"][e]),
                quantity=str(c[f"{ep}/{S.QUANTITY}"][e]),
                objects=objects,
                pick=subs["pick"],
                pour=subs["pour"],
                particles={k: int(c[f"{ep}/{k}"][e]) for k in S.PARTICLE_FIELDS},
                poured_fraction=float(c[f"{ep}/{S.POURED_FRACTION}"][e]),
            )
        )
    failures = [
        FailureRecord(
            int(seed),
            str(c[f"{fl}/{S.FAIL_STATUS}"][i]),
            str(c[f"{fl}/{S.FAIL_ERROR}"][i]),
            bool(c[f"{fl}/{S.FAIL_PICK}"][i]),
            bool(c[f"{fl}/{S.FAIL_POUR}"][i]),
        )
        for i, seed in enumerate(c[f"{fl}/{S.SEED}"].tolist())
    ]
    return episodes, failures
