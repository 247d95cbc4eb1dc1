"""The LeRobot v3.0 export read back with pyarrow and imageio: every episode's states,
actions, phases, candidates, target slots and tasks equal the source chunks' (read by
`columns.read_records`, not by the exporter's reader), every video frame is its source
frame (within the codec's loss) and in its place, info.json describes the parquet columns,
tasks map to the sentences.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import imageio.v2 as imageio
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from langpolicy.cli import main
from langpolicy.data.columns import read_records
from langpolicy.data.export import export_dataset
from langpolicy.data.export.lerobot import (
    CAMERA_EVERY_STEP,
    CAMERA_SUBTASK_START,
    ENVIRONMENT_STATE,
    TARGET_CANDIDATE,
    LeRobotExportResult,
    export_lerobot,
)
from langpolicy.data.generate import GenerateConfig
from langpolicy.data.manifest import load_manifest
from langpolicy.data.record import decode_png
from langpolicy.data.schema import DatasetError, EpisodeRecord, SubtaskSample
from langpolicy.data.video import decode_mp4
from langpolicy.errors import UnknownNameError

from ..conftest import FAKE_FRAME_SHAPE

FPS = 20
MAX_MEAN_ERROR = 3.0
"""Mean absolute error (0..255) allowed between a decoded frame and its source: H.264 at
crf 18 in yuv444p gives about 0.7 on the renders (measured 2026-12)."""
MAX_MEAN_ERROR_NOISE = 20.0
"""The same for the fake frames: random 3x3 blocks, the codec's worst case (about 10)."""


def source_episodes(root: Path) -> list[EpisodeRecord]:
    """The dataset's episodes in manifest order, through the chunk reader of the dataset."""
    out: list[EpisodeRecord] = []
    for entry in load_manifest(root)["used"]:
        episodes, _ = read_records(root / entry["file"])
        out.extend(sorted(episodes, key=lambda e: e.seed)[: int(entry["episodes_used"])])
    return out


def read_table(root: Path, folder: str) -> pa.Table:
    return pa.concat_tables(pq.read_table(p) for p in sorted((root / folder).glob("*/*.parquet")))


def arrow_dtype(arrow: pa.DataType) -> str:
    return np.dtype(arrow.to_pandas_dtype()).name


@functools.cache
def read_video(path: Path) -> np.ndarray:
    with imageio.get_reader(str(path), format="FFMPEG") as reader:  # type: ignore[no-untyped-call]
        return np.stack([np.asarray(f) for f in reader])


def episode_frames(out: Path, info: dict[str, Any], row: dict[str, Any], key: str) -> np.ndarray:
    path = out / info["video_path"].format(
        video_key=key,
        chunk_index=row[f"videos/{key}/chunk_index"],
        file_index=row[f"videos/{key}/file_index"],
    )
    video = read_video(path)
    lo = round(row[f"videos/{key}/from_timestamp"] * FPS)
    hi = round(row[f"videos/{key}/to_timestamp"] * FPS)
    assert hi - lo == row["length"]
    return video[lo:hi]


def check_round_trip(
    src: Path, out: Path, expected_frames: Callable[[EpisodeRecord], np.ndarray], tol: float
) -> None:
    """Everything the export holds against the source dataset, episode by episode."""
    info = json.loads((out / "meta" / "info.json").read_text())
    data = read_table(out, "data").to_pydict()
    episodes = read_table(out, "meta/episodes").to_pylist()
    tasks = pq.read_table(out / "meta" / "tasks.parquet").to_pydict()
    task_of = dict(zip(tasks["task_index"], tasks["task"], strict=True))
    key = next(k for k, f in info["features"].items() if f["dtype"] == "video")
    sources = source_episodes(src)
    assert len(episodes) == len(sources) == info["total_episodes"]
    assert len(data["index"]) == info["total_frames"]
    assert data["index"] == list(range(info["total_frames"]))
    for e, (row, ep) in enumerate(zip(episodes, sources, strict=True)):
        t1, t2 = len(ep.pick.states), len(ep.pour.states)
        lo, hi = row["dataset_from_index"], row["dataset_to_index"]
        assert (row["episode_index"], row["seed"], row["length"]) == (e, ep.seed, t1 + t2)
        assert hi - lo == t1 + t2
        assert row["tasks"] == [ep.pick.sentence, ep.pour.sentence]
        np.testing.assert_array_equal(
            np.array(data["observation.state"][lo:hi], dtype=np.float32),
            np.concatenate([ep.pick.states, ep.pour.states]),
        )
        np.testing.assert_array_equal(
            np.array(data["action"][lo:hi], dtype=np.float32),
            np.concatenate([ep.pick.commands, ep.pour.commands]),
        )
        np.testing.assert_array_equal(
            np.array(data["phase"][lo:hi], dtype=np.float32),
            np.concatenate([ep.pick.phase, ep.pour.phase]),
        )
        np.testing.assert_array_equal(
            np.array(data[ENVIRONMENT_STATE][lo:hi], dtype=np.float32),
            np.concatenate([held_candidates(ep.pick, t1), held_candidates(ep.pour, t2)]),
        )
        assert data[TARGET_CANDIDATE][lo:hi] == (
            [ep.pick.target_slot] * t1 + [ep.pour.target_slot] * t2
        )
        assert data["episode_index"][lo:hi] == [e] * (t1 + t2)
        assert data["frame_index"][lo:hi] == list(range(t1 + t2))
        np.testing.assert_allclose(data["timestamp"][lo:hi], np.arange(t1 + t2) / FPS, atol=1e-6)
        assert data["subtask_index"][lo:hi] == [0] * t1 + [1] * t2
        sentences = [task_of[i] for i in data["task_index"][lo:hi]]
        assert sentences == [ep.pick.sentence] * t1 + [ep.pour.sentence] * t2
        check_frames(episode_frames(out, info, row, key), expected_frames(ep), tol)


def held_candidates(sub: SubtaskSample, steps: int) -> np.ndarray:
    """(steps, 30): the stored candidates in their order, class index / 22 then the box,
    zeros past the last, the same at every step of the sub-task."""
    rows = np.zeros((6, 5), dtype=np.float32)
    for i, c in enumerate(sub.candidates):
        rows[i] = (c.class_index / 22, *c.bbox)
    return np.broadcast_to(rows.reshape(-1), (steps, 30))


def check_frames(decoded: np.ndarray, source: np.ndarray, tol: float) -> None:
    """Same count and shape; each frame close to its source and closer to it than to the
    source frames before and after it (where those differ), so the order is right."""
    assert decoded.shape == source.shape

    def mean_abs(a: np.ndarray, b: np.ndarray) -> float:  # one frame at a time: small memory
        return float(np.abs(a.astype(np.int16) - b.astype(np.int16)).mean())

    err = [mean_abs(decoded[t], source[t]) for t in range(len(source))]
    assert max(err) < tol, max(err)
    for t in range(len(source)):
        for n in (t - 1, t + 1):
            if 0 <= n < len(source) and not np.array_equal(source[n], source[t]):
                other = mean_abs(decoded[t], source[n])
                assert err[t] < other, (t, n, err[t], other)


def held_start_images(ep: EpisodeRecord) -> np.ndarray:
    pick, pour = decode_png(ep.pick.image_png), decode_png(ep.pour.image_png)
    t1, t2 = len(ep.pick.states), len(ep.pour.states)
    return np.concatenate(
        [np.broadcast_to(pick, (t1, *pick.shape)), np.broadcast_to(pour, (t2, *pour.shape))]
    )


def recorded_frames(ep: EpisodeRecord) -> np.ndarray:
    return np.concatenate([decode_mp4(ep.pick.frames_mp4), decode_mp4(ep.pour.frames_mp4)])


@pytest.fixture(scope="module")
def real_export(real_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("lerobot") / "real"
    result = export_lerobot(real_dataset, out, progress=False)
    assert isinstance(result, LeRobotExportResult) and result.out == out
    return out


@pytest.fixture
def frames_dataset(tmp_path: Path, fake_physics: Callable[..., Any]) -> Path:
    """3 fake episodes with a recorded frame at every step, one failure, chunks of 2."""
    root = tmp_path / "frames"
    cfg = GenerateConfig(root, 3, seed=0, chunk_size=2, progress=False, frames=True)
    assert fake_physics(cfg, failing=(1,)).complete
    return root


def test_real_dataset_round_trip_with_held_start_images(
    real_dataset: Path, real_export: Path
) -> None:
    check_round_trip(real_dataset, real_export, held_start_images, MAX_MEAN_ERROR)
    info = json.loads((real_export / "meta" / "info.json").read_text())
    assert info["features"][CAMERA_SUBTASK_START]["shape"] == [320, 569, 3]


def test_recorded_frames_round_trip_in_order(frames_dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "lr"
    result = export_lerobot(frames_dataset, out, progress=False)
    assert result.video_key == CAMERA_EVERY_STEP and result.episodes == 3
    check_round_trip(frames_dataset, out, recorded_frames, MAX_MEAN_ERROR_NOISE)
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["features"][CAMERA_EVERY_STEP]["shape"] == list(FAKE_FRAME_SHAPE)


def test_info_json_describes_the_parquet_columns(real_export: Path) -> None:
    info = json.loads((real_export / "meta" / "info.json").read_text())
    table = read_table(real_export, "data")
    columns = {k: f for k, f in info["features"].items() if f["dtype"] != "video"}
    assert set(columns) == set(table.column_names)
    for name, feature in columns.items():
        arrow = table.schema.field(name).type
        if feature["shape"] == [1]:
            assert arrow_dtype(arrow) == feature["dtype"], name
        else:
            assert pa.types.is_fixed_size_list(arrow) and arrow.list_size == feature["shape"][0]
            assert arrow_dtype(arrow.value_type) == feature["dtype"]
            assert len(feature["names"]) == feature["shape"][0]
    assert info["codebase_version"] == "v3.0" and info["fps"] == FPS
    assert info["total_frames"] == table.num_rows and info["robot_type"] == "ur5e"
    assert info["splits"] == {"train": f"0:{info['total_episodes']}"}
    video = [k for k, f in info["features"].items() if f["dtype"] == "video"]
    paths = [info["data_path"].format(chunk_index=0, file_index=0)] + [
        info["video_path"].format(video_key=k, chunk_index=0, file_index=0) for k in video
    ]
    assert all((real_export / p).is_file() for p in paths)


def test_tasks_are_the_sentences_indexed_as_lerobot_reads_them(
    real_dataset: Path, real_export: Path
) -> None:
    tasks = pq.read_table(real_export / "meta" / "tasks.parquet").to_pydict()
    sentences = [
        s for ep in source_episodes(real_dataset) for s in (ep.pick.sentence, ep.pour.sentence)
    ]
    assert tasks["task"] == list(dict.fromkeys(sentences))
    assert tasks["task_index"] == list(range(len(tasks["task"])))
    pd = pytest.importorskip("pandas")
    frame = pd.read_parquet(real_export / "meta" / "tasks.parquet")
    assert frame.index.name == "task" and list(frame.index) == tasks["task"]
    assert int(frame.loc[tasks["task"][1], "task_index"]) == 1


def test_stats_json_matches_numpy_on_the_source(real_dataset: Path, real_export: Path) -> None:
    stats = json.loads((real_export / "meta" / "stats.json").read_text())
    eps = source_episodes(real_dataset)
    states = np.concatenate([np.concatenate([e.pick.states, e.pour.states]) for e in eps])
    s = stats["observation.state"]
    np.testing.assert_allclose(s["mean"], states.astype(np.float64).mean(0), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(s["std"], states.astype(np.float64).std(0), rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(np.array(s["min"], dtype=np.float32), states.min(0))
    assert s["count"] == [len(states)]
    image = np.array(stats[CAMERA_SUBTASK_START]["mean"])
    assert image.shape == (3, 1, 1) and ((image > 0) & (image < 1)).all()


def test_cli_exports_and_refuses_a_non_empty_out(
    real_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    args = ["dataset", "export", str(real_dataset), "--format", "lerobot", "--out", str(out)]
    assert main([*args, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "not empty" in err and "--overwrite" in err and len(err.splitlines()) == 1
    assert (out / "keep.txt").read_text() == "mine"
    assert main([*args, "--no-progress", "--overwrite"]) == 0
    assert "exported" in capsys.readouterr().out
    assert not (out / "keep.txt").exists() and (out / "meta" / "info.json").is_file()
    assert not (tmp_path / "out.partial").exists()


def test_unknown_format_lists_the_valid_ones(real_dataset: Path, tmp_path: Path) -> None:
    with pytest.raises(UnknownNameError, match="'lerobot'"):
        export_dataset("rlds", real_dataset, tmp_path / "x")
    with pytest.raises(SystemExit) as exit_info:
        main(["dataset", "export", str(real_dataset), "--format", "rlds", "--out", "x"])
    assert exit_info.value.code == 2


def test_a_directory_that_is_not_a_complete_dataset_is_refused(
    tmp_path: Path, fake_physics: Callable[..., Any]
) -> None:
    with pytest.raises(DatasetError, match="does not exist"):
        export_lerobot(tmp_path / "nothing", tmp_path / "o", progress=False)
    (tmp_path / "plain").mkdir()
    with pytest.raises(DatasetError, match=r"no manifest\.json"):
        export_lerobot(tmp_path / "plain", tmp_path / "o", progress=False)
    root = tmp_path / "ds"
    with pytest.raises(RuntimeError, match="simulated crash"):
        fake_physics(GenerateConfig(root, 3, chunk_size=2, progress=False), raise_at=2)
    with pytest.raises(DatasetError, match="not complete"):
        export_lerobot(root, tmp_path / "o", progress=False)
    assert not (tmp_path / "o").exists() and not (tmp_path / "o.partial").exists()


def test_a_failed_export_leaves_out_as_it_was(
    frames_dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    export_lerobot(frames_dataset, out, progress=False)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    from langpolicy.data.export import lerobot

    def broken(*args: Any, **kw: Any) -> Any:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(lerobot, "write_tasks", broken)
    with pytest.raises(DatasetError, match=r"No space left on device.*is unchanged"):
        export_lerobot(frames_dataset, out, overwrite=True, progress=False)
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    monkeypatch.undo()
    export_lerobot(frames_dataset, out, overwrite=True, progress=False)  # replaces the partial
    assert not (tmp_path / "out.partial").exists()
