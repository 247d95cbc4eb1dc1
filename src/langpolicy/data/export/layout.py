"""The LeRobotDataset v3.0 file layout: where frames, videos and tasks go, and their writers.

Parquet files of whole episodes under data/, one mp4 stream per camera under videos/, both
numbered chunk-CCC/file-FFF with a new chunk folder every `CHUNKS_SIZE` files, and
meta/tasks.parquet indexed as LeRobot reads it. `data.export.lerobot` decides what goes
in them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Final

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from langpolicy.data.video import Mp4Writer, VideoSettings

CHUNKS_SIZE: Final[int] = 1000
"""Files per chunk folder (LeRobot's default)."""
DATA_FILE_MB: Final[int] = 100
VIDEO_FILE_MB: Final[int] = 200
DATA_PATH: Final[str] = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH: Final[str] = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH: Final[str] = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
TASKS_PATH: Final[str] = "meta/tasks.parquet"


class ChunkFiles:
    """chunk-CCC/file-FFF numbering: a new chunk folder every CHUNKS_SIZE files."""

    def __init__(self) -> None:
        self.chunk = 0
        self.file = 0

    def advance(self) -> None:
        self.file += 1
        if self.file == CHUNKS_SIZE:
            self.chunk, self.file = self.chunk + 1, 0


class DataWriter:
    """Frames into data/ parquet files of about DATA_FILE_MB each (whole episodes per file)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.files = ChunkFiles()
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


class VideoWriter:
    """Frames into videos/<key>/ mp4 files of about VIDEO_FILE_MB each (whole episodes)."""

    def __init__(self, root: Path, key: str, settings: VideoSettings) -> None:
        self.root, self.key, self.settings = root, key, settings
        self.files = ChunkFiles()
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
        path = self.writer.path  # ffmpeg creates it a little after the first frames
        if path.exists() and path.stat().st_size >= VIDEO_FILE_MB * 2**20:
            self.close()
        return row

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
            self.files.advance()


def write_tasks(root: Path, tasks: dict[str, int]) -> None:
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


def write_json(path: Path, data: dict[str, Any]) -> None:
    path.write_text(json.dumps(data, indent=4) + "\n", encoding="utf-8")
