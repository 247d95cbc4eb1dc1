"""`langpolicy detect`: the shipped detector on a rendered scene; bad images are clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from langpolicy.cli import main
from langpolicy.sim.env import EnvConfig, TabletopEnv
from langpolicy.sim.scene import sample_scene


def test_detect_finds_the_objects_of_a_rendered_test_scene(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    env = TabletopEnv(EnvConfig())
    scene = sample_scene(1_000_003)
    _, info = env.reset(options={"scene": scene})
    truth = {o["id"]: o["bbox"] for o in env.ground_truth() if o["bbox"] is not None}
    env.close()
    Image.fromarray(info["image"]).save(tmp_path / "scene.png")
    code = main(["detect", str(tmp_path / "scene.png"), "--annotated", str(tmp_path / "a.png")])
    assert code == 0
    dets = json.loads(capsys.readouterr().out)
    assert sorted(d["class"] for d in dets) == sorted(truth)
    scores = [d["score"] for d in dets]
    assert scores == sorted(scores, reverse=True) and min(scores) >= 0.5
    for d in dets:
        assert np.abs(np.array(d["bbox"]) - np.array(truth[d["class"]])).max() < 0.02
    assert Image.open(tmp_path / "a.png").size == (569, 320)


def test_detect_refuses_a_wrong_size_or_unreadable_image(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    Image.new("RGB", (100, 80)).save(tmp_path / "small.png")
    (tmp_path / "junk.png").write_bytes(b"not an image")
    assert main(["detect", str(tmp_path / "small.png")]) != 0
    assert "(320, 569, 3)" in capsys.readouterr().err
    assert main(["detect", str(tmp_path / "junk.png")]) != 0
    assert "not a readable image" in capsys.readouterr().err
    assert main(["detect", str(tmp_path / "missing.png")]) != 0
    assert "not found" in capsys.readouterr().err
