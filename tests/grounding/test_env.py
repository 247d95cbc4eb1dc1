"""The gymnasium env offers the grounding check: what the camera sees (the oracle's objects in
the image, or the detector's), and the answer for the sub-task asked."""

from __future__ import annotations

import numpy as np
import pytest

from langpolicy.grounding.env import GroundingCheck
from langpolicy.grounding.parser import Grounder, load_grounder
from langpolicy.sim.env import TabletopEnv
from langpolicy.sim.objects import object_class


def test_the_wrapped_env_grounds_against_the_scene_it_was_reset_to() -> None:
    env = GroundingCheck(TabletopEnv(render_mode=None))
    env.reset(seed=1000005)  # cup-green, cup-red, two pink bowls among four
    assert {s.id for s in env.seen()} >= {"cup-green", "cup-red"}
    ok = env.ground("grab the green mug", "pick")
    assert (ok.status, ok.target) == ("ok", "cup-green")
    assert env.ground("pick up the blue cup", "pick").status == "no_match"
    both = env.ground("pour some into the pink bowl", "pour")
    assert both.status == "ambiguous" and len(both.matches) == 2
    env.close()


def test_the_oracle_places_each_object_where_its_box_is_so_left_and_right_hold() -> None:
    env = GroundingCheck(TabletopEnv(render_mode=None))
    env.reset(seed=1000005)  # cup-green, cup-red
    boxes = {o["id"]: o["bbox"] for o in env.unwrapped.ground_truth() if o.get("bbox")}
    seen = {s.id: s.x for s in env.seen()}
    for oid, (x0, _, x1, _) in boxes.items():
        assert seen[oid] == pytest.approx((x0 + x1) / 2)
    left, right = sorted(("cup-green", "cup-red"), key=lambda c: seen[c])
    assert env.ground("grab the cup on the left", "pick").target == left
    assert env.ground("grab the rightmost cup", "pick").target == right
    env.close()


class _Slots:
    """Candidate slots as the detector gives them: one cup, one bowl, an empty slot."""

    ids = ("cup-blue", "unmatched:bowl-large-round-pink", "")
    features = np.zeros((3, 5), dtype=np.float32)
    mask = np.array([True, True, False])


class _FakeDetector:
    def __init__(self) -> None:
        self.calls: list[tuple[int, str]] = []
        self.envs: list[object] = []

    def candidates(self, env: object, image: np.ndarray, target_id: str) -> _Slots:
        self.calls.append((image.shape[0], target_id))
        self.envs.append(env)
        return _Slots()


_Slots.features[0, 0] = object_class("cup-blue").index / 22
_Slots.features[1, 0] = object_class("bowl-large-round-pink").index / 22
_Slots.features[0, [1, 3]] = (0.6, 0.8)  # box from x 0.6 to 0.8


def test_with_the_detector_the_objects_are_its_detections_in_the_camera_image() -> None:
    env = GroundingCheck(TabletopEnv(render_mode=None), perception="detector")
    env.reset(seed=1000005)
    detector = _FakeDetector()
    env._detector = detector  # stands in for the shipped detector, loaded on first use
    seen = env.seen()
    assert [(s.id, s.cls.id) for s in seen] == [
        ("cup-blue", "cup-blue"),
        ("unmatched:bowl-large-round-pink", "bowl-large-round-pink"),
    ]
    assert seen[0].x == pytest.approx(0.7)
    assert detector.calls == [(320, "")]  # the current camera image, no target hint
    assert detector.envs == [env.unwrapped]
    ok = env.ground("grab the blue cup", "pick")  # a cup the oracle would not see
    assert (ok.status, ok.target) == ("ok", "cup-blue")
    assert env.ground("grab the blue cup", "pour").status != "ok"  # the sub-task is passed on
    env.close()


def test_objects_outside_the_camera_image_are_not_seen() -> None:
    env = GroundingCheck(TabletopEnv(render_mode=None))
    env.reset(seed=1000005)
    truth = env.unwrapped.ground_truth()
    hidden = truth[0]["id"]
    env.unwrapped.ground_truth = lambda: [  # type: ignore[method-assign]
        {**o, "bbox": None} if o["id"] == hidden else o for o in truth
    ]
    ids = [s.id for s in env.seen()]
    assert hidden not in ids and len(ids) == len(truth) - 1
    assert env.perception == "oracle"  # the default
    env.close()


def test_a_given_grounder_is_the_one_used() -> None:
    shipped = load_grounder()
    mine = Grounder(shipped.net, {"mine": True}, shipped.vocabulary)
    env = GroundingCheck(TabletopEnv(render_mode=None), grounder=mine)
    assert env.grounder is mine
    assert GroundingCheck(TabletopEnv(render_mode=None)).grounder is shipped


def test_the_detector_is_loaded_once_on_first_use(monkeypatch: pytest.MonkeyPatch) -> None:
    from langpolicy.perception.detector import DetectorPerception

    loaded: list[_FakeDetector] = []

    def load(cls: type) -> _FakeDetector:
        loaded.append(_FakeDetector())
        return loaded[-1]

    monkeypatch.setattr(DetectorPerception, "load", classmethod(load))
    env = GroundingCheck(TabletopEnv(render_mode=None), perception="detector")
    env.reset(seed=1000005)
    assert loaded == []  # not before it is needed
    env.seen()
    env.seen()
    assert len(loaded) == 1 and len(loaded[0].calls) == 2
    env.close()
