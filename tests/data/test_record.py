"""Seed to record without physics: sentences from the language stream, held-out words, counts."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from langpolicy.data.record import (
    candidates,
    decode_png,
    encode_png,
    failure_of,
    particle_counts,
    record_of,
)
from langpolicy.errors import InvalidInputError
from langpolicy.expert.rollout import ExpertEpisode, SubtaskRecord
from langpolicy.lang.describe import describe_pick
from langpolicy.lang.vocabulary import HELDOUT_WORDS
from langpolicy.sim.scene import sample_scene


def _episode(seed: int, status: str = "ok", pour_ok: bool = True) -> ExpertEpisode:
    scene = sample_scene(seed)
    objects: list[dict[str, Any]] = [
        {"id": o.id, "position": list(o.position), "yaw": o.yaw, "bbox": [0.1, 0.2, 0.3, 0.4]}
        for o in scene.objects
    ]
    objects[-1]["bbox"] = None  # not visible
    image = np.zeros((4, 6, 3), dtype=np.uint8)
    subs = [
        SubtaskRecord(name, image, objects, np.ones((t, 7)), np.ones((t, 7)), ok)
        for name, t, ok in (("pick", 5, True), ("pour", 7, pour_ok))
    ]
    particles = {
        "total": 24,
        "in_cup": 10,
        "left_cup": 14,
        "in_bowl": {scene.task.bowl: 12, "other": 1},
        "elsewhere": 1,
        "in_target": 12,
    }
    return ExpertEpisode(scene, subs[0], subs[1], particles, status)  # type: ignore[arg-type]


def test_record_uses_the_language_stream_of_the_seed() -> None:
    rec = record_of(_episode(4), heldout_words=False)
    scene = sample_scene(4)
    want = describe_pick(
        [o.cls for o in scene.objects], scene.task.cup, np.random.default_rng([4, 5])
    )
    assert rec.pick.sentence == want.text and rec.pick.features == want.features
    assert rec.pick.target == scene.task.cup and rec.pour.target == scene.task.bowl
    assert rec.pour.quantity == scene.task.quantity and rec.pick.quantity == ""
    assert rec.pick.states.dtype == np.float32 and rec.pick.phase[-1] == 1.0
    assert len(rec.pick.candidates) == len(scene.objects) - 1  # the hidden one is no candidate
    assert rec.objects[-1].bbox is None and rec.split == "train"
    assert rec.poured_fraction == pytest.approx(14 / 24)
    again = record_of(_episode(4), heldout_words=False)  # a pure function of the seed
    assert (again.pick.sentence, again.pour.sentence) == (rec.pick.sentence, rec.pour.sentence)


def test_heldout_words_appear_only_when_asked() -> None:
    def text(rec: Any) -> str:
        return f" {rec.pick.sentence} {rec.pour.sentence} "

    for seed in range(12):
        plain = text(record_of(_episode(seed), heldout_words=False))
        assert not any(f" {w} " in plain for w in HELDOUT_WORDS), plain
        held = text(record_of(_episode(seed), heldout_words=True))
        assert any(f" {w} " in held for w in HELDOUT_WORDS), held


def test_particle_counts_split_the_bowls() -> None:
    counts = particle_counts(_episode(1).particles)
    assert counts == {
        "particles_total": 24,
        "particles_in_cup": 10,
        "particles_in_target": 12,
        "particles_in_other_bowls": 1,
        "particles_elsewhere": 1,
    }


def test_failures_name_what_failed() -> None:
    assert failure_of(3, _episode(3, pour_ok=False)).status == "pour"
    blown = failure_of(3, _episode(3, status="blowup"))
    assert (blown.status, blown.pick_success) == ("blowup", True)


def test_png_round_trip_and_candidates() -> None:
    image = np.random.default_rng(0).integers(0, 255, (5, 7, 3), dtype=np.uint8)
    assert np.array_equal(decode_png(encode_png(image)), image)
    with pytest.raises(InvalidInputError, match=r"\(H, W, 3\) uint8"):
        encode_png(image.astype(np.float32))
    got = candidates([{"id": "cup-red", "bbox": [0, 0, 1, 1]}, {"id": "cup-blue", "bbox": None}])
    assert [(c.id, c.class_index) for c in got] == [("cup-red", 0)]
