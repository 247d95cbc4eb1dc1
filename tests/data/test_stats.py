"""`dataset stats` gives the size of the recorded frames per episode (when there are any)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py

from langpolicy.data.generate import GenerateConfig
from langpolicy.data.manifest import load_manifest
from langpolicy.data.stats import compute_stats, format_stats


def test_frame_bytes_per_episode_are_reported(
    tmp_path: Path, fake_physics: Callable[..., Any]
) -> None:
    framed, plain = tmp_path / "framed", tmp_path / "plain"
    fake_physics(GenerateConfig(framed, 3, chunk_size=2, progress=False, frames=True))
    fake_physics(GenerateConfig(plain, 3, chunk_size=2, progress=False))
    expected = 0
    for entry in load_manifest(framed)["used"]:  # the mp4 bytes, counted with h5py here
        with h5py.File(framed / entry["file"]) as f:
            for name in ("pick", "pour"):
                expected += sum(len(v) for v in f[f"{name}/frames_mp4"][: entry["episodes_used"]])
    st = compute_stats(framed)
    assert st.frame_bytes == expected > 0
    assert f"frames at every step: {expected / 3 / 1e3:.1f} kB per episode (mp4)" in format_stats(
        st
    )
    st = compute_stats(plain)
    assert st.frame_bytes is None
    assert "frames at every step: none (`generate --frames` records them)" in format_stats(st)
