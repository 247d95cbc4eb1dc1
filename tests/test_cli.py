"""The command line: `langpolicy scene` JSON, the PNG render, held-out lighting, bad seeds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from langpolicy.cli import build_parser, main
from langpolicy.sim.objects import object_class
from langpolicy.sim.scene import sample_scene

OBJECT_KEYS = {"id", "kind", "color", "size", "shape", "position", "yaw", "bbox"}


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_scene_prints_the_seed_objects_and_task_and_writes_the_png(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    png = tmp_path / "s.png"
    payload = _run(capsys, "scene", "--seed", "7", "--image", str(png))
    assert set(payload) == {"seed", "objects", "task"}
    assert payload["seed"] == 7
    scene = sample_scene(7)
    assert [o["id"] for o in payload["objects"]] == list(scene.ids)
    assert payload["task"] == {
        "cup": scene.task.cup,
        "bowl": scene.task.bowl,
        "quantity": scene.task.quantity,
    }
    for obj in payload["objects"]:
        assert set(obj) == OBJECT_KEYS
        cls = object_class(obj["id"])
        assert (obj["kind"], obj["color"]) == (cls.kind, cls.color)
        if obj["kind"] == "cup":
            assert obj["size"] is None and obj["shape"] is None
        else:
            assert obj["size"] in ("large", "small")
            assert obj["shape"] in ("round", "square")
        assert len(obj["position"]) == 3
        x0, y0, x1, y1 = obj["bbox"]
        assert 0.0 <= x0 < x1 <= 1.0
        assert 0.0 <= y0 < y1 <= 1.0
    with Image.open(png) as img:
        assert img.size == (569, 320)
        assert img.mode == "RGB"
        assert np.asarray(img).std() > 10.0


def test_scene_without_image_writes_no_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    payload = _run(capsys, "scene", "--seed", "3")
    assert payload["seed"] == 3
    assert list(tmp_path.iterdir()) == []


def test_illumination_renders_under_heldout_lighting_with_the_same_scene(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plain = _run(capsys, "scene", "--seed", "7", "--image", str(tmp_path / "a.png"))
    dark = _run(
        capsys, "scene", "--seed", "7", "--illumination", "--image", str(tmp_path / "b" / "c.png")
    )
    assert [o["id"] for o in dark["objects"]] == [o["id"] for o in plain["objects"]]
    assert dark["task"] == plain["task"]
    with Image.open(tmp_path / "a.png") as a, Image.open(tmp_path / "b" / "c.png") as b:
        assert b.size == (569, 320)
        diff = np.abs(np.asarray(a, dtype=int) - np.asarray(b, dtype=int)).mean()
    assert diff > 2.0


@pytest.mark.parametrize("seed", ["seven", "1.5", ""])
def test_non_integer_seed_is_an_argparse_error(
    seed: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        main(["scene", "--seed", seed])
    assert info.value.code == 2
    assert "seed must be an integer" in capsys.readouterr().err


def test_missing_seed_is_an_argparse_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["scene"])
    assert info.value.code == 2
    assert "--seed" in capsys.readouterr().err


@pytest.mark.parametrize("seed", ["-1", str(2**32)])
def test_out_of_range_seed_exits_2_with_a_message(
    seed: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["scene", "--seed", seed]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "langpolicy scene: error: seed must be an integer in [0, 4294967295]" in captured.err


def test_a_command_is_required(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main([])
    assert info.value.code == 2


def test_parser_defaults() -> None:
    args = build_parser().parse_args(["scene", "--seed", "4"])
    assert (args.seed, args.image, args.illumination) == (4, None, False)
    demo = build_parser().parse_args(["demo"])
    assert demo.seed is None and demo.model is None and demo.out == "langpolicy-demo"
