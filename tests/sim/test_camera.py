"""Camera: RGB and segmentation renders; ground-truth boxes agree with the pixels."""

from __future__ import annotations

import concurrent.futures
import gc
import multiprocessing
from collections.abc import Iterator

import numpy as np
import pytest

from langpolicy.constants import IMAGE_HEIGHT, IMAGE_WIDTH
from langpolicy.sim import gl_context, mujoco
from langpolicy.sim.camera import Camera, boxes_from_segmentation
from langpolicy.sim.env import TabletopEnv
from langpolicy.sim.scene import sample_scene
from langpolicy.sim.world import World

SEEDS = (0, 1, 2, 7)


@pytest.fixture(scope="module")
def env() -> Iterator[TabletopEnv]:
    e = TabletopEnv()
    yield e
    e.close()


def _boxes_from_pixels(env: TabletopEnv) -> list[tuple[float, float, float, float] | None]:
    """Each object's box recomputed from the raw segmentation, without the library helper."""
    assert env.world is not None and env.camera is not None
    seg = env.camera.segmentation(env.world.data)
    h, w = seg.shape
    boxes: list[tuple[float, float, float, float] | None] = []
    for i in range(len(env.world.scene.objects)):
        geoms = np.nonzero(env.world.geom_object == i)[0]
        mask = np.isin(seg, geoms)
        if not mask.any():
            boxes.append(None)
            continue
        cols = np.nonzero(mask.any(axis=0))[0]
        rows = np.nonzero(mask.any(axis=1))[0]
        boxes.append((cols[0] / w, rows[0] / h, (cols[-1] + 1) / w, (rows[-1] + 1) / h))
    return boxes


@pytest.mark.parametrize("seed", SEEDS)
def test_ground_truth_boxes_equal_the_boxes_of_the_object_pixels(
    env: TabletopEnv, seed: int
) -> None:
    env.reset(seed=seed)
    truth = env.ground_truth()
    expected = _boxes_from_pixels(env)
    assert [g["id"] for g in truth] == list(env.world.scene.ids)  # type: ignore[union-attr]
    for g, box in zip(truth, expected, strict=True):
        assert box is not None, g["id"]  # every object is in view in these scenes
        assert g["bbox"] == pytest.approx(box, abs=1e-4), g["id"]
        x0, y0, x1, y1 = g["bbox"]
        assert 0.0 <= x0 < x1 <= 1.0
        assert 0.0 <= y0 < y1 <= 1.0


@pytest.mark.parametrize("seed", SEEDS)
def test_projected_object_centre_lies_inside_its_box(env: TabletopEnv, seed: int) -> None:
    """Pinhole projection of each object's mid-height centre through the MuJoCo camera."""
    env.reset(seed=seed)
    world = env.world
    assert world is not None
    m, d = world.model, world.data
    cam = m.camera("main").id
    rot, origin = d.cam_xmat[cam].reshape(3, 3), d.cam_xpos[cam]
    focal = (IMAGE_HEIGHT / 2) / np.tan(np.deg2rad(m.cam_fovy[cam]) / 2)
    for obj, g in zip(world.scene.objects, env.ground_truth(), strict=True):
        p = world.object_position(obj.id) + np.array([0.0, 0.0, obj.cls.height / 2])
        pc = rot.T @ (p - origin)  # camera frame: looks along -z, y up
        u = (IMAGE_WIDTH / 2 + focal * pc[0] / -pc[2]) / IMAGE_WIDTH
        v = (IMAGE_HEIGHT / 2 - focal * pc[1] / -pc[2]) / IMAGE_HEIGHT
        x0, y0, x1, y1 = g["bbox"]
        assert x0 <= u <= x1 and y0 <= v <= y1, (obj.id, (u, v), g["bbox"])


def test_ground_truth_reports_class_features_and_positions(env: TabletopEnv) -> None:
    env.reset(seed=7)
    assert env.world is not None
    for obj, g in zip(env.world.scene.objects, env.ground_truth(), strict=True):
        assert g["kind"] == obj.cls.kind
        assert (g["color"], g["size"], g["shape"]) == (obj.cls.color, obj.cls.size, obj.cls.shape)
        assert g["position"] == pytest.approx(list(obj.position), abs=3e-3)
        assert g["yaw"] == pytest.approx(obj.yaw, abs=1e-4)


def test_rgb_render_shape_dtype_and_content(env: TabletopEnv) -> None:
    _, info = env.reset(seed=0)
    img = env.render()
    assert img.shape == (IMAGE_HEIGHT, IMAGE_WIDTH, 3) == (320, 569, 3)
    assert img.dtype == np.uint8
    assert img.std() > 10.0  # not a constant frame
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 100
    np.testing.assert_array_equal(img, info["image"])  # render() repeats the reset image


def test_segmentation_shape_and_ids(env: TabletopEnv) -> None:
    env.reset(seed=1)
    assert env.world is not None and env.camera is not None
    seg = env.camera.segmentation(env.world.data)
    assert seg.shape == (320, 569)
    assert seg.dtype == np.int32
    assert seg.min() >= -1 and seg.max() < env.world.model.ngeom
    assert env.world.model.geom("table").id in seg  # the table fills much of the view
    # Rendering RGB after a segmentation pass gives colours again, not ids.
    assert env.render().std() > 10.0


def test_camera_renders_at_a_custom_size(env: TabletopEnv) -> None:
    env.reset(seed=0)
    assert env.world is not None
    cam = Camera(env.world.model, width=160, height=90)
    try:
        assert cam.rgb(env.world.data).shape == (90, 160, 3)
        assert cam.segmentation(env.world.data).shape == (90, 160)
    finally:
        cam.close()


def test_boxes_from_segmentation_on_a_synthetic_image() -> None:
    geom_object = np.array([-1, 0, 0, 1, 2])  # geom 0: table; 1, 2: object 0; 3: object 1
    seg = np.full((10, 20), -1, dtype=np.int32)
    seg[2:4, 5:8] = 1
    seg[6, 9] = 2  # a second geom of object 0 widens its box
    seg[0:10, 0] = 0  # table pixels belong to no object
    seg[9, 19] = 3  # object 1: a single corner pixel
    boxes = boxes_from_segmentation(seg, geom_object, 3)
    assert boxes[0] == pytest.approx((5 / 20, 2 / 10, 10 / 20, 7 / 10))
    assert boxes[1] == pytest.approx((19 / 20, 9 / 10, 1.0, 1.0))
    assert boxes[2] is None  # object 2 has no pixel


def _mujoco_renderer_images(world: World) -> tuple[np.ndarray, np.ndarray]:
    """RGB and geom ids as `mujoco.Renderer` draws them (its own GL context), for reference."""
    r = mujoco.Renderer(world.model, height=IMAGE_HEIGHT, width=IMAGE_WIDTH)
    try:
        r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        r.update_scene(world.data, camera=world.model.camera("main").id)
        rgb = r.render().copy()
        r.enable_segmentation_rendering()
        r.update_scene(world.data, camera=world.model.camera("main").id)
        seg = r.render()
        ids = seg[..., 0].astype(np.int32)
        ids[seg[..., 1] != int(mujoco.mjtObj.mjOBJ_GEOM)] = -1
        return rgb, ids
    finally:
        r.close()


@pytest.mark.parametrize("seed", (0, 3))
def test_images_are_mujoco_renderers_pixel_for_pixel(seed: int) -> None:
    """Two cameras on the shared GL context, one after the other, draw what a fresh
    mujoco.Renderer draws: the datasets' images do not depend on the sharing."""
    world = World(sample_scene(seed))
    world.step(5)
    expected_rgb, expected_ids = _mujoco_renderer_images(world)
    for _ in range(2):
        cam = Camera(world.model)
        try:
            np.testing.assert_array_equal(cam.segmentation(world.data), expected_ids)
            np.testing.assert_array_equal(cam.rgb(world.data), expected_rgb)
        finally:
            cam.close()


def test_a_camera_renders_from_another_thread_and_in_a_spawned_process() -> None:
    world = World(sample_scene(1))
    cam = Camera(world.model)
    try:
        here = cam.rgb(world.data)
        with concurrent.futures.ThreadPoolExecutor(1) as pool:
            there = pool.submit(cam.rgb, world.data).result()
        np.testing.assert_array_equal(there, here)
        with multiprocessing.get_context("spawn").Pool(1) as pool:
            child = pool.apply(_render_seed, (1,))
        np.testing.assert_array_equal(child, here)
    finally:
        cam.close()


def _render_seed(seed: int) -> np.ndarray:
    world = World(sample_scene(seed))
    cam = Camera(world.model)  # this process's own shared GL context
    try:
        return cam.rgb(world.data)
    finally:
        cam.close()


def test_a_closed_camera_and_an_oversized_image_are_refused() -> None:
    world = World(sample_scene(0))
    cam = Camera(world.model)
    cam.close()
    cam.close()  # closing twice is harmless
    with pytest.raises(RuntimeError, match="closed"):
        cam.rgb(world.data)
    width = world.model.vis.global_.offwidth
    with pytest.raises(ValueError, match="offscreen framebuffer"):
        Camera(world.model, width=width + 1)
    Camera(world.model, width=width, height=10).close()  # the edge itself is allowed


def test_the_gl_context_is_renewed_and_a_retired_one_freed_by_its_last_camera(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Freed MjrContexts leave memory in their GL context (docs/scale.md), so every
    RENEW_AFTER cameras a fresh one starts; the old one lives while a camera still uses it."""
    monkeypatch.setattr(gl_context, "RENEW_AFTER", 2)
    monkeypatch.setattr(gl_context, "_active", None)  # start from no context at all
    world = World(sample_scene(2))
    first = [Camera(world.model) for _ in range(2)]
    ctx = first[0]._ctx
    assert first[1]._ctx is ctx and not ctx.retired
    third = Camera(world.model)  # the limit reached: a fresh context
    assert third._ctx is not ctx and ctx.retired and ctx.alive
    first[1].close()
    assert ctx.alive  # the first camera still uses it
    expected = third.rgb(world.data)
    np.testing.assert_array_equal(first[0].rgb(world.data), expected)  # both contexts draw
    first[0].close()
    assert not ctx.alive  # its last camera closed
    third.close()
    assert third._ctx.alive  # the context in use stays, though no camera is open


def test_a_dropped_camera_frees_its_buffers() -> None:
    world = World(sample_scene(0))
    cam = Camera(world.model)
    ctx = cam._ctx
    users = ctx.users
    del cam
    gc.collect()
    assert ctx.users == users - 1


def test_cameras_alive_together_draw_their_own_scenes() -> None:
    """Cameras of two scenes on one GL context, drawn in turn and one closed between: each
    image is its scene's (each binds its own framebuffer)."""
    worlds = [World(sample_scene(s)) for s in (4, 5)]
    expected = [_mujoco_renderer_images(w)[0] for w in worlds]
    cams = [Camera(w.model) for w in worlds]
    extra = Camera(worlds[0].model)
    try:
        for _ in range(2):
            for cam, w, want in zip(cams, worlds, expected, strict=True):
                np.testing.assert_array_equal(cam.rgb(w.data), want)
            extra.close()  # frees its buffers on the same context
    finally:
        for cam in cams:
            cam.close()
