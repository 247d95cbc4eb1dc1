"""The detector's candidates for a dataset: written as a sidecar, read back by the dataset."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

import langpolicy.perception.relabel as relabel
from data.conftest import real_dataset  # noqa: F401 (a fixture)
from langpolicy.data.dataset import DatasetConfig, DemonstrationDataset
from langpolicy.data.schema import DatasetError
from langpolicy.perception.detection import Detection
from langpolicy.perception.detector import Detector, save_detector
from langpolicy.perception.network import DetectorNet
from langpolicy.sim.objects import object_class
from perception.conftest import TINY_NETWORK


class _Truthful(Detector):
    """Reports each stored image's true objects, best first, plus one ghost."""

    def __init__(self, truth: dict[str, list[tuple[str, list[float]]]]) -> None:
        super().__init__(DetectorNet(TINY_NETWORK))
        self.truth = truth

    def detect(self, image: np.ndarray) -> list[Detection]:
        objects = self.truth[hashlib.sha1(image.tobytes()).hexdigest()]
        dets = [
            Detection(object_class(i).index, tuple(b), 0.99 - 0.05 * k)  # type: ignore[arg-type]
            for k, (i, b) in enumerate(objects)
        ]
        return [*dets, Detection(0, (0.0, 0.0, 0.02, 0.02), 0.51)]


def test_sidecar_candidates_replace_the_oracles_in_confidence_order(
    real_dataset: Path,  # noqa: F811
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    ds = DemonstrationDataset(real_dataset, DatasetConfig(images=True, shuffle_candidates=False))
    truth = {}
    for i in range(len(ds)):
        it = ds[i]
        m = it["candidate_mask"].numpy()
        objects = [
            (str(c), it["F"][k, 1:].tolist())
            for k, (c, ok) in enumerate(zip(it["candidate_ids"], m, strict=True))
            if ok
        ]
        truth[hashlib.sha1(it["image"].permute(1, 2, 0).numpy().tobytes()).hexdigest()] = objects
    ds.close()
    model = tmp_path / "d.safetensors"
    save_detector(Detector(DetectorNet(TINY_NETWORK)), model)
    monkeypatch.setattr(relabel, "load_detector", lambda _: _Truthful(truth))
    path, stats = relabel.label_dataset(real_dataset, model, progress=False)
    assert path.name == "candidates-detector.h5"
    assert stats["target_matched"] == 1.0 and stats["all_matched"] == 0.0  # the ghost
    oracle = DemonstrationDataset(real_dataset, DatasetConfig(shuffle_candidates=False))
    detected = DemonstrationDataset(real_dataset, DatasetConfig(candidates="detector"))
    assert len(detected) == len(oracle) > 0
    for i in range(len(oracle)):
        a, b = oracle[i], detected[i]
        k = int(a["candidate_mask"].sum())
        assert list(b["candidate_ids"][:k]) == list(a["candidate_ids"][:k])
        assert b["candidate_ids"][k] == "unmatched:cup-red"
        assert b["candidate_ids"][b["attention_label"]] == a["target"]
    path.unlink()


def test_a_missing_sidecar_is_an_error_that_says_how_to_make_it(
    real_dataset: Path,  # noqa: F811
) -> None:
    with pytest.raises(DatasetError, match="langpolicy detector label"):
        DemonstrationDataset(real_dataset, DatasetConfig(candidates="nothing-here"))
