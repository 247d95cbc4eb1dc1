"""Rendering the detector's image set: boxes, frame kinds, resume, refusals."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from langpolicy.errors import InvalidInputError
from langpolicy.perception.images import (
    ImageSetConfig,
    chunk_path,
    load_image_set,
    render_image_set,
)
from langpolicy.sim.scene import sample_scene


def test_rendered_set_holds_start_and_expert_frames_with_boxes(tmp_path: Path) -> None:
    cfg = ImageSetConfig(scenes=3, start=500, expert_fraction=1.0, chunk_size=2)
    n = render_image_set(tmp_path, cfg, workers=1)
    s = load_image_set(tmp_path)
    assert len(s) == n >= 3
    assert s.images.shape[1:] == (160, 284, 3) and s.images.dtype == np.uint8
    assert (s.kinds == 0).sum() == 3 and (s.kinds > 0).any()
    for i in range(n):
        k = s.classes[i] >= 0
        if s.kinds[i] == 0:  # the arm at home hides nothing
            assert k.sum() == len(sample_scene(int(s.seeds[i])).objects)
        b = s.boxes[i][k]
        assert ((b >= 0) & (b <= 1)).all() and (b[:, 2] > b[:, 0]).all()
    # Resume: a finished chunk is kept as is; a damaged one is redone.
    mtime = chunk_path(tmp_path, 0).stat().st_mtime_ns
    chunk_path(tmp_path, 1).write_bytes(b"broken")
    assert render_image_set(tmp_path, cfg, workers=1) == n
    assert chunk_path(tmp_path, 0).stat().st_mtime_ns == mtime
    with h5py.File(chunk_path(tmp_path, 1)) as h:
        assert len(h["images"]) > 0


def test_a_directory_of_another_config_or_test_seeds_are_refused(tmp_path: Path) -> None:
    render_image_set(tmp_path, ImageSetConfig(scenes=1, start=7, expert_fraction=0.0), 1)
    with pytest.raises(InvalidInputError, match="another directory"):
        render_image_set(tmp_path, ImageSetConfig(scenes=2, start=7), 1)
    with pytest.raises(InvalidInputError, match="test seeds"):
        ImageSetConfig(scenes=10, start=999_995)


def test_loading_names_a_damaged_chunk(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="no detector images"):
        load_image_set(tmp_path)
    chunk_path(tmp_path, 0).write_bytes(b"broken")
    with pytest.raises(InvalidInputError, match=r"images-00000\.h5"):
        load_image_set(tmp_path)
