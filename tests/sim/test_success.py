"""Success detectors: where teleported particles are counted, the pour rule, pick detection."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from langpolicy.sim.objects import object_class
from langpolicy.sim.robot import HOME_QPOS
from langpolicy.sim.scene import PlacedObject, Scene, Task, sample_scene
from langpolicy.sim.success import (
    PICK_HOLD_S,
    PICK_MIN_LIFT_M,
    POUR_MIN_IN_TARGET_FRACTION,
    POUR_MIN_LEFT_FRACTION,
    SUCCESS_CONSTANTS,
    ParticleCounts,
    PickDetector,
    count_particles,
    fingers_touch,
    tool_distances,
)
from langpolicy.sim.world import World

CUP = "cup-red"
ROUND = "bowl-large-round-blue"
SQUARE = "bowl-small-square-green"
SQUARE_YAW = 0.5
HOME_ACTION = np.r_[HOME_QPOS, 0.0]


def _world() -> World:
    objects = (
        PlacedObject(object_class(CUP), (0.60, -0.30, 0.0), float(np.arctan2(-0.30, 0.60))),
        PlacedObject(object_class(ROUND), (0.62, 0.05, 0.0)),
        PlacedObject(object_class(SQUARE), (0.55, 0.38, 0.0), SQUARE_YAW),
    )
    w = World(Scene(seed=0, objects=objects, task=Task(CUP, ROUND, "all")))
    w.reset()
    return w


def _teleport(w: World, particle: int, xyz: tuple[float, float, float]) -> None:
    w.place_particles(CUP, np.array([xyz]), which=np.array([particle]))


def _bowl_point(w: World, bowl: str, local_xy: tuple[float, float], z: float) -> tuple:
    obj = w.scene.object(bowl)
    c, s = np.cos(obj.yaw), np.sin(obj.yaw)
    x = obj.position[0] + c * local_xy[0] - s * local_xy[1]
    y = obj.position[1] + s * local_xy[0] + c * local_xy[1]
    return (x, y, z)


def _distribute(w: World) -> None:
    """10 particles into the round bowl, 4 into the yawed square one, 3 on the table."""
    for k in range(10):
        a = 2 * np.pi * k / 10
        _teleport(w, k, _bowl_point(w, ROUND, (0.05 * np.cos(a), 0.05 * np.sin(a)), 0.02))
    # Corners of the square bowl's interior in its own frame: outside it if yaw were ignored.
    for k, (sx, sy) in enumerate([(1, 1), (-1, 1), (-1, -1), (1, -1)]):
        _teleport(w, 10 + k, _bowl_point(w, SQUARE, (0.05 * sx, 0.05 * sy), 0.02))
    for k, xy in enumerate([(0.30, -0.60), (0.85, -0.10), (0.40, 0.10)]):
        _teleport(w, 14 + k, (*xy, 0.0075))
    mujoco.mj_forward(w.model, w.data)


def test_particles_start_in_the_cup() -> None:
    counts = count_particles(_world(), CUP)
    assert counts == ParticleCounts(total=24, in_cup=24, in_bowl={ROUND: 0, SQUARE: 0})
    assert counts.left_cup == 0 and counts.elsewhere == 0


def test_teleported_particles_are_classified_cup_bowl_or_elsewhere() -> None:
    w = _world()
    _distribute(w)
    counts = count_particles(w, CUP)
    assert counts.total == 24
    assert counts.in_cup == 7
    assert counts.in_bowl == {ROUND: 10, SQUARE: 4}
    assert counts.left_cup == 17
    assert counts.elsewhere == 3
    assert counts.pour_success(ROUND)  # 17 >= 2.4 left, 10 > 8.5 in the target
    assert not counts.pour_success(SQUARE)  # 4 of 17 is not more than half
    d = counts.as_dict(ROUND)
    assert d["in_target"] == 10 and d["pour_success"] is True and d["elsewhere"] == 3


def test_square_bowl_interior_follows_its_yaw() -> None:
    w = _world()
    obj = w.scene.object(SQUARE)
    inner = obj.cls.radius / np.sqrt(2.0) - 0.006  # 0.062: half-extent of the interior
    assert inner == pytest.approx(0.062)
    # Inside the axis-aligned square, outside the bowl's yawed interior.
    _teleport(w, 0, (obj.position[0] + 0.058, obj.position[1] + 0.058, 0.02))
    _teleport(w, 1, _bowl_point(w, SQUARE, (0.0, 0.0695), 0.02))
    # Inside the yawed interior, outside the axis-aligned square.
    _teleport(w, 2, _bowl_point(w, SQUARE, (0.055, 0.055), 0.02))
    mujoco.mj_forward(w.model, w.data)
    counts = count_particles(w, CUP)
    assert counts.in_bowl[SQUARE] == 1
    assert counts.elsewhere == 2


def test_particles_above_a_bowl_or_in_a_cup_standing_in_it_are_not_in_the_bowl() -> None:
    w = _world()
    _teleport(w, 0, _bowl_point(w, ROUND, (0.0, 0.0), 0.30))  # high above the bowl
    mujoco.mj_forward(w.model, w.data)
    counts = count_particles(w, CUP)
    assert counts.in_bowl[ROUND] == 0 and counts.elsewhere == 1

    w = _world()
    # Move the cup (with its particles) into the round bowl: they are still in the cup.
    cup_adr = w.model.joint(CUP).qposadr[0]
    shift = np.array(_bowl_point(w, ROUND, (0.0, 0.0), 0.0)) - w.data.qpos[cup_adr : cup_adr + 3]
    w.data.qpos[cup_adr : cup_adr + 3] += shift
    for adr in w.particle_qpos_adr[CUP]:
        w.data.qpos[adr : adr + 3] += shift
    mujoco.mj_forward(w.model, w.data)
    counts = count_particles(w, CUP)
    assert counts.in_cup == 24
    assert counts.in_bowl == {ROUND: 0, SQUARE: 0}


def test_particles_dropped_into_bowls_stay_there() -> None:
    w = _world()
    _distribute(w)
    w.apply_action(HOME_ACTION)
    w.step(20)
    counts = count_particles(w, CUP)
    assert counts.in_bowl == {ROUND: 10, SQUARE: 4}
    assert counts.in_cup == 7


@pytest.mark.parametrize(
    ("total", "in_cup", "in_target", "other", "success"),
    [
        (24, 24, 0, 0, False),  # nothing poured
        (24, 22, 2, 0, False),  # all that left is in the target, but only 2 < 2.4 left
        (24, 21, 2, 1, True),  # 3 >= 2.4 left, 2 > 1.5 in the target
        (20, 18, 2, 0, True),  # exactly 10% left is enough
        (24, 20, 2, 1, False),  # 2 of 4 is not more than half
        (24, 20, 3, 0, True),
        (24, 0, 12, 0, False),  # half of all exactly: not more than half
        (24, 0, 13, 11, True),
        (0, 0, 0, 0, False),  # an empty cup never succeeds
    ],
)
def test_pour_success_rule(
    total: int, in_cup: int, in_target: int, other: int, success: bool
) -> None:
    counts = ParticleCounts(total, in_cup, {"target": in_target, "other": other})
    assert counts.pour_success("target") is success
    assert counts.elsewhere == total - in_cup - in_target - other
    assert not ParticleCounts(total, in_cup, {"other": in_target}).pour_success("target")


def test_success_constants_are_the_documented_rule() -> None:
    # README / docs/benchmark.md: lifted >= 5 cm for 1 s; >= 10% left the cup, > half in target
    assert SUCCESS_CONSTANTS == {
        "pick_min_lift_m": 0.05,
        "pick_hold_s": 1.0,
        "pour_min_left_fraction": 0.10,
        "pour_min_in_target_fraction": 0.5,
    }
    assert (PICK_MIN_LIFT_M, PICK_HOLD_S) == (0.05, 1.0)
    assert (POUR_MIN_LEFT_FRACTION, POUR_MIN_IN_TARGET_FRACTION) == (0.10, 0.5)


def test_pick_is_not_successful_at_rest() -> None:
    w = World(sample_scene(9))
    w.reset()
    pick = PickDetector(w, w.scene.task.cup)
    w.apply_action(HOME_ACTION)
    for _ in range(25):
        w.step()
        assert not pick.update()
    assert not pick.held()
    assert abs(pick.lift()) < 2e-3
    assert fingers_touch(w, w.scene.task.cup) == (False, False)


def test_pick_needs_the_grip_not_just_the_lift() -> None:
    w = _world()
    pick = PickDetector(w, CUP)
    w.apply_action(np.r_[HOME_QPOS, 1.0])  # gripper closed, but around nothing
    adr = w.model.joint(CUP).qposadr[0]
    w.data.qpos[adr + 2] += 0.10  # the cup lifted 10 cm by magic
    mujoco.mj_forward(w.model, w.data)
    assert pick.lift() == pytest.approx(0.10, abs=1e-3)
    assert not pick.held()
    assert not pick.update()


def _scripted_pick(readings: dict[str, object]) -> PickDetector:
    pick = PickDetector(_world(), CUP)
    pick.held = lambda: bool(readings["held"])  # type: ignore[method-assign]
    pick.lift = lambda: float(readings["lift"])  # type: ignore[method-assign]
    return pick


def test_pick_succeeds_after_one_second_held_and_lifted_and_stays_succeeded() -> None:
    state: dict[str, object] = {"held": True, "lift": 0.08}
    pick = _scripted_pick(state)
    assert pick.needed_steps == 20  # 1 s at 20 Hz
    for _ in range(19):
        assert not pick.update()
    state["lift"] = 0.0499  # one low step breaks the streak
    assert not pick.update()
    assert pick.streak == 0
    state["lift"] = 0.08
    results = [pick.update() for _ in range(20)]
    assert results == [False] * 19 + [True]
    state["held"] = False
    assert pick.update()  # success is latched
    assert pick.streak == 0


@pytest.mark.parametrize(("lift", "success"), [(0.05, True), (0.0499, False), (0.0501, True)])
def test_a_lift_of_exactly_5_cm_counts(lift: float, success: bool) -> None:
    pick = _scripted_pick({"held": True, "lift": lift})
    results = [pick.update() for _ in range(20)]
    assert results == [False] * 19 + [success]


@pytest.mark.parametrize(("steps", "success"), [(19, False), (20, True)])
def test_the_hold_needs_twenty_steps_in_a_row(steps: int, success: bool) -> None:
    state: dict[str, object] = {"held": True, "lift": 0.06}
    pick = _scripted_pick(state)
    assert [pick.update() for _ in range(steps)][-1] is success
    state["held"] = False  # the grip lost: the streak restarts
    assert pick.update() is success and pick.streak == 0


def test_held_needs_both_fingers_and_a_closing_command(monkeypatch: pytest.MonkeyPatch) -> None:
    import langpolicy.sim.success as success

    w = _world()
    pick = PickDetector(w, CUP)
    touch = {"v": (True, True)}
    monkeypatch.setattr(success, "fingers_touch", lambda world, oid: touch["v"])
    for g, both in ((1.0, True), (0.51, True), (0.5, False), (0.0, False)):
        w.apply_action(np.r_[HOME_QPOS, g])
        assert pick.held() is both, g  # g > 0.5 closes
    w.apply_action(np.r_[HOME_QPOS, 1.0])
    for fingers in ((True, False), (False, True), (False, False)):
        touch["v"] = fingers
        assert not pick.held(), fingers


def test_tool_distances_cover_every_object() -> None:
    w = _world()
    dist = tool_distances(w)
    assert set(dist) == set(w.scene.ids)
    assert all(d > 0.05 for d in dist.values())


def test_tool_distance_of_an_object_placed_at_a_known_offset() -> None:
    w = _world()
    tool = w.tool_position
    adr = w.model.joint(CUP).qposadr[0]
    w.data.qpos[adr : adr + 3] = tool + np.array([0.02, -0.03, -0.06])  # a 2-3-6-7 triangle
    mujoco.mj_forward(w.model, w.data)
    assert tool_distances(w)[CUP] == pytest.approx(0.07, abs=1e-9)
    assert np.allclose(w.tool_position, tool)  # moving the cup left the arm alone


def _cup_point(w: World, local: tuple[float, float, float]) -> tuple[float, float, float]:
    """A point given in the cup's own frame (origin at its base centre), in world coordinates."""
    p = w.object_position(CUP) + w.object_rotation(CUP) @ np.asarray(local)
    return (float(p[0]), float(p[1]), float(p[2]))


@pytest.mark.parametrize(
    ("local", "in_cup"),
    [
        # the interior: radius 0.030 + 2 mm of slack, height -5 mm .. 0.100 + 5 mm
        ((0.031, 0.0, 0.05), True),
        ((0.0, 0.031, 0.05), True),
        ((0.033, 0.0, 0.05), False),
        ((0.0, -0.033, 0.05), False),
        ((0.0, 0.0, -0.004), True),
        ((0.0, 0.0, -0.006), False),
        ((0.0, 0.0, 0.104), True),
        ((0.0, 0.0, 0.106), False),
        ((0.05, 0.0, 0.05), False),
    ],
)
def test_the_cup_interior_edges(local: tuple[float, float, float], in_cup: bool) -> None:
    w = _world()
    _teleport(w, 0, _cup_point(w, local))
    mujoco.mj_forward(w.model, w.data)
    counts = count_particles(w, CUP)
    assert counts.in_cup == 23 + in_cup
    assert counts.elsewhere == (not in_cup)


@pytest.mark.parametrize(
    ("local_xy", "z", "in_bowl"),
    [
        # large round bowl: interior radius 0.095 - 0.006 = 0.089; 0.055 + 0.01 high; z > -0.02
        ((0.088, 0.0), 0.02, True),
        ((0.0, -0.088), 0.02, True),
        ((0.090, 0.0), 0.02, False),
        ((0.0, 0.0), 0.064, True),
        ((0.0, 0.0), 0.066, False),
        ((0.0, 0.0), -0.019, True),
        ((0.0, 0.0), -0.021, False),
    ],
)
def test_the_round_bowl_interior_edges(
    local_xy: tuple[float, float], z: float, in_bowl: bool
) -> None:
    w = _world()
    _teleport(w, 0, _bowl_point(w, ROUND, local_xy, z))
    mujoco.mj_forward(w.model, w.data)
    assert count_particles(w, CUP).in_bowl[ROUND] == int(in_bowl)


@pytest.mark.parametrize(
    ("local_xy", "in_bowl"),
    [
        # small square bowl: half-extent 0.068, interior 0.068 - 0.006 = 0.062 in its frame
        ((0.061, 0.061), True),
        ((0.063, 0.0), False),
        ((0.0, -0.063), False),
        ((-0.061, 0.0), True),
    ],
)
def test_the_square_bowl_interior_edges(local_xy: tuple[float, float], in_bowl: bool) -> None:
    w = _world()
    _teleport(w, 0, _bowl_point(w, SQUARE, local_xy, 0.02))
    mujoco.mj_forward(w.model, w.data)
    assert count_particles(w, CUP).in_bowl[SQUARE] == int(in_bowl)


def test_counts_as_a_dict() -> None:
    counts = ParticleCounts(total=24, in_cup=4, in_bowl={"a": 15, "b": 2})
    assert counts.as_dict() == {
        "total": 24, "in_cup": 4, "left_cup": 20, "in_bowl": {"a": 15, "b": 2}, "elsewhere": 3,
    }  # fmt: skip
    assert counts.as_dict("a") | {} == {**counts.as_dict(), "in_target": 15, "pour_success": True}
    assert counts.as_dict("c")["in_target"] == 0 and counts.as_dict("c")["pour_success"] is False


def test_pour_edges_of_tiny_cups_and_a_target_never_reached() -> None:
    assert ParticleCounts(1, 0, {"target": 1}).pour_success("target")  # one particle, landed
    assert not ParticleCounts(1, 1, {"target": 0}).pour_success("target")
    assert not ParticleCounts(10, 9, {"other": 0}).pour_success("target")  # 1 left, elsewhere
    assert not ParticleCounts(10, 9, {}).pour_success("target")


def _cup_between_the_fingers(w: World, dz: float) -> None:
    """Move the cup (and its particles) to `dz` below the tool point of the arm at home."""
    adr = w.model.joint(CUP).qposadr[0]
    shift = w.tool_position + np.array([0.0, 0.0, dz]) - w.data.qpos[adr : adr + 3]
    w.data.qpos[adr : adr + 3] += shift
    for a in w.particle_qpos_adr[CUP]:
        w.data.qpos[a : a + 3] += shift
    mujoco.mj_forward(w.model, w.data)


def test_a_cup_closed_on_in_the_air_touches_both_fingers_and_is_held() -> None:
    w = _world()
    pick = PickDetector(w, CUP)
    assert pick.last_held == False and abs(pick.last_lift) < 1e-3  # noqa: E712 (np.bool_)
    _cup_between_the_fingers(w, -0.06)
    assert fingers_touch(w, CUP) == (False, True)  # the open right finger grazes its wall
    w.apply_action(np.r_[HOME_QPOS, 1.0])
    assert not pick.held()  # closing, but one finger is not a grip
    w.step(10)
    assert fingers_touch(w, CUP) == (True, True)
    assert fingers_touch(w, ROUND) == (False, False)  # a bowl on the table touches no finger
    assert pick.held()
    assert pick.lift() > 0.3  # far above where it stood
    higher = _world()
    _cup_between_the_fingers(higher, -0.04)
    assert fingers_touch(higher, CUP) == (True, False)  # now the left finger alone


def test_lift_is_measured_from_where_the_cup_stood_when_watching_began() -> None:
    w = _world()
    adr = w.model.joint(CUP).qposadr[0]
    w.data.qpos[adr + 2] += 0.20  # the cup stands on something 20 cm high
    mujoco.mj_forward(w.model, w.data)
    pick = PickDetector(w, CUP)
    assert pick.rest_height == pytest.approx(0.20, abs=1e-3)
    w.data.qpos[adr + 2] += 0.03
    mujoco.mj_forward(w.model, w.data)
    assert pick.lift() == pytest.approx(0.03, abs=1e-6)
