"""Offscreen RGB and segmentation renders of the fixed camera; object boxes from segmentation."""

from __future__ import annotations

import numpy as np

from langpolicy.constants import IMAGE_HEIGHT, IMAGE_WIDTH
from langpolicy.sim import mujoco

CAMERA_NAME = "main"


class Camera:
    """Renders the `main` camera at 569x320; one GL context per model, reused across frames."""

    def __init__(
        self, model: mujoco.MjModel, width: int = IMAGE_WIDTH, height: int = IMAGE_HEIGHT
    ) -> None:
        self.model = model
        self.width, self.height = width, height
        self._renderer = mujoco.Renderer(model, height=height, width=width)
        self._camera = model.camera(CAMERA_NAME).id
        # Reflections and shadows cost ~4x on the software renderer; the scene has neither.
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0

    def rgb(self, data: mujoco.MjData) -> np.ndarray:
        """RGB image (H, W, 3) uint8."""
        self._renderer.disable_segmentation_rendering()
        self._renderer.update_scene(data, camera=self._camera)
        return self._renderer.render().copy()

    def segmentation(self, data: mujoco.MjData) -> np.ndarray:
        """Geom id per pixel (H, W) int32; -1 where no geom."""
        self._renderer.enable_segmentation_rendering()
        self._renderer.update_scene(data, camera=self._camera)
        seg = self._renderer.render()
        self._renderer.disable_segmentation_rendering()
        ids = seg[..., 0].astype(np.int32)
        ids[seg[..., 1] != int(mujoco.mjtObj.mjOBJ_GEOM)] = -1
        return ids

    def close(self) -> None:
        self._renderer.close()


def boxes_from_segmentation(
    geom_ids: np.ndarray, geom_object: np.ndarray, n_objects: int
) -> list[tuple[float, float, float, float] | None]:
    """Normalized [x0, y0, x1, y1] per object from a geom-id image; None if not in view.

    Boxes are clipped to the image by construction (an object half out of view gets the
    visible part).
    """
    h, w = geom_ids.shape
    obj = np.where(geom_ids >= 0, geom_object[np.clip(geom_ids, 0, None)], -1)
    out: list[tuple[float, float, float, float] | None] = []
    for i in range(n_objects):
        ys, xs = np.nonzero(obj == i)
        if xs.size == 0:
            out.append(None)
            continue
        out.append(
            (
                float(xs.min() / w),
                float(ys.min() / h),
                float((xs.max() + 1) / w),
                float((ys.max() + 1) / h),
            )
        )
    return out


def project(
    model: mujoco.MjModel, points: np.ndarray, width: int = IMAGE_WIDTH, height: int = IMAGE_HEIGHT
) -> np.ndarray:
    """Pixel coordinates (N, 2) of world points (N, 3) in the `main` camera's image."""
    cam = model.camera(CAMERA_NAME)
    pos = np.asarray(cam.pos)
    flat = np.zeros(9)
    mujoco.mju_quat2Mat(flat, np.asarray(cam.quat))
    rot = flat.reshape(3, 3)  # camera axes (x right, y up, -z forward) as columns
    local = (np.asarray(points, dtype=float) - pos) @ rot  # (N, 3) in the camera frame
    f = 0.5 * height / np.tan(np.deg2rad(float(cam.fovy[0])) / 2)
    depth = np.clip(-local[:, 2], 1e-6, None)
    u = width / 2 + f * local[:, 0] / depth
    v = height / 2 - f * local[:, 1] / depth
    return np.stack([u, v], axis=1)
