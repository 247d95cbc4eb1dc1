"""TabletopEnv: the gymnasium environment of the pick-and-pour benchmark."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Final

import gymnasium as gym
import numpy as np

from langpolicy.constants import N_DOF, N_JOINTS, VALIDATION_SEED_START
from langpolicy.errors import InvalidInputError, PhysicsError, unknown
from langpolicy.sim.camera import Camera, boxes_from_segmentation
from langpolicy.sim.mjcf import PhysicsConfig
from langpolicy.sim.robot import JOINT_HIGH, JOINT_LOW
from langpolicy.sim.scene import Scene, SceneConfig, sample_scene
from langpolicy.sim.seeds import stream, validate_seed
from langpolicy.sim.success import PickDetector, count_particles, tool_distances
from langpolicy.sim.variation import (
    DEFAULT_ILLUMINATION,
    LIGHTING_RANGES,
    Push,
    apply_appearance,
    sample_illumination,
)
from langpolicy.sim.world import World

STREAM_VARIATION: Final[int] = 2
STREAM_PUSH: Final[int] = 4
ACTION_LOW: Final[np.ndarray] = np.concatenate([JOINT_LOW, [0.0]])
ACTION_HIGH: Final[np.ndarray] = np.concatenate([JOINT_HIGH, [1.0]])


@dataclass(frozen=True)
class EnvConfig:
    """Environment options; defaults run the benchmark as trained."""

    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    lighting: str | None = None
    """None: fixed default lights; "train" or "heldout": drawn from that range per scene."""
    appearance: bool = False
    """Perturb object and table colours per scene."""
    max_steps: int = 800
    """Episode truncation, in control steps (40 s)."""

    def __post_init__(self) -> None:
        if self.lighting is not None and self.lighting not in LIGHTING_RANGES:
            raise unknown("lighting", self.lighting, (None, *LIGHTING_RANGES))
        if self.max_steps < 1:
            raise InvalidInputError(f"max_steps must be >= 1, got {self.max_steps}")


class TabletopEnv(gym.Env[np.ndarray, np.ndarray]):
    """Arm + gripper at a table with cups and bowls; joint-position control at 20 Hz.

    Observation and action share the 7-d layout: 6 joint angles (rad) + gripper command g in
    [0, 1] (g > 0.5 closes). The RGB image is rendered at reset (``info["image"]``) and on
    request (``render()``), never every step.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012 (gymnasium API)

    def __init__(self, config: EnvConfig | None = None, render_mode: str | None = "rgb_array"):
        self.config = config or EnvConfig()
        if render_mode not in (None, "rgb_array"):
            raise unknown("render_mode", render_mode, (None, "rgb_array"))
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float64)
        self.action_space = gym.spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float64)
        self.world: World | None = None
        self.camera: Camera | None = None
        self.pick: PickDetector | None = None
        self.steps = 0
        self.status = "ok"
        self._push_left = 0
        self._push_wrench = np.zeros(6)
        self._push_rng = np.random.default_rng(0)

    # --- episode -----------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Options: ``scene`` (a Scene to use as is), ``qpos`` (start joints)."""
        super().reset(seed=seed)
        options = options or {}
        scene = options.get("scene")
        if scene is None:
            scene_seed = (
                validate_seed(seed)
                if seed is not None
                else int(self.np_random.integers(0, VALIDATION_SEED_START))
            )
            scene = sample_scene(scene_seed, self.config.scene)
        elif not isinstance(scene, Scene):
            raise InvalidInputError(f"options['scene'] must be a Scene, got {type(scene).__name__}")
        self._build(scene)
        assert self.world is not None
        self.world.reset(options.get("qpos"))
        self.pick = PickDetector(self.world, scene.task.cup)
        self.steps = 0
        self.status = "ok"
        self._push_left = 0
        self._push_rng = stream(scene.seed, STREAM_PUSH)
        info = self._info()
        if self.render_mode == "rgb_array":
            info["image"] = self.render()
        return self.world.state, info

    def _build(self, scene: Scene) -> None:
        if self.camera is not None:
            self.camera.close()
            self.camera = None
        self.world = World(scene, self.config.physics)
        rng = stream(scene.seed, STREAM_VARIATION)
        light = (
            sample_illumination(rng, self.config.lighting)
            if self.config.lighting is not None
            else DEFAULT_ILLUMINATION
        )
        light.apply(self.world.model)
        if self.config.appearance:
            apply_appearance(self.world.model, rng)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        world = self._require_world()
        a = validate_action(action)
        if self.status != "ok":
            raise InvalidInputError(f"episode has ended with status {self.status!r}; call reset()")
        world.apply_action(a)
        try:
            if self._push_left > 0:
                world.data.xfrc_applied[world.wrist_body] = self._push_wrench
                world.step()
                self._push_left -= 1
                if self._push_left == 0:
                    world.data.xfrc_applied[world.wrist_body] = 0.0
            else:
                world.step()
        except PhysicsError as err:
            self.status = "blowup"
            info = {"status": self.status, "error": str(err), "steps": self.steps}
            return world.state, 0.0, True, False, info
        self.steps += 1
        assert self.pick is not None
        self.pick.update()
        truncated = self.steps >= self.config.max_steps
        if truncated:
            self.status = "timeout"
        return world.state, 0.0, False, truncated, self._info()

    def push(self, push: Push | None = None) -> np.ndarray:
        """Start an external push on the wrist now; returns the wrench applied."""
        world = self._require_world()
        p = push or Push()
        self._push_wrench = p.wrench(self._push_rng)
        self._push_left = max(1, round(p.duration / (world.n_substeps * world.model.opt.timestep)))
        return self._push_wrench.copy()

    # --- readings ------------------------------------------------------------------
    def render(self) -> np.ndarray:
        world = self._require_world()
        if self.camera is None:
            self.camera = Camera(world.model)
        return self.camera.rgb(world.data)

    def ground_truth(self) -> list[dict[str, Any]]:
        """Per object: id, kind, colour, size, shape, position, yaw, bbox (normalized)."""
        world = self._require_world()
        if self.camera is None:
            self.camera = Camera(world.model)
        seg = self.camera.segmentation(world.data)
        boxes = boxes_from_segmentation(seg, world.geom_object, len(world.scene.objects))
        out = []
        for obj, box in zip(world.scene.objects, boxes, strict=True):
            pos = world.object_position(obj.id)
            out.append(
                {
                    "id": obj.id,
                    "kind": obj.cls.kind,
                    "color": obj.cls.color,
                    "size": obj.cls.size,
                    "shape": obj.cls.shape,
                    "position": [round(float(v), 4) for v in pos],
                    "yaw": round(float(obj.yaw), 4),
                    "bbox": None if box is None else [round(v, 4) for v in box],
                }
            )
        return out

    def _info(self) -> dict[str, Any]:
        world = self._require_world()
        assert self.pick is not None
        task = world.scene.task
        particles = count_particles(world, task.cup)
        return {
            "status": self.status,
            "steps": self.steps,
            "finger_opening": world.finger_opening,
            "tool_position": world.tool_position,
            "pick_held": self.pick.last_held,
            "pick_lift": self.pick.last_lift,
            "pick_success": self.pick.succeeded,
            "particles": particles.as_dict(task.bowl),
            "pour_success": particles.pour_success(task.bowl),
            "tool_distance": tool_distances(world),
        }

    def _require_world(self) -> World:
        if self.world is None:
            raise InvalidInputError("the environment has no scene yet; call reset() first")
        return self.world

    def close(self) -> None:
        if self.camera is not None:
            self.camera.close()
            self.camera = None


def validate_action(action: object) -> np.ndarray:
    """A (7,) finite action inside the joint limits and g in [0, 1], or a ValueError."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (N_DOF,):
        raise InvalidInputError(
            f"action must have shape ({N_DOF},) = 6 joint targets + gripper, got {a.shape}"
        )
    if not np.isfinite(a).all():
        raise InvalidInputError(f"action must be finite, got {a.tolist()}")
    bad = np.nonzero((a < ACTION_LOW - 1e-9) | (a > ACTION_HIGH + 1e-9))[0]
    if bad.size:
        i = int(bad[0])
        what = f"joint {i}" if i < N_JOINTS else "gripper command"
        raise InvalidInputError(
            f"action[{i}] ({what}) = {a[i]:.4g} is outside [{ACTION_LOW[i]:.4g}, "
            f"{ACTION_HIGH[i]:.4g}]"
        )
    return a
