"""MP4 video of RGB frames through the ffmpeg that imageio-ffmpeg ships: write, read, bytes.

H.264 in yuv444p: full-resolution colour (yuv420p would halve it, and the instructions
name small objects by colour) and any frame size, odd widths such as 569 included.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Final

import numpy as np

from langpolicy.errors import InvalidInputError, LangPolicyError

CODEC: Final[str] = "libx264"
PIX_FMT: Final[str] = "yuv444p"
DEFAULT_CRF: Final[int] = 18
"""x264 constant rate factor: 18 is near-transparent on these renders."""
PRESET: Final[str] = "veryfast"


class VideoError(LangPolicyError):
    """An mp4 cannot be written or decoded; the message names the file."""


@dataclass(frozen=True)
class VideoSettings:
    """Encoder settings, recorded beside every video written."""

    fps: int
    crf: int = DEFAULT_CRF
    codec: str = CODEC
    pix_fmt: str = PIX_FMT
    preset: str = PRESET

    def __post_init__(self) -> None:
        if self.fps < 1:
            raise InvalidInputError(f"fps must be >= 1, got {self.fps}")
        if not 0 <= self.crf <= 51:
            raise InvalidInputError(f"crf must be in [0, 51], got {self.crf}")


class Mp4Writer:
    """Append (H, W, 3) uint8 frames to an mp4; the size is fixed by the first frame."""

    def __init__(self, path: Path, settings: VideoSettings) -> None:
        self.path = Path(path)
        self.settings = settings
        self.frames = 0
        self.shape: tuple[int, int, int] | None = None
        self._gen: Any = None

    def _open(self, shape: tuple[int, int, int]) -> None:
        import imageio_ffmpeg

        s = self.settings
        self.shape = shape
        self._gen = imageio_ffmpeg.write_frames(
            str(self.path),
            (shape[1], shape[0]),
            pix_fmt_in="rgb24",
            pix_fmt_out=s.pix_fmt,
            fps=s.fps,
            codec=s.codec,
            quality=None,
            macro_block_size=1,
            ffmpeg_log_level="error",
            # bitexact: no encoder string or timestamps that differ between runs
            output_params=["-crf", str(s.crf), "-preset", s.preset, "-fflags", "+bitexact"],
        )
        self._gen.send(None)

    def append(self, frame: np.ndarray) -> None:
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise InvalidInputError(
                f"frame must be (H, W, 3) uint8, got {frame.shape} {frame.dtype}"
            )
        if self._gen is None:
            self._open((frame.shape[0], frame.shape[1], 3))
        elif frame.shape != self.shape:
            raise InvalidInputError(f"frame shape {frame.shape} differs from {self.shape}")
        try:
            self._gen.send(np.ascontiguousarray(frame).tobytes())
        except (OSError, RuntimeError) as err:
            raise VideoError(f"writing {self.path} failed: {err}") from err
        self.frames += 1

    def extend(self, frames: Iterable[np.ndarray]) -> None:
        for frame in frames:
            self.append(frame)

    def close(self) -> None:
        if self._gen is not None:
            gen, self._gen = self._gen, None
            try:
                gen.close()
            except (OSError, RuntimeError) as err:
                raise VideoError(f"finishing {self.path} failed: {err}") from err

    def __enter__(self) -> Mp4Writer:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def read_frames(path: Path) -> Iterator[np.ndarray]:
    """The frames of an mp4 as (H, W, 3) uint8 arrays, in order."""
    import imageio_ffmpeg

    try:
        gen = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
        meta = gen.__next__()
    except (OSError, RuntimeError, StopIteration) as err:
        raise VideoError(f"{path} cannot be decoded as video: {err}") from err
    w, h = (int(v) for v in meta["size"])
    try:
        for raw in gen:
            yield np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3)
    finally:
        gen.close()


def encode_mp4(frames: Iterable[np.ndarray], settings: VideoSettings) -> bytes:
    """The mp4 bytes of `frames` (encoded through a temp file: ffmpeg's mp4 muxer seeks)."""
    fd, name = tempfile.mkstemp(suffix=".mp4")
    os.close(fd)
    try:
        with Mp4Writer(Path(name), settings) as writer:
            writer.extend(frames)
        if writer.frames == 0:
            raise InvalidInputError("encode_mp4 needs at least one frame")
        return Path(name).read_bytes()
    finally:
        Path(name).unlink(missing_ok=True)


def decode_mp4(data: bytes | np.ndarray) -> np.ndarray:
    """The (T, H, W, 3) uint8 frames of mp4 bytes."""
    raw = data.tobytes() if isinstance(data, np.ndarray) else bytes(data)
    fd, name = tempfile.mkstemp(suffix=".mp4")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
        return np.stack(list(read_frames(Path(name))))
    finally:
        Path(name).unlink(missing_ok=True)
