"""Export a dataset to the LeRobotDataset v3.0 layout (parquet frames, mp4 per camera, meta).

One langpolicy demonstration is one LeRobot episode: the pick's steps, then the pour's, at
the 20 Hz control rate. Each frame's task is its sub-task's sentence. The layout follows
LeRobot's `CODEBASE_VERSION = "v3.0"`; see docs/dataset.md ("Export") for the mapping.
Written with pyarrow and the ffmpeg of imageio-ffmpeg: the lerobot package is not needed.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm import tqdm

from langpolicy.constants import CONTROL_HZ
from langpolicy.data.export.feature_stats import ImageStats, RunningStats
from langpolicy.data.export.source import SourceDataset, SourceEpisode, open_source
from langpolicy.data.export.target import ExportError, commit_output, prepare_output
from langpolicy.data.video import DEFAULT_CRF, Mp4Writer, VideoSettings
from langpolicy.sim.robot import JOINT_NAMES

CODEBASE_VERSION: Final[str] = "v3.0"
ROBOT_TYPE: Final[str] = "ur5e"
"""A simulated arm with the UR5e's kinematics and a parallel-jaw gripper."""
CHUNKS_SIZE: Final[int] = 1000
"""Files per chunk folder (LeRobot's default)."""
DATA_FILE_MB: Final[int] = 100
VIDEO_FILE_MB: Final[int] = 200
DATA_PATH: Final[str] = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH: Final[str] = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH: Final[str] = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
TASKS_PATH: Final[str] = "meta/tasks.parquet"
CAMERA_EVERY_STEP: Final[str] = "observation.images.front"
"""The camera key when the dataset holds a frame at every step (`generate --frames`)."""
CAMERA_SUBTASK_START: Final[str] = "observation.images.subtask_start"
"""The camera key otherwise: each sub-task's start image, held over its steps (the image
the paper's policy perceives, once per sub-task)."""
STATS_FRAME_STRIDE: Final[int] = 10
"""Image statistics use every 10th frame."""
STATE_NAMES: Final[list[str]] = [*JOINT_NAMES, "gripper"]


@dataclass(frozen=True)
class LeRobotExportResult:
    """What an export wrote."""

    out: Path
    episodes: int
    frames: int
    tasks: int
    video_key: str
    bytes: int
    wall_s: float


def features(
    video_key: str, shape: tuple[int, int, int], settings: VideoSettings
) -> dict[str, Any]:
    """info.json's features: every parquet column, and the camera (stored as mp4)."""

    def scalar(dtype: str) -> dict[str, Any]:
        return {"dtype": dtype, "shape": [1], "names": None}

    video_info = {
        "video.height": shape[0],
        "video.width": shape[1],
        "video.codec": "h264",
        "video.pix_fmt": settings.pix_fmt,
        "video.is_depth_map": False,
        "video.fps": settings.fps,
        "video.channels": shape[2],
        "has_audio": False,
    }
    return {
        "observation.state": {"dtype": "float32", "shape": [7], "names": STATE_NAMES},
        "action": {"dtype": "float32", "shape": [7], "names": STATE_NAMES},
        video_key: {
            "dtype": "video",
            "shape": list(shape),
            "names": ["height", "width", "channels"],
            "info": video_info,
        },
        "phase": scalar("float32"),
        "subtask_index": scalar("int64"),
        "timestamp": scalar("float32"),
        "frame_index": scalar("int64"),
        "episode_index": scalar("int64"),
        "index": scalar("int64"),
        "task_index": scalar("int64"),
    }


class _Files:
    """chunk-CCC/file-FFF numbering: a new chunk folder every CHUNKS_SIZE files."""

    def __init__(self) -> None:
        self.chunk = 0
        self.file = 0

    def advance(self) -> None:
        self.file += 1
        if self.file == CHUNKS_SIZE:
            self.chunk, self.file = self.chunk + 1, 0


class _DataWriter:
    """Frames into data/ parquet files of about DATA_FILE_MB each (whole episodes per file)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.files = _Files()
        self.tables: list[pa.Table] = []
        self.nbytes = 0

    def add(self, table: pa.Table) -> tuple[int, int]:
        where = (self.files.chunk, self.files.file)
        self.tables.append(table)
        self.nbytes += table.nbytes
        if self.nbytes >= DATA_FILE_MB * 2**20:
            self.flush()
        return where

    def flush(self) -> None:
        if not self.tables:
            return
        path = self.root / DATA_PATH.format(
            chunk_index=self.files.chunk, file_index=self.files.file
        )
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.concat_tables(self.tables), path)
        self.tables, self.nbytes = [], 0
        self.files.advance()


class _VideoWriter:
    """Frames into videos/<key>/ mp4 files of about VIDEO_FILE_MB each (whole episodes)."""

    def __init__(self, root: Path, key: str, settings: VideoSettings) -> None:
        self.root, self.key, self.settings = root, key, settings
        self.files = _Files()
        self.writer: Mp4Writer | None = None

    def add(self, parts: list[np.ndarray]) -> dict[str, Any]:
        """Append an episode's frames, given as (T_i, H, W, 3) parts; its episodes row."""
        if self.writer is None:
            path = self.root / VIDEO_PATH.format(
                video_key=self.key, chunk_index=self.files.chunk, file_index=self.files.file
            )
            path.parent.mkdir(parents=True, exist_ok=True)
            self.writer = Mp4Writer(path, self.settings)
        start = self.writer.frames
        for frames in parts:
            self.writer.extend(frames)
        fps, k = self.settings.fps, f"videos/{self.key}"
        row = {
            f"{k}/chunk_index": self.files.chunk,
            f"{k}/file_index": self.files.file,
            f"{k}/from_timestamp": start / fps,
            f"{k}/to_timestamp": self.writer.frames / fps,
        }
        if self.writer.path.stat().st_size >= VIDEO_FILE_MB * 2**20:
            self.close()
        return row

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
            self.files.advance()


def _vectors(rows: np.ndarray) -> pa.FixedSizeListArray:
    flat = pa.array(np.ascontiguousarray(rows, dtype=np.float32).reshape(-1), pa.float32())
    return pa.FixedSizeListArray.from_arrays(flat, rows.shape[1])


def _frame_columns(
    ep: SourceEpisode, e: int, first: int, task_ids: tuple[int, int]
) -> dict[str, np.ndarray]:
    """The data/ columns of one episode's T frames: pick steps, then pour steps."""
    t1, t = ep.pick.length, ep.length
    steps = np.arange(t, dtype=np.int64)
    sub = (steps >= t1).astype(np.int64)
    return {
        "observation.state": np.concatenate([ep.pick.states, ep.pour.states]),  # (T, 7)
        "action": np.concatenate([ep.pick.commands, ep.pour.commands]),  # (T, 7)
        "phase": np.concatenate([ep.pick.phase, ep.pour.phase]).astype(np.float32),
        "subtask_index": sub,
        "timestamp": (steps / CONTROL_HZ).astype(np.float32),
        "frame_index": steps,
        "episode_index": np.full(t, e, dtype=np.int64),
        "index": first + steps,
        "task_index": np.where(sub == 0, task_ids[0], task_ids[1]).astype(np.int64),
    }


def _table(cols: dict[str, np.ndarray]) -> pa.Table:
    return pa.table({k: _vectors(v) if v.ndim == 2 else pa.array(v) for k, v in cols.items()})


def _splits(source: SourceDataset, split_of_episode: list[str]) -> dict[str, str]:
    """LeRobot's "split": "from:to" episode ranges (the seeds, ascending, keep them whole)."""
    out: dict[str, str] = {}
    for name in dict.fromkeys(split_of_episode):
        idx = [i for i, s in enumerate(split_of_episode) if s == name]
        if idx != list(range(idx[0], idx[-1] + 1)):
            raise ExportError(f"{source.root}: the {name} episodes are not contiguous")
        out[name] = f"{idx[0]}:{idx[-1] + 1}"
    return out


def _write_tasks(root: Path, tasks: dict[str, int]) -> None:
    """meta/tasks.parquet: task_index with the sentence as the (pandas) index named "task",
    which is how LeRobot reads it back."""
    table = pa.table(
        {
            "task_index": pa.array(list(tasks.values()), pa.int64()),
            "task": pa.array(list(tasks), pa.string()),
        }
    )
    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": "task",
                "field_name": "task",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
        "pandas_version": "2.0.0",
    }
    pq.write_table(
        table.replace_schema_metadata({"pandas": json.dumps(pandas_meta)}), root / TASKS_PATH
    )


def _write_json(path: Path, data: dict[str, Any]) -> None:
    path.write_text(json.dumps(data, indent=4) + "\n", encoding="utf-8")


def export_lerobot(
    source: Path,
    out: Path,
    *,
    overwrite: bool = False,
    progress: bool = True,
    crf: int = DEFAULT_CRF,
    verify: bool = False,
) -> LeRobotExportResult:
    """Write the dataset at `source` to `out` in the LeRobotDataset v3.0 layout.

    Built in OUT.partial and renamed onto `out` at the end, so `out` is either absent, as
    it was, or complete. Raises DatasetError (ExportError) for a source that is not a
    complete dataset, or an `out` that is a non-empty directory (unless `overwrite`).
    """
    t0 = time.perf_counter()
    src = open_source(Path(source), verify=verify)
    out = Path(out)
    partial = prepare_output(out, overwrite)
    settings = VideoSettings(CONTROL_HZ, crf)
    key = CAMERA_EVERY_STEP if src.frames else CAMERA_SUBTASK_START
    data, video = _DataWriter(partial), _VideoWriter(partial, key, settings)
    tasks: dict[str, int] = {}
    rows: list[dict[str, Any]] = []
    stats = {k: RunningStats() for k in ("observation.state", "action", "phase", "timestamp")}
    image_stats = ImageStats()
    shape: tuple[int, int, int] | None = None
    total = 0
    bar = tqdm(total=src.episodes, disable=not progress, unit="ep", desc=f"export {out.name}")
    try:
        for e, ep in enumerate(src):
            ids = (
                tasks.setdefault(ep.pick.sentence, len(tasks)),
                tasks.setdefault(ep.pour.sentence, len(tasks)),
            )
            cols = _frame_columns(ep, e, total, ids)
            chunk, file = data.add(_table(cols))
            parts = [ep.pick.frames(), ep.pour.frames()]
            shape = shape or (parts[0].shape[1], parts[0].shape[2], parts[0].shape[3])
            row = {
                "episode_index": e,
                "tasks": [ep.pick.sentence, ep.pour.sentence],
                "length": ep.length,
                "data/chunk_index": chunk,
                "data/file_index": file,
                "dataset_from_index": total,
                "dataset_to_index": total + ep.length,
                **video.add(parts),
                "meta/episodes/chunk_index": 0,
                "meta/episodes/file_index": 0,
                "seed": ep.seed,
                "split": ep.split,
            }
            rows.append(row)
            for name, st in stats.items():
                st.add(cols[name])
            for frames in parts:
                image_stats.add(frames[::STATS_FRAME_STRIDE])
            total += ep.length
            bar.update(1)
        data.flush()
        video.close()
    finally:
        bar.close()
        if video.writer is not None:
            video.writer.close()
    if shape is None:
        raise ExportError(f"{src.root} holds no episodes to export")
    (partial / "meta").mkdir(exist_ok=True)
    episodes_path = partial / EPISODES_PATH.format(chunk_index=0, file_index=0)
    episodes_path.parent.mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist(rows), episodes_path)
    _write_tasks(partial, tasks)
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": ROBOT_TYPE,
        "total_episodes": len(rows),
        "total_frames": total,
        "total_tasks": len(tasks),
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILE_MB,
        "video_files_size_in_mb": VIDEO_FILE_MB,
        "fps": CONTROL_HZ,
        "splits": _splits(src, [r["split"] for r in rows]),
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH,
        "features": features(key, shape, settings),
    }
    _write_json(partial / "meta" / "info.json", info)
    stats_json = {k: st.as_json() for k, st in stats.items()}
    stats_json[key] = image_stats.as_json()
    _write_json(partial / "meta" / "stats.json", stats_json)
    _write_json(
        partial / "meta" / "langpolicy.json",
        {
            "source": str(src.root.resolve()),
            "dataset_args": src.manifest.get("args", {}),
            "frames": "every step" if src.frames else "sub-task start image, held",
            "video": {
                "codec": settings.codec,
                "pix_fmt": settings.pix_fmt,
                "crf": settings.crf,
                "preset": settings.preset,
            },
        },
    )
    size = sum(p.stat().st_size for p in partial.rglob("*") if p.is_file())
    commit_output(partial, out)
    return LeRobotExportResult(
        out, len(rows), total, len(tasks), key, size, time.perf_counter() - t0
    )
