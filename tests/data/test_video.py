"""mp4 of RGB frames: an odd-width round trip keeps size, order and (nearly) the pixels;
the same frames give the same bytes; bad frames, bad settings and bad files are refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from langpolicy.data.video import (
    Mp4Writer,
    VideoError,
    VideoSettings,
    decode_mp4,
    encode_mp4,
    read_frames,
)
from langpolicy.errors import InvalidInputError


def smooth_frames(t: int, h: int = 20, w: int = 31) -> np.ndarray:
    """(t, h, w, 3) uint8 gradients whose phase moves with t: each frame distinct."""
    y, x = np.mgrid[0:h, 0:w]
    frames = [
        np.stack([(x * 7 + 40 * k) % 256, (y * 11 + 25 * k) % 256, (x + y + 60 * k) % 256], -1)
        for k in range(t)
    ]
    return np.clip(np.asarray(frames), 40, 215).astype(np.uint8)


def test_round_trip_keeps_the_odd_size_the_order_and_the_pixels() -> None:
    frames = smooth_frames(6)
    decoded = decode_mp4(encode_mp4(frames, VideoSettings(20)))
    assert decoded.shape == frames.shape == (6, 20, 31, 3)
    err = np.abs(decoded.astype(int) - frames).mean(axis=(1, 2, 3))
    assert err.max() < 6.0, err
    for t in range(1, 6):  # each frame is nearer its own source than the previous one
        assert err[t] < np.abs(decoded[t].astype(int) - frames[t - 1]).mean()


def test_the_same_frames_give_the_same_bytes() -> None:
    frames = smooth_frames(4)
    assert encode_mp4(frames, VideoSettings(20)) == encode_mp4(frames, VideoSettings(20))


def test_bad_frames_are_refused(tmp_path: Path) -> None:
    with Mp4Writer(tmp_path / "a.mp4", VideoSettings(20)) as writer:
        with pytest.raises(InvalidInputError, match=r"\(H, W, 3\) uint8"):
            writer.append(np.zeros((4, 4, 3), dtype=np.float32))
        with pytest.raises(InvalidInputError, match=r"\(H, W, 3\) uint8"):
            writer.append(np.zeros((4, 4), dtype=np.uint8))
        writer.append(np.zeros((4, 6, 3), dtype=np.uint8))
        with pytest.raises(InvalidInputError, match="differs"):
            writer.append(np.zeros((4, 8, 3), dtype=np.uint8))
    assert writer.frames == 1
    with pytest.raises(InvalidInputError, match="at least one frame"):
        encode_mp4([], VideoSettings(20))


@pytest.mark.parametrize(
    ("fps", "crf", "ok"),
    [(1, 0, True), (20, 51, True), (0, 18, False), (20, -1, False), (20, 52, False)],
)
def test_settings_edges(fps: int, crf: int, ok: bool) -> None:
    if ok:
        assert VideoSettings(fps, crf).crf == crf
    else:
        with pytest.raises(InvalidInputError):
            VideoSettings(fps, crf)


def test_a_file_that_is_not_a_video_is_a_video_error(tmp_path: Path) -> None:
    path = tmp_path / "bad.mp4"
    path.write_bytes(b"not a video at all")
    with pytest.raises(VideoError, match=r"bad\.mp4"):
        list(read_frames(path))
