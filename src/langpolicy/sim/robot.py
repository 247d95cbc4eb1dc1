"""The robot: an arm with the UR5e's kinematics and joint limits plus a parallel-jaw gripper."""

from __future__ import annotations

from typing import Final

import numpy as np

# Joint names in state/action order (the UR5e's).
JOINT_NAMES: Final[tuple[str, ...]] = (
    "shoulder_pan",
    "shoulder_lift",
    "elbow",
    "wrist_1",
    "wrist_2",
    "wrist_3",
)
TWO_PI: Final[float] = 2.0 * np.pi
# UR5e joint limits (rad): +-2 pi everywhere but the elbow (+-pi).
JOINT_LOW: Final[np.ndarray] = np.array([-TWO_PI, -TWO_PI, -np.pi, -TWO_PI, -TWO_PI, -TWO_PI])
JOINT_HIGH: Final[np.ndarray] = -JOINT_LOW
# A ready pose above the table, gripper pointing forward and level.
HOME_QPOS: Final[np.ndarray] = np.array([0.0, -1.9, 2.0, -0.1, 1.5708, 0.0])

MAX_JOINT_SPEED: Final[np.ndarray] = np.array(
    [np.pi, np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi]
)
"""The UR5e's joint speed limits (rad/s): 180 deg/s for the big joints, 360 for the wrist."""
FINGER_OPEN: Final[float] = 0.045
"""Finger slide travel (m) when open; 0 is fully closed."""
GRIPPER_FORCE: Final[float] = 30.0
"""Force limit of the finger actuator (N)."""
TOOL_OFFSET: Final[float] = 0.115
"""Tool point (grasp centre) along the gripper's approach axis, from the flange (m)."""

# Collision bits, shared with the scene: what touches what.
BIT_TABLE: Final[int] = 1
BIT_OBJECT: Final[int] = 2
BIT_ROBOT: Final[int] = 4
BIT_PARTICLE: Final[int] = 8

# Position servo gains per joint (N m / rad) and torque limits (N m), UR5e-sized.
_KP: Final[tuple[float, ...]] = (2500.0, 2500.0, 2000.0, 500.0, 500.0, 500.0)
_FORCE: Final[tuple[float, ...]] = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
_ROBOT_COLLIDE: Final[str] = f'contype="{BIT_ROBOT}" conaffinity="{BIT_TABLE | BIT_OBJECT}"'
_NO_COLLIDE: Final[str] = 'contype="0" conaffinity="0"'


def robot_defaults_xml() -> str:
    """The `<default>` classes the robot uses."""
    return f"""
    <default class="arm">
      <joint damping="2" armature="0.1" frictionloss="0.1"/>
      <geom type="capsule" {_NO_COLLIDE} rgba="0.72 0.74 0.78 1" group="1" density="0"/>
    </default>
    <default class="wrist">
      <joint damping="1" armature="0.05" frictionloss="0.05"/>
      <geom type="capsule" {_ROBOT_COLLIDE} rgba="0.72 0.74 0.78 1" group="1" density="0"
            condim="3" friction="0.8 0.01 0.001"/>
    </default>
    <default class="finger">
      <joint type="slide" damping="60" armature="0.05" range="0 {FINGER_OPEN}"/>
      <geom type="box" {_ROBOT_COLLIDE} rgba="0.15 0.15 0.17 1" condim="4"
            friction="1.5 0.02 0.002" density="0"/>
    </default>"""


def robot_body_xml() -> str:
    """The arm's body tree (UR5e offsets), mounted at the world origin, facing +x."""
    r = JOINT_LOW
    # Body offsets follow the UR5e (d1 0.163, a2 0.425, a3 0.392, d4 0.127+0.006, d5 0.1, d6 0.1).
    return f"""
    <body name="base" pos="0 0 0">
      <inertial pos="0 0 0" mass="4" diaginertia="0.0044 0.0044 0.0072"/>
      <geom class="arm" type="cylinder" size="0.075 0.04" pos="0 0 0.04" rgba="0.2 0.2 0.22 1"/>
      <body name="shoulder_link" pos="0 0 0.163" gravcomp="1">
        <inertial pos="0 0 0" mass="3.7" diaginertia="0.0103 0.0103 0.0067"/>
        <joint name="shoulder_pan" class="arm" axis="0 0 1" range="{r[0]} {-r[0]}"/>
        <geom class="arm" fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
        <body name="upper_arm_link" pos="0 0.138 0" quat="1 0 1 0" gravcomp="1">
          <inertial pos="0 0 0.2125" mass="8.393" diaginertia="0.134 0.134 0.0151"/>
          <joint name="shoulder_lift" class="arm" axis="0 1 0" range="{r[1]} {-r[1]}"/>
          <geom class="arm" fromto="0 0 0 0 0 0.425" size="0.054"/>
          <geom class="arm" fromto="0 -0.06 0 0 0.06 0" size="0.06"/>
          <body name="forearm_link" pos="0 -0.131 0.425" gravcomp="1">
            <inertial pos="0 0 0.196" mass="2.275" diaginertia="0.0312 0.0312 0.004"/>
            <joint name="elbow" class="arm" axis="0 1 0" range="{r[2]} {-r[2]}"/>
            <geom class="arm" fromto="0 0 0 0 0 0.392" size="0.042"/>
            <geom class="arm" fromto="0 -0.05 0 0 0.06 0" size="0.05"/>
            <body name="wrist_1_link" pos="0 0 0.392" quat="1 0 1 0" gravcomp="1">
              <inertial pos="0 0.127 0" mass="1.219" diaginertia="0.0026 0.0026 0.0021"/>
              <joint name="wrist_1" class="wrist" axis="0 1 0" range="{r[3]} {-r[3]}"/>
              <geom class="wrist" fromto="0 -0.04 0 0 0.09 0" size="0.04"/>
              <body name="wrist_2_link" pos="0 0.127 0" gravcomp="1">
                <inertial pos="0 0 0.1" mass="1.219" diaginertia="0.0026 0.0026 0.0021"/>
                <joint name="wrist_2" class="wrist" axis="0 0 1" range="{r[4]} {-r[4]}"/>
                <geom class="wrist" fromto="0 0 -0.04 0 0 0.06" size="0.04"/>
                <body name="wrist_3_link" pos="0 0 0.1" gravcomp="1">
                  <inertial pos="0 0.077 0" mass="0.19" diaginertia="0.0001 0.0001 0.0001"/>
                  <joint name="wrist_3" class="wrist" axis="0 1 0" range="{r[5]} {-r[5]}"/>
                  <geom class="wrist" fromto="0 0 0 0 0.09 0" size="0.038"/>
                  {_gripper_xml()}
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>"""


def _gripper_xml() -> str:
    # Gripper frame: z = approach axis (the flange normal), fingers close along y.
    half_len = 0.04
    return f"""
                  <body name="gripper" pos="0 0.1 0" quat="-1 1 0 0" gravcomp="1">
                    <inertial pos="0 0 0.03" mass="0.6" diaginertia="0.0008 0.0008 0.0006"/>
                    <geom class="wrist" type="box" size="0.03 0.06 0.02" pos="0 0 0.03"
                          rgba="0.25 0.25 0.28 1"/>
                    <site name="tool" pos="0 0 {TOOL_OFFSET}" size="0.006" rgba="1 0.5 0 0.6"
                          group="4"/>
                    <body name="finger_left" pos="0 0.010 {0.105}" gravcomp="1">
                      <inertial pos="0 0 0" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
                      <joint name="finger_left" class="finger" axis="0 1 0"/>
                      <geom class="finger" size="0.02 0.006 {half_len}"/>
                    </body>
                    <body name="finger_right" pos="0 -0.010 {0.105}" gravcomp="1">
                      <inertial pos="0 0 0" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
                      <joint name="finger_right" class="finger" axis="0 -1 0"/>
                      <geom class="finger" size="0.02 0.006 {half_len}"/>
                    </body>
                  </body>"""


def robot_actuator_xml() -> str:
    """Joint position servos (gravity-compensated) and the force-limited finger servo."""
    lines = []
    for name, kp, force in zip(JOINT_NAMES, _KP, _FORCE, strict=True):
        kv = 2.0 * np.sqrt(kp) * 1.0  # critically damped for ~unit effective inertia
        lines.append(
            f'<position name="{name}" joint="{name}" kp="{kp}" kv="{kv:.1f}" '
            f'forcerange="{-force} {force}" ctrlrange="{JOINT_LOW[JOINT_NAMES.index(name)]} '
            f'{JOINT_HIGH[JOINT_NAMES.index(name)]}"/>'
        )
    for side in ("left", "right"):
        # One servo per finger, same command: each squeezes with at most GRIPPER_FORCE, so a
        # cup off-centre is held where it is instead of being shoved.
        lines.append(
            f'<position name="finger_{side}" joint="finger_{side}" kp="1000" kv="50" '
            f'forcerange="{-GRIPPER_FORCE} {GRIPPER_FORCE}" ctrlrange="0 {FINGER_OPEN}"/>'
        )
    return "\n    ".join(lines)
