"""Inverse kinematics of the tool site: damped least squares on MuJoCo's Jacobians."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from langpolicy.sim import mujoco
from langpolicy.sim.robot import JOINT_HIGH, JOINT_LOW, JOINT_NAMES


@dataclass(frozen=True)
class IKResult:
    qpos: np.ndarray  # (6,)
    position_error: float  # m
    rotation_error: float  # rad
    converged: bool


class IKSolver:
    """Solves for the 6 arm joints that put the tool site at a pose; owns a scratch MjData."""

    def __init__(self, model: mujoco.MjModel, site: str = "tool") -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.site = model.site(site).id
        self.qpos_adr = np.array([model.joint(n).qposadr[0] for n in JOINT_NAMES])
        self.dof_adr = np.array([model.joint(n).dofadr[0] for n in JOINT_NAMES])
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool position (3,) and rotation matrix (3, 3) at joint angles q."""
        self.data.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        return (
            self.data.site_xpos[self.site].copy(),
            self.data.site_xmat[self.site].reshape(3, 3).copy(),
        )

    def solve(
        self,
        position: np.ndarray,
        rotation: np.ndarray | None,
        q_init: np.ndarray,
        *,
        max_iters: int = 200,
        damping: float = 1e-3,
        pos_tol: float = 1e-4,
        rot_tol: float = 1e-3,
        rot_weight: float = 0.3,
    ) -> IKResult:
        """Pose IK from `q_init`; `rotation` None solves for position only."""
        q = np.array(q_init, dtype=float)
        err_p, err_r = np.inf, np.inf
        quat_target = np.empty(4)
        quat_now = np.empty(4)
        rot_vec = np.zeros(3)
        if rotation is not None:
            mujoco.mju_mat2Quat(quat_target, np.asarray(rotation, dtype=float).ravel())
        for _ in range(max_iters):
            pos, mat = self.forward(q)
            e_p = np.asarray(position) - pos
            err_p = float(np.linalg.norm(e_p))
            mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site)
            jp = self._jacp[:, self.dof_adr]
            if rotation is not None:
                mujoco.mju_mat2Quat(quat_now, mat.ravel())
                mujoco.mju_subQuat(rot_vec, quat_target, quat_now)  # body-frame error
                e_r = mat @ rot_vec  # world frame
                err_r = float(np.linalg.norm(e_r))
                jac = np.vstack([jp, rot_weight * self._jacr[:, self.dof_adr]])
                err = np.concatenate([e_p, rot_weight * e_r])
            else:
                err_r = 0.0
                jac, err = jp, e_p
            if err_p < pos_tol and err_r < rot_tol:
                break
            # dq = J^T (J J^T + lambda I)^-1 e
            dq = jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(jac.shape[0]), err)
            step = np.linalg.norm(dq)
            if step > 0.3:
                dq *= 0.3 / step
            q = np.clip(q + dq, JOINT_LOW, JOINT_HIGH)
        return IKResult(q, err_p, err_r, bool(err_p < 10 * pos_tol and err_r < 10 * rot_tol))


def side_grasp_rotation(approach_xy: np.ndarray, tilt: float = 0.0) -> np.ndarray:
    """Tool rotation for a level side grasp approaching along `approach_xy`, tilted by `tilt`.

    Tool axes as columns: z = approach (horizontal), y = finger closing (horizontal),
    x = down; `tilt` rotates about the tool z axis (the pour motion of the wrist).
    """
    z = np.array([approach_xy[0], approach_xy[1], 0.0])
    z /= np.linalg.norm(z)
    y = np.array([-z[1], z[0], 0.0])
    x = np.cross(y, z)
    base = np.column_stack([x, y, z])
    c, s = np.cos(tilt), np.sin(tilt)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return base @ rz
