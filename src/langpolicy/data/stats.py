"""Dataset statistics (counts, lengths, language mix, poured fractions) and a contact sheet."""

from __future__ import annotations

import textwrap
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from langpolicy.data import schema as S
from langpolicy.data.columns import read_columns
from langpolicy.data.manifest import load_manifest
from langpolicy.data.record import decode_png
from langpolicy.data.schema import CorruptChunkError, DatasetError
from langpolicy.data.shards import atomic_write, read_chunk_info
from langpolicy.lang.describe import FEATURE_SET_NAMES

HIST_BINS = 10


@dataclass
class DatasetStats:
    """What `langpolicy dataset stats` reports."""

    root: Path
    status: str
    reason: str
    args: dict[str, Any]
    episodes: int = 0
    splits: Counter[str] = field(default_factory=Counter)
    failures: Counter[str] = field(default_factory=Counter)
    lengths: dict[str, list[int]] = field(default_factory=lambda: {s: [] for s in S.SUBTASKS})
    feature_sets: dict[str, Counter[str]] = field(
        default_factory=lambda: {s: Counter() for s in S.SUBTASKS}
    )
    quantities: Counter[str] = field(default_factory=Counter)
    poured: dict[str, list[float]] = field(default_factory=dict)
    target_unseen: Counter[str] = field(default_factory=Counter)
    bytes: int = 0
    chunks: int = 0
    frame_bytes: int | None = None
    """Bytes of the recorded frames (mp4) of the used episodes; None without frames."""

    @property
    def n_failures(self) -> int:
        return sum(self.failures.values())

    @property
    def bytes_per_episode(self) -> float:
        return self.bytes / self.episodes if self.episodes else 0.0


def compute_stats(root: str | Path, verify: bool = True) -> DatasetStats:
    """Statistics of the episodes the manifest says make up the dataset (also if incomplete).

    A chunk that does not open, fails its checks or (with `verify`, the default) its
    checksum, or whose data do not decode, raises CorruptChunkError naming it; a damaged
    manifest raises DatasetError naming it. Nothing else escapes.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root} is not a dataset directory (no such directory)")
    manifest = load_manifest(root)
    try:
        return _compute(root, manifest, verify)
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise DatasetError(
            f"{root / S.MANIFEST_NAME} is damaged ({type(err).__name__}: {err}); run "
            "`langpolicy generate` with the dataset's arguments again to rebuild it"
        ) from None


def _compute(root: Path, manifest: dict[str, Any], verify: bool) -> DatasetStats:
    st = DatasetStats(
        root, str(manifest.get("status")), str(manifest.get("reason", "")), manifest["args"]
    )
    last_seed = manifest.get("last_seed")
    used = manifest.get("used", [])
    for k, entry in enumerate(used):
        path = root / entry["file"]
        info = read_chunk_info(path, verify=verify)
        if info.digest != entry["sha256"]:
            raise CorruptChunkError(f"chunk {path} differs from the one in the manifest")
        take = int(entry["episodes_used"])
        st.bytes += info.bytes
        st.chunks += 1
        try:
            with h5py.File(path, "r") as f:
                cols = read_columns(f)
                if info.frames:
                    st.frame_bytes = (st.frame_bytes or 0) + _frame_bytes(f, take)
        except (OSError, KeyError, ValueError, TypeError) as err:  # e.g. a flip in gzip data
            raise CorruptChunkError(
                f"chunk {path} is damaged: its data do not decode ({type(err).__name__}: {err})"
            ) from None
        closing = k == len(used) - 1 and st.status == "complete"
        _add_chunk(st, cols, take, int(last_seed) if closing and last_seed is not None else None)
        st.episodes += take
    return st


def _add_chunk(st: DatasetStats, cols: dict[str, np.ndarray], take: int, cut: int | None) -> None:
    ep = S.G_EPISODE + "/"
    st.splits.update(str(s) for s in cols[ep + S.SPLIT][:take])
    for name in S.SUBTASKS:
        g = name + "/"
        st.lengths[name].extend(np.diff(cols[g + S.OFFSETS])[:take].tolist())
        st.feature_sets[name].update(str(v) for v in cols[g + S.FEATURES][:take])
        st.target_unseen[name] += int((cols[g + S.TARGET_SLOT][:take] < 0).sum())
    quantities = [str(q) for q in cols[ep + S.QUANTITY][:take]]
    st.quantities.update(quantities)
    for q, frac in zip(quantities, cols[ep + S.POURED_FRACTION][:take].tolist(), strict=True):
        st.poured.setdefault(q, []).append(float(frac))
    fail_seeds = cols[f"{S.G_FAILURE}/{S.SEED}"]
    statuses = cols[f"{S.G_FAILURE}/{S.FAIL_STATUS}"]
    for seed, status in zip(fail_seeds.tolist(), statuses, strict=True):
        if cut is None or seed < cut:
            st.failures[str(status)] += 1


def _frame_bytes(f: h5py.File, take: int) -> int:
    return sum(len(v) for name in S.SUBTASKS for v in f[f"{name}/{S.FRAMES_MP4}"][:take])


def _summary(values: list[int] | list[float], fmt: str) -> str:
    if not values:
        return "n/a"
    a = np.asarray(values, dtype=float)
    return f"min {a.min():{fmt}}  mean {a.mean():{fmt}}  max {a.max():{fmt}}"


def _histogram(values: list[float]) -> str:
    counts, _ = np.histogram(np.asarray(values), bins=HIST_BINS, range=(0.0, 1.0))
    return " ".join(str(int(c)) for c in counts)


def format_stats(st: DatasetStats) -> str:
    """The printed report."""
    a = st.args
    lines = [
        f"dataset {st.root}  (version {S.DATASET_VERSION}, status {st.status}"
        + (f": {st.reason}" if st.reason else "")
        + ")",
        f"arguments: seed {a.get('seed')}, episodes {a.get('episodes')}, "
        f"chunk size {a.get('chunk_size')}, heldout words {a.get('heldout_words')}",
        f"episodes: {st.episodes}  ("
        + ", ".join(f"{k} {v}" for k, v in sorted(st.splits.items()))
        + f")  in {st.chunks} chunks",
        f"expert failures: {st.n_failures}"
        + (" (" + ", ".join(f"{k} {v}" for k, v in sorted(st.failures.items())) + ")")
        * bool(st.failures)
        + (f"  = {st.n_failures / max(1, st.n_failures + st.episodes):.1%} of attempts"),
        f"size: {st.bytes / 1e6:.2f} MB, {st.bytes_per_episode / 1e3:.1f} kB per episode",
        "frames at every step: "
        + (
            "none (`generate --frames` records them)"
            if st.frame_bytes is None
            else f"{st.frame_bytes / max(1, st.episodes) / 1e3:.1f} kB per episode (mp4)"
        ),
        "steps per sub-task:",
    ]
    for name in S.SUBTASKS:
        lines.append(f"  {name:5s} {_summary(st.lengths[name], '.1f')}")
    lines.append("feature sets (" + " / ".join(S.SUBTASKS) + "):")
    for fs in FEATURE_SET_NAMES:
        counts = [st.feature_sets[name][fs] for name in S.SUBTASKS]
        lines.append(f"  {fs:6s} " + " / ".join(f"{c:5d}" for c in counts))
    lines.append("quantities: " + ", ".join(f"{k} {v}" for k, v in sorted(st.quantities.items())))
    lines.append(f"poured fraction per quantity ({HIST_BINS}-bin histogram over 0..1):")
    for q, values in sorted(st.poured.items()):
        lines.append(f"  {q:4s} n={len(values):<5d} {_summary(values, '.2f')}")
        lines.append(f"       [{_histogram(values)}]")
    unseen = sum(st.target_unseen.values())
    if unseen:
        lines.append(f"targets not visible in the start image: {dict(st.target_unseen)}")
    return "\n".join(lines)


def _wrap(text: str, width: int) -> list[str]:
    return textwrap.wrap(text, width=width) or [""]


def contact_sheet(root: str | Path, out: Path | None = None, n: int = 12, cols: int = 3) -> Path:
    """A grid of `n` pick-start images (half size) with both sentences; written atomically."""
    root = Path(root)
    manifest = load_manifest(root)
    out = out or root / S.CONTACT_SHEET_NAME
    tiles: list[tuple[np.ndarray, list[str]]] = []
    for entry in manifest.get("used", []):
        path = root / entry["file"]
        try:
            f = h5py.File(path, "r")
        except OSError as err:
            raise CorruptChunkError(f"chunk {path} cannot be opened as HDF5: {err}") from err
        with f:
            take = min(int(entry["episodes_used"]), n - len(tiles))
            for row in range(take):
                try:
                    image = decode_png(np.asarray(f[f"pick/{S.IMAGE_PNG}"][row]))
                    seed = int(f[f"{S.G_EPISODE}/{S.SEED}"][row])
                    pick = f[f"pick/{S.SENTENCE}"].asstr()[row]
                    pour = f[f"pour/{S.SENTENCE}"].asstr()[row]
                except Exception as err:  # h5py, zlib and PIL raise many kinds
                    raise CorruptChunkError(
                        f"chunk {path} is damaged: row {row} does not decode "
                        f"({type(err).__name__}: {err})"
                    ) from None
                tiles.append((image[::2, ::2], [f"seed {seed}", f"1. {pick}", f"2. {pour}"]))
        if len(tiles) >= n:
            break
    th, tw = (160, 285) if not tiles else tiles[0][0].shape[:2]
    text_h = 64
    rows = max(1, -(-len(tiles) // cols))
    sheet = Image.new("RGB", (cols * tw, rows * (th + text_h)), "white")
    draw = ImageDraw.Draw(sheet)
    try:
        font: Any = ImageFont.load_default(size=11)
    except TypeError:  # pragma: no cover - Pillow < 10.1 has only the bitmap font
        font = ImageFont.load_default()
    for k, (image, text) in enumerate(tiles):
        x, y = (k % cols) * tw, (k // cols) * (th + text_h)
        sheet.paste(Image.fromarray(image), (x, y))
        lines = [text[0]] + [ln for t in text[1:] for ln in _wrap(t, 44)]
        for j, line in enumerate(lines[:5]):
            draw.text((x + 4, y + th + 2 + 12 * j), line, fill=(0, 0, 0), font=font)
    atomic_write(out, lambda tmp: sheet.save(tmp, format="PNG"))
    return out
