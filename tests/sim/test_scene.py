"""Scenes: determinism, independent task stream, layout invariants, coverage, reachability."""

from __future__ import annotations

import itertools
from functools import cache

import numpy as np
import pytest

from langpolicy.constants import QUANTITIES
from langpolicy.errors import InvalidInputError
from langpolicy.expert.ik import IKSolver, side_grasp_rotation
from langpolicy.sim.objects import OBJECT_IDS, object_class
from langpolicy.sim.robot import HOME_QPOS, JOINT_HIGH, JOINT_LOW
from langpolicy.sim.scene import (
    CLEARANCE,
    CORRIDOR_MARGIN,
    MAX_OBJECTS,
    R_MAX,
    R_MIN,
    STREAM_TASK,
    THETA_MAX,
    PlacedObject,
    Scene,
    SceneConfig,
    Task,
    corridor_clearance,
    sample_scene,
)
from langpolicy.sim.seeds import stream
from langpolicy.sim.world import World

GRASP_Z = 0.055
POUR_CLEARANCE = 0.13
POUR_TILT = np.deg2rad(175.0)


# --- determinism ---------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 7, 899_999, 1_000_000, 2**32 - 1])
def test_same_seed_gives_equal_scene(seed: int) -> None:
    a, b = sample_scene(seed), sample_scene(seed)
    assert a == b
    assert a.ids == b.ids
    assert [o.position for o in a.objects] == [o.position for o in b.objects]
    assert [o.yaw for o in a.objects] == [o.yaw for o in b.objects]
    assert a.task == b.task


def test_numpy_integer_seed_gives_the_same_scene_as_int() -> None:
    assert sample_scene(np.int64(31)) == sample_scene(31)  # type: ignore[arg-type]


def test_different_seeds_give_different_layouts(first_scenes: list[Scene]) -> None:
    layouts = {tuple((o.id, o.position) for o in s.objects) for s in first_scenes[:50]}
    assert len(layouts) == 50


def test_scene_seed_is_recorded(first_scenes: list[Scene]) -> None:
    assert [s.seed for s in first_scenes] == list(range(len(first_scenes)))


@pytest.mark.parametrize("seed", [-1, 2**32, 1.0, "3", True])
def test_sample_scene_rejects_invalid_seeds(seed: object) -> None:
    with pytest.raises(ValueError, match="seed"):
        sample_scene(seed)  # type: ignore[arg-type]


# --- the task stream -----------------------------------------------------------------
def test_task_is_drawn_from_the_task_stream(first_scenes: list[Scene]) -> None:
    for scene in first_scenes:
        rng = stream(scene.seed, STREAM_TASK)
        cup = scene.cups[int(rng.integers(len(scene.cups)))].id
        bowl = scene.bowls[int(rng.integers(len(scene.bowls)))].id
        quantity = QUANTITIES[int(rng.integers(len(QUANTITIES)))]
        assert scene.task == Task(cup, bowl, quantity), scene.seed  # type: ignore[arg-type]


def test_changing_the_layout_config_does_not_change_the_task_draws() -> None:
    """Ambiguity only changes layout draws: with the same counts the task indices agree."""
    layout_changed = same_counts = 0
    for seed in range(80):
        a = sample_scene(seed, SceneConfig(ambiguity=0.0))
        b = sample_scene(seed, SceneConfig(ambiguity=1.0))
        layout_changed += a.ids != b.ids or a.objects != b.objects
        if len(a.cups) == len(b.cups) and len(a.bowls) == len(b.bowls):
            same_counts += 1
            assert a.cups.index(a.object(a.task.cup)) == b.cups.index(b.object(b.task.cup))
            assert a.bowls.index(a.object(a.task.bowl)) == b.bowls.index(b.object(b.task.bowl))
            assert a.task.quantity == b.task.quantity
    assert layout_changed > 10  # the config did change layouts...
    assert same_counts > 40  # ...and many scenes could be compared


# --- layout invariants ---------------------------------------------------------------
def test_object_counts_and_unique_ids(first_scenes: list[Scene]) -> None:
    for s in first_scenes:
        assert 1 <= len(s.cups) <= 2, s.seed
        assert 1 <= len(s.bowls) <= 4, s.seed
        assert len(s.objects) <= MAX_OBJECTS
        assert len(set(s.ids)) == len(s.ids)
        assert len(s.cups) + len(s.bowls) == len(s.objects)


def test_both_cup_counts_and_all_bowl_counts_occur(first_scenes: list[Scene]) -> None:
    assert {len(s.cups) for s in first_scenes} == {1, 2}
    assert {len(s.bowls) for s in first_scenes} == {1, 2, 3, 4}


def test_footprints_never_overlap(first_scenes: list[Scene]) -> None:
    for s in first_scenes:
        for a, b in itertools.combinations(s.objects, 2):
            dist = np.hypot(a.position[0] - b.position[0], a.position[1] - b.position[1])
            assert dist >= a.cls.radius + b.cls.radius + CLEARANCE, (s.seed, a.id, b.id)


def test_positions_lie_in_the_workspace_annulus_on_the_table(first_scenes: list[Scene]) -> None:
    for s in first_scenes:
        for o in s.objects:
            x, y, z = o.position
            r, theta = np.hypot(x, y), np.arctan2(y, x)
            assert R_MIN <= r <= R_MAX, (s.seed, o.id, r)
            assert abs(theta) <= THETA_MAX, (s.seed, o.id, theta)
            assert z == 0.0


def test_yaws_face_cups_to_the_base_and_keep_bowls_in_range(first_scenes: list[Scene]) -> None:
    for s in first_scenes:
        for o in s.objects:
            if o.cls.kind == "cup":
                assert o.yaw == pytest.approx(np.arctan2(o.position[1], o.position[0]))
            elif o.cls.shape == "round":
                assert o.yaw == 0.0
            else:
                assert -np.pi / 4 <= o.yaw <= np.pi / 4


@cache
def _ik() -> IKSolver:
    # The arm is the same in every scene, so one solver serves all of them.
    return IKSolver(World(sample_scene(0)).model)


def test_the_arm_kinematics_are_the_same_in_every_scene() -> None:
    q = HOME_QPOS + np.array([0.3, 0.2, -0.4, 0.1, -0.2, 0.5])
    ref_pos, ref_rot = _ik().forward(q)
    for seed in (1, 2, 3):
        pos, rot = IKSolver(World(sample_scene(seed)).model).forward(q)
        np.testing.assert_allclose(pos, ref_pos, atol=1e-12)
        np.testing.assert_allclose(rot, ref_rot, atol=1e-12)


def _reachable(position: np.ndarray, rotation: np.ndarray) -> bool:
    ik = _ik()
    starts = (HOME_QPOS, HOME_QPOS + np.array([0.0, 0.3, -0.4, 0.1, 0.0, 0.0]))
    for q0 in starts:
        result = ik.solve(position, rotation, q0)
        if result.converged:
            pos, rot = ik.forward(result.qpos)
            assert np.linalg.norm(pos - position) < 1e-3  # the flag does not lie
            assert np.abs(rot - rotation).max() < 2e-2
            assert np.all(result.qpos >= JOINT_LOW) and np.all(result.qpos <= JOINT_HIGH)
            return True
    return False


def test_every_cup_is_graspable_and_every_bowl_pourable(first_scenes: list[Scene]) -> None:
    unreachable = []
    for s in first_scenes:
        for o in s.objects:
            xy = np.array(o.position[:2])
            if o.cls.kind == "cup":
                target = np.array([xy[0], xy[1], GRASP_Z])
                rotation = side_grasp_rotation(xy)
            else:
                target = np.array([xy[0], xy[1], o.cls.height + POUR_CLEARANCE])
                rotation = side_grasp_rotation(xy, tilt=POUR_TILT)
            if not _reachable(target, rotation):
                unreachable.append((s.seed, o.id))
    assert unreachable == []


def test_ik_reports_an_out_of_reach_pose_as_not_converged() -> None:
    # Guards the reachability test: the solver must be able to say no.
    far = np.array([2.0, 0.0, 0.055])
    assert not _ik().solve(far, side_grasp_rotation(far[:2]), HOME_QPOS).converged


# --- coverage ------------------------------------------------------------------------
def test_every_object_class_appears_in_the_first_200_scenes(first_scenes: list[Scene]) -> None:
    seen = {oid for s in first_scenes for oid in s.ids}
    assert seen == set(OBJECT_IDS)


def test_targets_are_in_the_scene_and_quantities_valid(first_scenes: list[Scene]) -> None:
    for s in first_scenes:
        assert s.task.cup in s.ids and s.object(s.task.cup).cls.kind == "cup"
        assert s.task.bowl in s.ids and s.object(s.task.bowl).cls.kind == "bowl"
        assert s.task.quantity in ("some", "all")
    assert {s.task.quantity for s in first_scenes} == {"some", "all"}


def test_targets_are_not_always_the_first_cup_or_bowl(first_scenes: list[Scene]) -> None:
    assert any(s.task.cup != s.cups[0].id for s in first_scenes)
    assert any(s.task.bowl != s.bowls[0].id for s in first_scenes)


# --- config --------------------------------------------------------------------------
def test_scene_config_bounds_are_respected() -> None:
    cfg = SceneConfig(min_cups=2, max_cups=2, min_bowls=3, max_bowls=4)
    for seed in range(30):
        s = sample_scene(seed, cfg)
        assert len(s.cups) == 2
        assert 3 <= len(s.bowls) <= 4


@pytest.mark.parametrize(
    "kwargs",
    [
        {"min_cups": 0},
        {"min_cups": 2, "max_cups": 1},
        {"max_cups": 4, "max_bowls": 1},
        {"min_bowls": 0},
        {"min_bowls": 3, "max_bowls": 2},
        {"max_cups": 3, "max_bowls": 4},
        {"ambiguity": -0.1},
        {"ambiguity": 1.5},
    ],
)
def test_scene_config_rejects_invalid_settings(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        SceneConfig(**kwargs)  # type: ignore[arg-type]


# --- Task and with_task --------------------------------------------------------------
def _scene() -> Scene:
    return sample_scene(3, SceneConfig(min_cups=2, min_bowls=2))


def test_with_task_overrides_each_part_and_keeps_the_layout() -> None:
    scene = _scene()
    other_cup = next(c.id for c in scene.cups if c.id != scene.task.cup)
    other_bowl = next(b.id for b in scene.bowls if b.id != scene.task.bowl)
    other_q = "some" if scene.task.quantity == "all" else "all"
    new = scene.with_task(cup=other_cup, bowl=other_bowl, quantity=other_q)
    assert new.task == Task(other_cup, other_bowl, other_q)  # type: ignore[arg-type]
    assert new.objects == scene.objects
    assert new.seed == scene.seed
    assert scene.task != new.task  # the original is untouched (frozen)
    only_q = scene.with_task(quantity=other_q)
    assert (only_q.task.cup, only_q.task.bowl) == (scene.task.cup, scene.task.bowl)
    assert only_q.task.quantity == other_q
    assert scene.with_task() == scene


@pytest.mark.parametrize("part", ["cup", "bowl"])
def test_with_task_rejects_a_target_absent_from_the_scene(part: str) -> None:
    scene = _scene()
    kind_ids = [i for i in OBJECT_IDS if object_class(i).kind == part and i not in scene.ids]
    absent = kind_ids[0]
    with pytest.raises(ValueError) as info:
        scene.with_task(**{part: absent})
    assert isinstance(info.value, InvalidInputError)
    msg = str(info.value)
    assert repr(absent) in msg
    for oid in scene.ids:
        assert repr(oid) in msg


def test_with_task_rejects_a_bowl_as_the_cup_and_an_unknown_quantity() -> None:
    scene = _scene()
    with pytest.raises(InvalidInputError, match="cup"):
        scene.with_task(cup=scene.bowls[0].id)
    with pytest.raises(InvalidInputError, match="bowl"):
        scene.with_task(bowl=scene.cups[0].id)
    with pytest.raises(ValueError, match="quantity"):
        scene.with_task(quantity="most")


def test_task_validates_its_fields() -> None:
    Task("cup-red", "bowl-small-square-pink", "some")  # valid: no error
    with pytest.raises(InvalidInputError, match="cup"):
        Task("bowl-large-round-red", "bowl-small-round-red", "all")
    with pytest.raises(InvalidInputError, match="bowl"):
        Task("cup-red", "cup-blue", "all")
    with pytest.raises(ValueError, match=r"quantity 'half'.*'some', 'all'"):
        Task("cup-red", "bowl-large-round-red", "half")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="object id"):
        Task("cup-purple", "bowl-large-round-red", "all")


def test_scene_object_lookup_and_missing_id_error() -> None:
    scene = _scene()
    for o in scene.objects:
        assert scene.object(o.id) is o
    with pytest.raises(ValueError) as info:
        scene.object("cup-nope")
    for oid in scene.ids:
        assert repr(oid) in str(info.value)


def test_scene_equality_ignores_meta() -> None:
    s = sample_scene(5)
    t = Scene(seed=s.seed, objects=s.objects, task=s.task, meta={"note": 1})
    assert s == t
    moved = PlacedObject(s.objects[0].cls, (0.6, 0.0, 0.0), s.objects[0].yaw)
    assert s != Scene(seed=s.seed, objects=(moved, *s.objects[1:]), task=s.task)


def test_every_cups_radial_approach_corridor_is_free(first_scenes: list[Scene]) -> None:
    for scene in first_scenes:
        for cup in scene.cups:
            radial = np.asarray(cup.position[:2]) / np.hypot(*cup.position[:2])
            others = [(o.position, o.cls.radius) for o in scene.objects if o.id != cup.id]
            assert corridor_clearance(cup.position, radial, others) >= CORRIDOR_MARGIN


def test_corridor_clearance_sees_an_object_in_the_way() -> None:
    radial = np.array([1.0, 0.0])
    blocked = corridor_clearance((0.6, 0.0), radial, [((0.52, 0.01), 0.04)])
    free = corridor_clearance((0.6, 0.0), radial, [((0.6, 0.25), 0.04)])
    assert blocked < 0 < CORRIDOR_MARGIN < free
