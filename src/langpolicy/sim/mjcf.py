"""Composes a scene's MJCF in code: table, camera, lights, robot, cups with particles, bowls."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from langpolicy.errors import InvalidInputError
from langpolicy.sim.objects import (
    BOWL_BOTTOM,
    BOWL_GEOMETRY,
    BOWL_WALL,
    CUP_BOTTOM,
    CUP_HEIGHT,
    CUP_INNER_RADIUS,
    CUP_WALL,
)
from langpolicy.sim.robot import (
    BIT_OBJECT,
    BIT_PARTICLE,
    BIT_ROBOT,
    BIT_TABLE,
    robot_actuator_xml,
    robot_body_xml,
    robot_defaults_xml,
)
from langpolicy.sim.scene import PlacedObject, Scene

CAMERA_POS: Final[tuple[float, float, float]] = (1.50, 0.0, 1.05)
CAMERA_TARGET: Final[tuple[float, float, float]] = (0.38, 0.0, 0.12)
CAMERA_FOVY: Final[float] = 50.0
CUP_WALL_SEGMENTS: Final[int] = 12
BOWL_WALL_SEGMENTS: Final[int] = 14
CUP_MASS: Final[float] = 0.12
TABLE_FRICTION: Final[float] = 0.5
"""The table's friction wins every contact with it (priority 2): a cup pushed sideways at
grasp height then slides instead of tipping (it tips when friction * height > radius)."""
PARTICLE_JOINTS: Final[tuple[str, ...]] = ("slide", "free")
_SLIDE_XYZ: Final[str] = "".join(
    f'<joint type="slide" axis="{axis}"/>' for axis in ("1 0 0", "0 1 0", "0 0 1")
)


@dataclass(frozen=True)
class PhysicsConfig:
    """Physics settings; defaults are the measured trade-off (see benchmarks/sim_speed.py)."""

    timestep: float = 0.005
    particles_per_cup: int = 24
    particle_radius: float = 0.0075
    particle_mass: float = 0.002
    particle_condim: int = 1
    """1 = frictionless particle contacts (one constraint row each, the fastest)."""
    particle_joint: str = "slide"
    """How a particle moves. "slide": three slide joints, translation only (3 degrees of
    freedom). A frictionless contact pushes along the normal, through a sphere's centre, so
    it never turns a particle: the free joint's three rotations carry nothing but cost the
    solver (1.45x slower expert episodes, benchmarks/sim_speed.py). "free": a free joint, as
    datasets made before 2026-12-22 were simulated; needed when particle contacts have
    friction (particle_condim > 1), which turns them."""
    solver: str = "Newton"
    iterations: int = 30
    impratio: float = 1.0
    cone: str = "pyramidal"
    """Pyramidal cones held every grasp in the sweep; elliptic (impratio 10) let the
    fingers sink into the cup wall under load and lost 4 of 10 cups."""
    noslip_iterations: int = 4
    sleep: bool = True
    """Let bodies at rest sleep (MuJoCo's island sleeping): the cup nobody touches and
    particles that have landed cost almost nothing. 1.7x faster episodes, same outcomes."""

    def __post_init__(self) -> None:
        if not 0.0005 <= self.timestep <= 0.01:
            raise InvalidInputError(f"timestep must be in [0.0005, 0.01] s, got {self.timestep}")
        if self.particles_per_cup < 0 or self.particles_per_cup > 60:
            raise InvalidInputError(
                f"particles_per_cup must be in [0, 60], got {self.particles_per_cup}"
            )
        if self.particle_condim not in (1, 3, 4, 6):
            raise InvalidInputError(
                f"particle_condim must be one of 1, 3, 4, 6, got {self.particle_condim}"
            )
        if self.particle_joint not in PARTICLE_JOINTS:
            raise InvalidInputError(
                f"particle_joint must be one of {', '.join(PARTICLE_JOINTS)}, "
                f"got {self.particle_joint!r}"
            )
        if self.particle_joint == "slide" and self.particle_condim != 1:
            raise InvalidInputError(
                f"particle_joint='slide' holds only frictionless particles (particle_condim=1); "
                f"particle_condim={self.particle_condim} turns them: use particle_joint='free'"
            )
        if self.cone not in ("pyramidal", "elliptic"):
            raise InvalidInputError(f"cone must be pyramidal or elliptic, got {self.cone!r}")
        if self.solver not in ("Newton", "CG", "PGS"):
            raise InvalidInputError(f"solver must be Newton, CG or PGS, got {self.solver!r}")


def camera_xyaxes(pos: tuple[float, ...], target: tuple[float, ...]) -> np.ndarray:
    """MuJoCo camera `xyaxes` (right, up) for a camera at `pos` looking at `target`."""
    forward = np.subtract(target, pos)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return np.concatenate([right, up])


def _fmt(values: Any) -> str:
    return " ".join(f"{float(v):.6g}" for v in np.ravel(values))


def _ring_walls(
    name: str, inner: float, wall: float, height: float, z0: float, n: int, cls: str
) -> list[str]:
    r_mid = inner + wall / 2.0
    half_w = r_mid * np.tan(np.pi / n) + wall / 2.0  # overlap a little: no gaps at the seams
    geoms = []
    for k in range(n):
        a = 2.0 * np.pi * k / n
        pos = (r_mid * np.cos(a), r_mid * np.sin(a), z0 + height / 2.0)
        geoms.append(
            f'<geom name="{name}_wall{k}" class="{cls}" type="box" '
            f'size="{_fmt((wall / 2.0, half_w, height / 2.0))}" pos="{_fmt(pos)}" '
            f'euler="0 0 {a:.6g}"/>'
        )
    return geoms


def _cup_xml(obj: PlacedObject, physics: PhysicsConfig) -> str:
    name = obj.id
    x, y, _ = obj.position
    geoms = [
        f'<geom name="{name}_bottom" class="object" type="cylinder" '
        f'size="{_fmt((CUP_INNER_RADIUS + CUP_WALL, CUP_BOTTOM / 2))}" '
        f'pos="0 0 {CUP_BOTTOM / 2:.6g}"/>'
    ]
    geoms += _ring_walls(
        name,
        CUP_INNER_RADIUS,
        CUP_WALL,
        CUP_HEIGHT - CUP_BOTTOM,
        CUP_BOTTOM,
        CUP_WALL_SEGMENTS,
        "object",
    )
    inertia = CUP_MASS * (CUP_INNER_RADIUS + CUP_WALL) ** 2 / 2
    body = [
        f'<body name="{name}" pos="{_fmt((x, y, 0.0))}" euler="0 0 {obj.yaw:.6g}">',
        f'  <freejoint name="{name}"/>',
        f'  <inertial pos="0 0 {CUP_HEIGHT * 0.4:.4g}" mass="{CUP_MASS}" '
        f'diaginertia="{_fmt((inertia, inertia, inertia))}"/>',
        *[
            "  " + g.replace('class="object"', f'class="object" rgba="{_fmt(obj.cls.rgba)}"')
            for g in geoms
        ],
        "</body>",
    ]
    return "\n".join(body)


def particle_offsets(n: int, radius: float) -> np.ndarray:
    """Initial particle centres in the cup frame, stacked in layers: (n, 3)."""
    ring_r = CUP_INNER_RADIUS - radius - 0.001
    per_ring = max(1, int(2 * np.pi * ring_r / (2.05 * radius)))
    out: list[tuple[float, float, float]] = []
    layer = 0
    while len(out) < n:
        z = CUP_BOTTOM + radius + 0.0005 + layer * 2.05 * radius
        phase = (np.pi / per_ring) * (layer % 2)
        out.append((0.0, 0.0, z))
        for k in range(per_ring):
            a = phase + 2 * np.pi * k / per_ring
            out.append((ring_r * np.cos(a), ring_r * np.sin(a), z))
        layer += 1
    return np.array(out[:n])


def _particles_xml(obj: PlacedObject, physics: PhysicsConfig) -> str:
    x, y, _ = obj.position
    rgba = _fmt(np.clip(np.array(obj.cls.rgba) * 0.5 + 0.35, 0, 1)[:3]) + " 1"
    joints = _SLIDE_XYZ if physics.particle_joint == "slide" else "<freejoint/>"
    lines = []
    for k, off in enumerate(particle_offsets(physics.particles_per_cup, physics.particle_radius)):
        pos = (x + off[0], y + off[1], off[2])
        lines.append(
            f'<body name="{obj.id}_p{k}" pos="{_fmt(pos)}">'
            f'{joints}<geom class="particle" rgba="{rgba}"/></body>'
        )
    return "\n".join(lines)


def _bowl_xml(obj: PlacedObject) -> str:
    name = obj.id
    size = obj.cls.size or "large"
    half, height = BOWL_GEOMETRY[size]
    x, y, _ = obj.position
    rgba = f'rgba="{_fmt(obj.cls.rgba)}"'
    geoms: list[str]
    if obj.cls.shape == "square":
        inner = half - BOWL_WALL
        geoms = [
            f'<geom name="{name}_bottom" class="object" type="box" {rgba} '
            f'size="{_fmt((half, half, BOWL_BOTTOM / 2))}" pos="0 0 {BOWL_BOTTOM / 2:.6g}"/>'
        ]
        for k in range(4):
            a = np.pi / 2 * k
            pos = (
                (inner + BOWL_WALL / 2) * np.cos(a),
                (inner + BOWL_WALL / 2) * np.sin(a),
                height / 2,
            )
            geoms.append(
                f'<geom name="{name}_wall{k}" class="object" type="box" {rgba} '
                f'size="{_fmt((BOWL_WALL / 2, half, height / 2))}" pos="{_fmt(pos)}" '
                f'euler="0 0 {a:.6g}"/>'
            )
    else:
        geoms = [
            f'<geom name="{name}_bottom" class="object" type="cylinder" {rgba} '
            f'size="{_fmt((half, BOWL_BOTTOM / 2))}" pos="0 0 {BOWL_BOTTOM / 2:.6g}"/>'
        ]
        walls = _ring_walls(
            name, half - BOWL_WALL, BOWL_WALL, height, 0.0, BOWL_WALL_SEGMENTS, "object"
        )
        geoms += [w.replace('class="object"', f'class="object" {rgba}') for w in walls]
    body = [f'<body name="{name}" pos="{_fmt((x, y, 0.0))}" euler="0 0 {obj.yaw:.6g}">']
    body += [f"  {g}" for g in geoms]
    body.append("</body>")
    return "\n".join(body)


def scene_xml(scene: Scene, physics: PhysicsConfig | None = None) -> str:
    """The complete MJCF of a scene."""
    phys = physics or PhysicsConfig()
    xyaxes = _fmt(camera_xyaxes(CAMERA_POS, CAMERA_TARGET))
    objects = []
    for obj in scene.objects:
        if obj.cls.kind == "cup":
            objects.append(_cup_xml(obj, phys))
            objects.append(_particles_xml(obj, phys))
        else:
            objects.append(_bowl_xml(obj))
    obj_collide = (
        f'contype="{BIT_OBJECT}" conaffinity="{BIT_TABLE | BIT_OBJECT | BIT_ROBOT | BIT_PARTICLE}"'
    )
    return f"""<mujoco model="langpolicy-tabletop">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{phys.timestep}" integrator="implicitfast" cone="{phys.cone}"
          impratio="{phys.impratio}" solver="{phys.solver}" iterations="{phys.iterations}"
          ls_iterations="10" tolerance="1e-7" noslip_iterations="{phys.noslip_iterations}">
    <flag warmstart="enable" sleep="{"enable" if phys.sleep else "disable"}"/>
  </option>
  <size memory="16M"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.25 0.25 0.25" diffuse="0.2 0.2 0.2" specular="0 0 0"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.82 0.86 0.92"
             rgb2="0.55 0.6 0.68" width="32" height="32"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.78 0.70 0.58"
             rgb2="0.74 0.66 0.54" width="64" height="64"/>
    <material name="table" texture="grid" texrepeat="8 8" reflectance="0"/>
  </asset>
  <default>
    {robot_defaults_xml()}
    <default class="object">
      <geom {obj_collide} condim="4" friction="1.5 0.02 0.002" density="0"/>
    </default>
    <default class="particle">
      <geom type="sphere" size="{phys.particle_radius}" mass="{phys.particle_mass}"
            contype="{BIT_PARTICLE}" conaffinity="{BIT_TABLE | BIT_OBJECT | BIT_PARTICLE}"
            condim="{phys.particle_condim}" priority="1" friction="0.3 0.005 0.0001"
            solref="0.005 1"/>
    </default>
  </default>
  <worldbody>
    <light name="key" directional="true" pos="0.5 0 2" dir="0 0 -1" castshadow="false"
           diffuse="0.7 0.7 0.7" specular="0.1 0.1 0.1"/>
    <light name="fill" directional="true" pos="1 1 2" dir="-0.3 -0.3 -1" castshadow="false"
           diffuse="0.25 0.25 0.25" specular="0 0 0"/>
    <camera name="main" pos="{_fmt(CAMERA_POS)}" xyaxes="{xyaxes}" fovy="{CAMERA_FOVY}"/>
    <geom name="floor" type="plane" size="4 4 0.05" pos="0 0 -0.75" rgba="0.35 0.36 0.4 1"
          contype="0" conaffinity="0"/>
    <geom name="table_body" type="box" size="0.75 1.0 0.37" pos="0.45 0 -0.38"
          rgba="0.55 0.45 0.35 1" contype="0" conaffinity="0"/>
    <geom name="table" type="plane" size="0.75 1.0 0.05" pos="0.45 0 0" material="table"
          contype="{BIT_TABLE}" conaffinity="{BIT_OBJECT | BIT_ROBOT | BIT_PARTICLE}"
          condim="3" friction="{TABLE_FRICTION} 0.005 0.0001" priority="2"/>
    {robot_body_xml()}
    {chr(10).join(objects)}
  </worldbody>
  <actuator>
    {robot_actuator_xml()}
  </actuator>
</mujoco>"""
