"""The detector's checkpoint, its input checks, and the candidates it hands the policy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from langpolicy.data.schema import CANDIDATE_DIM, MAX_CANDIDATES
from langpolicy.errors import CheckpointError, InvalidInputError
from langpolicy.perception.detection import Detection
from langpolicy.perception.detector import (
    Detector,
    DetectorPerception,
    load_detector,
    save_detector,
)
from langpolicy.perception.network import DetectorNet, NetworkConfig
from langpolicy.perception.oracle import OraclePerception
from langpolicy.sim.env import EnvConfig, TabletopEnv
from langpolicy.sim.objects import object_class
from langpolicy.sim.scene import sample_scene
from perception.conftest import TINY_NETWORK

SMALL = NetworkConfig(widths=(4, 4, 8, 8), head=4)


def test_checkpoint_round_trip_gives_the_same_detections(tmp_path: Path) -> None:
    det = Detector(DetectorNet(SMALL))
    save_detector(det, tmp_path / "d.safetensors", {"note": 1})
    again = load_detector(tmp_path / "d.safetensors")
    assert again.config == SMALL
    image = np.random.default_rng(0).integers(0, 255, (320, 569, 3), dtype=np.uint8)
    assert det.detect(image) == again.detect(image)


def test_empty_corrupted_and_missing_checkpoints_are_clear_errors(tmp_path: Path) -> None:
    (tmp_path / "empty.safetensors").write_bytes(b"")
    (tmp_path / "junk.safetensors").write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="empty"):
        load_detector(tmp_path / "empty.safetensors")
    with pytest.raises(CheckpointError, match="not a readable"):
        load_detector(tmp_path / "junk.safetensors")
    with pytest.raises(CheckpointError, match="not found"):
        load_detector(tmp_path / "missing.safetensors")


def test_images_of_the_wrong_size_or_type_are_refused() -> None:
    det = Detector(DetectorNet(TINY_NETWORK))
    with pytest.raises(InvalidInputError, match=r"\(320, 569, 3\)"):
        det.detect(np.zeros((100, 100, 3), dtype=np.uint8))
    with pytest.raises(InvalidInputError, match="uint8"):
        det.detect(np.zeros((320, 569, 3), dtype=np.float32))
    with pytest.raises(InvalidInputError, match="numpy array"):
        det.detect_batch([[1, 2, 3]])  # type: ignore[arg-type]


class _Fixed(Detector):
    """A detector that reports given detections (to test the perception around it)."""

    def __init__(self, dets: list[Detection]) -> None:
        super().__init__(DetectorNet(TINY_NETWORK))
        self.dets = dets

    def detect(self, image: np.ndarray) -> list[Detection]:
        return self.dets


def test_detector_candidates_have_the_oracles_structure_in_confidence_order() -> None:
    env = TabletopEnv(EnvConfig(), render_mode=None)
    scene = sample_scene(3)
    env.reset(options={"scene": scene})
    truth = [o for o in env.ground_truth() if o["bbox"] is not None]
    dets = [
        Detection(object_class(o["id"]).index, tuple(o["bbox"]), 0.99 - 0.1 * k)
        for k, o in enumerate(truth)
    ]
    dets.append(Detection(0, (0.0, 0.0, 0.05, 0.05), 0.55))  # a ghost in the corner
    perception = DetectorPerception(_Fixed(dets))
    target = scene.task.cup
    got = perception.candidates(env, env.render(), target)
    want = OraclePerception(np.random.default_rng(0)).candidates(env, env.render(), target)
    assert got.features.shape == want.features.shape == (MAX_CANDIDATES, CANDIDATE_DIM)
    assert got.mask.shape == want.mask.shape and got.mask.sum() == len(truth) + 1
    assert list(got.ids[: len(truth)]) == [o["id"] for o in truth]  # confidence order
    assert got.ids[len(truth)] == "unmatched:cup-red"
    assert got.ids[got.label] == target and want.ids[want.label] == target
    assert sorted(got.ids[: len(truth)]) == sorted(i for i in want.ids if i)
    env.close()


def test_a_target_no_candidate_matches_gets_label_minus_one() -> None:
    env = TabletopEnv(EnvConfig(), render_mode=None)
    scene = sample_scene(3)
    env.reset(options={"scene": scene})
    slots = DetectorPerception(_Fixed([])).candidates(env, env.render(), scene.task.cup)
    assert slots.label == -1 and not slots.mask.any()
    env.close()


def test_an_object_detected_with_the_wrong_class_keeps_its_id_and_the_predicted_class() -> None:
    from langpolicy.data.candidates import class_value_of

    env = TabletopEnv(EnvConfig(), render_mode=None)
    scene = sample_scene(3)
    env.reset(options={"scene": scene})
    target = scene.task.cup
    box = next(o["bbox"] for o in env.ground_truth() if o["id"] == target)
    wrong = object_class("bowl-large-round-pink").index  # a class not in the scene
    slots = DetectorPerception(_Fixed([Detection(wrong, tuple(box), 0.9)])).candidates(
        env, env.render(), target
    )
    assert slots.ids[0] == target and slots.label == 0  # the box says which object it is
    assert slots.features[0, 0] == class_value_of(wrong)  # the policy sees what was predicted
    assert slots.features[0, 0] != class_value_of(object_class(target).index)
    moved = tuple(float(v) + (0.3 if i % 2 == 0 else 0.0) for i, v in enumerate(box))
    far = DetectorPerception(_Fixed([Detection(wrong, moved, 0.9)])).candidates(  # type: ignore[arg-type]
        env, env.render(), target
    )
    assert far.ids[0] == "unmatched:bowl-large-round-pink" and far.label == -1
    env.close()


@pytest.mark.parametrize("version", ["0", "2", "1.0"])
def test_a_detector_of_another_version_is_refused(
    tmp_path: Path, version: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    import langpolicy.perception.detector as detector

    assert detector.DETECTOR_VERSION == 1
    monkeypatch.setattr(detector, "DETECTOR_VERSION", version)
    save_detector(Detector(DetectorNet(SMALL)), tmp_path / "d.safetensors")
    monkeypatch.undo()
    with pytest.raises(CheckpointError, match=f"detector version '{version}'.*reads version 1"):
        load_detector(tmp_path / "d.safetensors")


def test_a_policy_checkpoint_given_as_detector_says_so(tmp_path: Path) -> None:
    from langpolicy.policy.checkpoint import save_policy
    from policy.conftest import make_policy

    save_policy(make_policy(), tmp_path / "p.safetensors")
    with pytest.raises(CheckpointError, match=r"is a policy file, not a detector file"):
        load_detector(tmp_path / "p.safetensors")
