"""Export a dataset to the LeRobotDataset v3.0 layout (parquet frames, mp4 per camera, meta).

One langpolicy demonstration is one LeRobot episode: the pick's steps, then the pour's, at
the 20 Hz control rate. Each frame's task is its sub-task's sentence. The layout follows
LeRobot's `CODEBASE_VERSION = "v3.0"`; see docs/dataset.md ("Export") for the mapping.
Written with pyarrow and the ffmpeg of imageio-ffmpeg: the lerobot package is not needed.
"""

from __future__ import annotations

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
from langpolicy.data.export.layout import (
    CHUNKS_SIZE,
    DATA_FILE_MB,
    DATA_PATH,
    EPISODES_PATH,
    VIDEO_FILE_MB,
    VIDEO_PATH,
    DataWriter,
    VideoWriter,
    write_json,
    write_tasks,
)
from langpolicy.data.export.source import (
    SourceDataset,
    SourceEpisode,
    SourceSubtask,
    open_source,
)
from langpolicy.data.export.target import ExportError, commit_output, prepare_output
from langpolicy.data.schema import CANDIDATE_DIM, MAX_CANDIDATES
from langpolicy.data.video import DEFAULT_CRF, VideoSettings
from langpolicy.sim.robot import JOINT_NAMES

CODEBASE_VERSION: Final[str] = "v3.0"
ROBOT_TYPE: Final[str] = "ur5e"
"""A simulated arm with the UR5e's kinematics and a parallel-jaw gripper."""
CAMERA_EVERY_STEP: Final[str] = "observation.images.front"
"""The camera key when the dataset holds a frame at every step (`generate --frames`)."""
CAMERA_SUBTASK_START: Final[str] = "observation.images.subtask_start"
"""The camera key otherwise: each sub-task's start image, held over its steps (the image
the paper's policy perceives, once per sub-task)."""
STATS_FRAME_STRIDE: Final[int] = 10
"""Image statistics use every 10th frame."""
STATE_NAMES: Final[list[str]] = [*JOINT_NAMES, "gripper"]
ENVIRONMENT_STATE: Final[str] = "observation.environment_state"
"""LeRobot's key for the state of the world beside the robot: here the sub-task's
candidates, the objects visible in its start image (6 slots of class value / 22 and the
normalized box x0, y0, x1, y1; zeros in unused slots), held over its steps. These are the
ground-truth boxes the dataset stores, the candidates a policy is trained on."""
TARGET_CANDIDATE: Final[str] = "target_candidate"
"""The slot of `ENVIRONMENT_STATE` that the frame's sentence refers to (-1: not visible):
the label of an attention over the candidates."""
CANDIDATE_NAMES: Final[list[str]] = [
    f"candidate_{i}.{f}" for i in range(MAX_CANDIDATES) for f in ("class", "x0", "y0", "x1", "y1")
]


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
        ENVIRONMENT_STATE: {
            "dtype": "float32",
            "shape": [MAX_CANDIDATES * CANDIDATE_DIM],
            "names": CANDIDATE_NAMES,
        },
        TARGET_CANDIDATE: scalar("int64"),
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


def _vectors(rows: np.ndarray) -> pa.FixedSizeListArray:
    flat = pa.array(np.ascontiguousarray(rows, dtype=np.float32).reshape(-1), pa.float32())
    return pa.FixedSizeListArray.from_arrays(flat, rows.shape[1])


def _held(sub: SourceSubtask) -> np.ndarray:
    """(T, 30): the sub-task's candidates, the same at each of its steps."""
    return np.broadcast_to(sub.candidates.reshape(-1), (sub.length, sub.candidates.size))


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
        ENVIRONMENT_STATE: np.concatenate([_held(ep.pick), _held(ep.pour)]),  # (T, 30)
        TARGET_CANDIDATE: np.where(sub == 0, ep.pick.target_slot, ep.pour.target_slot).astype(
            np.int64
        ),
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


class _Export:
    """The export under way in OUT.partial: frames, videos and the metadata gathered."""

    def __init__(self, src: SourceDataset, partial: Path, settings: VideoSettings) -> None:
        self.src, self.partial, self.settings = src, partial, settings
        self.key = CAMERA_EVERY_STEP if src.frames else CAMERA_SUBTASK_START
        self.data, self.video = DataWriter(partial), VideoWriter(partial, self.key, settings)
        self.tasks: dict[str, int] = {}
        self.rows: list[dict[str, Any]] = []
        names = ("observation.state", "action", ENVIRONMENT_STATE, "phase", "timestamp")
        self.stats = {k: RunningStats() for k in names}
        self.image_stats = ImageStats()
        self.shape: tuple[int, int, int] | None = None
        self.total = 0

    def add(self, e: int, ep: SourceEpisode) -> None:
        ids = (
            self.tasks.setdefault(ep.pick.sentence, len(self.tasks)),
            self.tasks.setdefault(ep.pour.sentence, len(self.tasks)),
        )
        cols = _frame_columns(ep, e, self.total, ids)
        chunk, file = self.data.add(_table(cols))
        parts = [ep.pick.frames(), ep.pour.frames()]  # (T_pick | T_pour, H, W, 3)
        self.shape = self.shape or (parts[0].shape[1], parts[0].shape[2], parts[0].shape[3])
        self.rows.append(
            {
                "episode_index": e,
                "tasks": [ep.pick.sentence, ep.pour.sentence],
                "length": ep.length,
                "data/chunk_index": chunk,
                "data/file_index": file,
                "dataset_from_index": self.total,
                "dataset_to_index": self.total + ep.length,
                **self.video.add(parts),
                "meta/episodes/chunk_index": 0,
                "meta/episodes/file_index": 0,
                "seed": ep.seed,
                "split": ep.split,
            }
        )
        for name, st in self.stats.items():
            st.add(cols[name])
        for frames in parts:
            self.image_stats.add(frames[::STATS_FRAME_STRIDE])
        self.total += ep.length

    def finish(self) -> None:
        """Close the last files and write meta/."""
        self.data.flush()
        self.video.close()
        if self.shape is None:
            raise ExportError(f"{self.src.root} holds no episodes to export")
        meta = self.partial / "meta"
        episodes_path = self.partial / EPISODES_PATH.format(chunk_index=0, file_index=0)
        episodes_path.parent.mkdir(parents=True)
        pq.write_table(pa.Table.from_pylist(self.rows), episodes_path)
        write_tasks(self.partial, self.tasks)
        write_json(meta / "info.json", self.info(self.shape))
        stats = {k: st.as_json() for k, st in self.stats.items()}
        stats[self.key] = self.image_stats.as_json()
        write_json(meta / "stats.json", stats)
        s = self.settings
        provenance = {
            "source": str(self.src.root.resolve()),
            "dataset_args": self.src.manifest.get("args", {}),
            "frames": "every step" if self.src.frames else "sub-task start image, held",
            "video": {"codec": s.codec, "pix_fmt": s.pix_fmt, "crf": s.crf, "preset": s.preset},
        }
        write_json(meta / "langpolicy.json", provenance)

    def info(self, shape: tuple[int, int, int]) -> dict[str, Any]:
        return {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": ROBOT_TYPE,
            "total_episodes": len(self.rows),
            "total_frames": self.total,
            "total_tasks": len(self.tasks),
            "chunks_size": CHUNKS_SIZE,
            "data_files_size_in_mb": DATA_FILE_MB,
            "video_files_size_in_mb": VIDEO_FILE_MB,
            "fps": CONTROL_HZ,
            "splits": _splits(self.src, [r["split"] for r in self.rows]),
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH,
            "features": features(self.key, shape, self.settings),
        }

    def abort(self) -> None:
        if self.video.writer is not None:
            self.video.writer.close()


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
    complete dataset, an `out` that is a non-empty directory (unless `overwrite`), or a
    write that fails (disk full...).
    """
    t0 = time.perf_counter()
    src = open_source(Path(source), verify=verify)
    out = Path(out)
    partial = prepare_output(out, overwrite)
    job = _Export(src, partial, VideoSettings(CONTROL_HZ, crf))
    bar = tqdm(total=src.episodes, disable=not progress, unit="ep", desc=f"export {out.name}")
    try:
        for e, ep in enumerate(src):
            job.add(e, ep)
            bar.update(1)
        job.finish()
    except OSError as err:
        job.abort()
        raise ExportError(
            f"writing {partial} failed ({err.strerror or err}); {out} is unchanged, run the "
            "export again once the cause is fixed"
        ) from err
    except BaseException:
        job.abort()
        raise
    finally:
        bar.close()
    size = sum(p.stat().st_size for p in partial.rglob("*") if p.is_file())
    commit_output(partial, out)
    return LeRobotExportResult(
        out, len(job.rows), job.total, len(job.tasks), job.key, size, time.perf_counter() - t0
    )
