"""Offscreen RGB and segmentation renders of the fixed camera; object boxes from segmentation."""

from __future__ import annotations

import contextlib

import numpy as np

from langpolicy.constants import IMAGE_HEIGHT, IMAGE_WIDTH
from langpolicy.sim import gl_context, mujoco

CAMERA_NAME = "main"


class Camera:
    """Renders the `main` camera at 569x320 on the process's shared GL context (gl_context).

    The images are those of `mujoco.Renderer` with reflections and shadows off, pixel for
    pixel; only the GL context is shared instead of made per camera.
    """

    def __init__(
        self, model: mujoco.MjModel, width: int = IMAGE_WIDTH, height: int = IMAGE_HEIGHT
    ) -> None:
        buffer = (model.vis.global_.offwidth, model.vis.global_.offheight)
        if width > buffer[0] or height > buffer[1]:
            raise ValueError(
                f"image {width}x{height} is larger than the model's offscreen framebuffer "
                f"{buffer[0]}x{buffer[1]} (<visual><global offwidth offheight>)"
            )
        self.model = model
        self.width, self.height = width, height
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = model.camera(CAMERA_NAME).id
        self._option = mujoco.MjvOption()
        self._scene = mujoco.MjvScene(model, maxgeom=10_000)
        # Reflections and shadows cost ~4x on the software renderer; the scene has neither.
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._con: mujoco.MjrContext | None = None
        self._ctx, self._con = gl_context.make_mjr_context(model)

    def _render(self, data: mujoco.MjData, segment: bool) -> np.ndarray:
        """The framebuffer (H, W, 3) uint8, top row first; with `segment`, segment colours."""
        if self._con is None:
            raise RuntimeError("the camera is closed")
        mujoco.mjv_updateScene(
            self.model, data, self._option, None, self._camera,
            mujoco.mjtCatBit.mjCAT_ALL.value, self._scene,
        )  # fmt: skip
        flags = (mujoco.mjtRndFlag.mjRND_SEGMENT, mujoco.mjtRndFlag.mjRND_IDCOLOR)
        for f in flags:
            self._scene.flags[f] = segment
        out = np.empty((self.height, self.width, 3), dtype=np.uint8)
        try:
            with self._ctx.current():
                # The bound framebuffer is the GL context's, shared with other cameras:
                # bind this camera's own before drawing (a camera closed on the same
                # context unbinds it).
                mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)
                mujoco.mjr_render(self._rect, self._scene, self._con)
                mujoco.mjr_readPixels(out, None, self._rect, self._con)
        finally:
            for f in flags:
                self._scene.flags[f] = 0
        return np.flipud(out)  # OpenGL's rows run bottom to top

    def rgb(self, data: mujoco.MjData) -> np.ndarray:
        """RGB image (H, W, 3) uint8."""
        return np.ascontiguousarray(self._render(data, segment=False))

    def segmentation(self, data: mujoco.MjData) -> np.ndarray:
        """Geom id per pixel (H, W) int32; -1 where no geom."""
        colour = self._render(data, segment=True).astype(np.int32)
        segid = colour[..., 0] + (colour[..., 1] << 8) + (colour[..., 2] << 16)  # 0: none
        # segid - 1 indexes the scene's geoms (mjRND_IDCOLOR); keep those that are model geoms
        lookup = np.full(self._scene.ngeom + 1, -1, dtype=np.int32)
        for g in self._scene.geoms[: self._scene.ngeom]:
            if g.segid >= 0 and g.objtype == int(mujoco.mjtObj.mjOBJ_GEOM):
                lookup[g.segid + 1] = g.objid
        return lookup[segid]

    def close(self) -> None:
        """Free the camera's GL buffers (a dropped camera does it when collected)."""
        if self._con is not None:
            con, self._con = self._con, None
            gl_context.free_mjr_context(self._ctx, con)

    def __del__(self) -> None:
        # Without the GL context current, MjrContext's own destructor frees nothing and
        # about 12 MB stay behind per camera (measured), so a dropped camera closes itself.
        with contextlib.suppress(Exception):  # at interpreter exit the modules may be gone
            self.close()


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
