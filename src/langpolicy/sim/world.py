"""World: a scene compiled into MuJoCo, with the index handles every other part needs."""

from __future__ import annotations

import functools
from typing import Final

import mujoco
import numpy as np

from langpolicy.constants import CONTROL_DT, GRIPPER_CLOSE_THRESHOLD, N_DOF, N_JOINTS
from langpolicy.errors import InvalidInputError, PhysicsError
from langpolicy.sim.mjcf import PhysicsConfig, scene_xml
from langpolicy.sim.objects import CUP_HEIGHT
from langpolicy.sim.robot import FINGER_OPEN, HOME_QPOS, JOINT_NAMES, MAX_JOINT_SPEED
from langpolicy.sim.scene import Scene

SETTLE_S: Final[float] = 0.15
"""Physics time run at reset so that particles and cups come to rest."""
MAX_SPEED: Final[float] = 20.0
"""A free body (m/s) or an arm joint (rad/s) faster than this means the physics blew up."""
_BAD_STATE_WARNINGS: Final[list[int]] = [
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
    int(mujoco.mjtWarning.mjWARN_BADQACC),
]


@functools.lru_cache(maxsize=8)
def settled_particle_offsets(physics: PhysicsConfig) -> np.ndarray:
    """Particle centres at rest in an upright cup, in the cup frame: (n, 3). Computed once."""
    from langpolicy.sim.objects import object_class
    from langpolicy.sim.scene import PlacedObject, Task

    cup = PlacedObject(object_class("cup-red"), (0.5, 0.0, 0.0))
    bowl = PlacedObject(object_class("bowl-large-round-red"), (0.5, 0.4, 0.0))
    scene = Scene(seed=0, objects=(cup, bowl), task=Task("cup-red", bowl.id, "all"))
    model = mujoco.MjModel.from_xml_string(scene_xml(scene, physics))
    data = mujoco.MjData(model)
    data.qpos[:N_JOINTS] = HOME_QPOS
    data.ctrl[:N_JOINTS] = HOME_QPOS
    mujoco.mj_forward(model, data)
    mujoco.mj_step(model, data, nstep=int(0.6 / model.opt.timestep))
    ids = [model.body(f"cup-red_p{k}").id for k in range(physics.particles_per_cup)]
    return np.array(data.xpos[ids] - data.xpos[model.body("cup-red").id])


class World:
    """A compiled scene: MuJoCo model and data plus handles (ids, addresses) by object id."""

    def __init__(self, scene: Scene, physics: PhysicsConfig | None = None) -> None:
        self.scene = scene
        self.physics = physics or PhysicsConfig()
        self.model = mujoco.MjModel.from_xml_string(scene_xml(scene, self.physics))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.n_substeps = round(CONTROL_DT / m.opt.timestep)
        self.arm_qpos_adr = np.array([m.joint(n).qposadr[0] for n in JOINT_NAMES])
        self.arm_dof_adr = np.array([m.joint(n).dofadr[0] for n in JOINT_NAMES])
        self.arm_actuators = np.array([m.actuator(n).id for n in JOINT_NAMES])
        self.gripper_actuators = np.array(
            [m.actuator("finger_left").id, m.actuator("finger_right").id]
        )
        self.finger_qpos_adr = np.array(
            [m.joint("finger_left").qposadr[0], m.joint("finger_right").qposadr[0]]
        )
        self.tool_site = m.site("tool").id
        self.wrist_body = m.body("wrist_3_link").id
        self.finger_geoms = (
            m.geom(m.body("finger_left").geomadr[0]).id,
            m.geom(m.body("finger_right").geomadr[0]).id,
        )
        self.object_body = {o.id: m.body(o.id).id for o in scene.objects}
        # geom -> index of its object in scene.objects (-1: robot, table, particle)
        self.geom_object = np.full(m.ngeom, -1, dtype=np.int64)
        for i, obj in enumerate(scene.objects):
            body = self.object_body[obj.id]
            self.geom_object[m.geom_bodyid == body] = i
        self.particle_bodies: dict[str, np.ndarray] = {}
        self.particle_qpos_adr: dict[str, np.ndarray] = {}
        for cup in scene.cups:
            ids = np.array(
                [m.body(f"{cup.id}_p{k}").id for k in range(self.physics.particles_per_cup)],
                dtype=np.int64,
            )
            self.particle_bodies[cup.id] = ids
            self.particle_qpos_adr[cup.id] = m.jnt_qposadr[m.body_jntadr[ids]]
        # Translational speeds: the free joints' first three dofs and every slide joint.
        free = np.nonzero(m.jnt_type == mujoco.mjtJoint.mjJNT_FREE)[0]
        lin = m.jnt_dofadr[free][:, None] + np.arange(3)
        slide = m.jnt_dofadr[m.jnt_type == mujoco.mjtJoint.mjJNT_SLIDE]
        self._speed_dofs = np.unique(np.concatenate([lin.ravel(), slide, self.arm_dof_adr]))
        self.gripper_command = 0.0
        self.blown_up = False

    # --- reset -----------------------------------------------------------------
    def reset(self, qpos: np.ndarray | None = None) -> None:
        """Robot at `qpos` (default: home), gripper open, particles at rest in their cups."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        arm = HOME_QPOS if qpos is None else np.asarray(qpos, dtype=float)
        d.qpos[self.arm_qpos_adr] = arm
        d.qpos[self.finger_qpos_adr] = FINGER_OPEN
        offsets = settled_particle_offsets(self.physics)
        for cup in self.scene.cups:
            base = np.array(cup.position)
            c, s = np.cos(cup.yaw), np.sin(cup.yaw)
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            self.place_particles(cup.id, base + offsets @ rot.T)
        d.ctrl[self.arm_actuators] = arm
        d.ctrl[self.gripper_actuators] = FINGER_OPEN
        self.gripper_command = 0.0
        self.blown_up = False
        mujoco.mj_forward(m, d)
        mujoco.mj_step(m, d, nstep=max(1, int(SETTLE_S / m.opt.timestep)))
        d.time = 0.0

    # --- control ---------------------------------------------------------------
    def apply_action(self, action: np.ndarray) -> None:
        """Set servo targets from a 7-d action (6 joint targets, gripper command).

        Like a robot's driver, a target farther from the current angle than the joint's
        speed limit allows in one control step is brought to that limit.
        """
        q = self.data.qpos[self.arm_qpos_adr]
        reach = MAX_JOINT_SPEED * CONTROL_DT
        self.data.ctrl[self.arm_actuators] = np.clip(action[:N_JOINTS], q - reach, q + reach)
        self.gripper_command = float(action[N_JOINTS])
        closed = self.gripper_command > GRIPPER_CLOSE_THRESHOLD
        self.data.ctrl[self.gripper_actuators] = 0.0 if closed else FINGER_OPEN

    def step(self, n_control_steps: int = 1) -> None:
        """Advance the physics by whole control steps; raises PhysicsError on a blow-up."""
        mujoco.mj_step(self.model, self.data, nstep=self.n_substeps * n_control_steps)
        d = self.data
        # MuJoCo resets a NaN state by itself and only counts a warning: check all three.
        if not np.isfinite(d.qacc).all() or d.warning.number[_BAD_STATE_WARNINGS].sum() > 0:
            self.blown_up = True
            raise PhysicsError(f"physics blow-up at t={d.time:.3f}s (NaN or bad qacc)")
        speed = float(np.abs(d.qvel[self._speed_dofs]).max())
        if speed > MAX_SPEED:
            self.blown_up = True
            raise PhysicsError(
                f"physics blow-up at t={d.time:.3f}s: a body moves at {speed:.0f} m/s or rad/s"
            )

    # --- readings --------------------------------------------------------------
    @property
    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self.arm_qpos_adr].copy()  # (6,)

    @property
    def state(self) -> np.ndarray:
        """The 7-d robot state: joint angles and the last gripper command."""
        out = np.empty(N_DOF)
        out[:N_JOINTS] = self.data.qpos[self.arm_qpos_adr]
        out[N_JOINTS] = self.gripper_command
        return out

    @property
    def finger_opening(self) -> float:
        """Measured distance the fingers are open, summed over both (m)."""
        return float(self.data.qpos[self.finger_qpos_adr].sum())

    @property
    def tool_position(self) -> np.ndarray:
        return self.data.site_xpos[self.tool_site].copy()

    @property
    def tool_rotation(self) -> np.ndarray:
        return self.data.site_xmat[self.tool_site].reshape(3, 3).copy()

    def object_position(self, object_id: str) -> np.ndarray:
        if object_id not in self.object_body:
            raise InvalidInputError(
                f"unknown object id {object_id!r}; in this scene: {', '.join(self.object_body)}"
            )
        return self.data.xpos[self.object_body[object_id]].copy()

    def object_rotation(self, object_id: str) -> np.ndarray:
        return self.data.xmat[self.object_body[object_id]].reshape(3, 3).copy()

    def place_particles(
        self, cup_id: str, positions: np.ndarray, which: np.ndarray | None = None
    ) -> None:
        """Put particles of `cup_id` (all, or the indices `which`) at world `positions`
        (n, 3), at rest and upright. xpos follows at the next forward or step."""
        m, d = self.model, self.data
        idx = np.arange(len(self.particle_bodies[cup_id])) if which is None else np.asarray(which)
        positions = np.asarray(positions, dtype=float).reshape(len(idx), 3)
        for k, xyz in zip(idx, positions, strict=True):
            body, adr = self.particle_bodies[cup_id][k], self.particle_qpos_adr[cup_id][k]
            dof = m.jnt_dofadr[m.body_jntadr[body]]
            if self.physics.particle_joint == "free":  # qpos: position, quaternion
                d.qpos[adr : adr + 3] = xyz
                d.qpos[adr + 3 : adr + 7] = (1.0, 0.0, 0.0, 0.0)
                d.qvel[dof : dof + 6] = 0.0
            else:  # three slide joints: the displacement from the body's own position
                d.qpos[adr : adr + 3] = xyz - m.body_pos[body]
                d.qvel[dof : dof + 3] = 0.0

    def particle_positions(self, cup_id: str) -> np.ndarray:
        """Centres of the particles that started in `cup_id`: (n, 3)."""
        return self.data.xpos[self.particle_bodies[cup_id]].copy()

    def cup_top_height(self, cup_id: str) -> float:
        return float(self.object_position(cup_id)[2] + CUP_HEIGHT)
