"""One seed to one stored record: run the expert, describe both sub-tasks, compress images."""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from typing import Any, Final

import numpy as np
from PIL import Image

from langpolicy.constants import CONTROL_HZ
from langpolicy.data.schema import (
    PARTICLES_ELSEWHERE,
    PARTICLES_IN_CUP,
    PARTICLES_IN_OTHER_BOWLS,
    PARTICLES_IN_TARGET,
    PARTICLES_TOTAL,
    PNG_COMPRESS_LEVEL,
    Candidate,
    EpisodeRecord,
    FailureRecord,
    SceneObject,
    SubtaskSample,
)
from langpolicy.data.video import VideoSettings, encode_mp4
from langpolicy.errors import InvalidInputError
from langpolicy.expert.rollout import ExpertEpisode, SubtaskRecord, run_expert
from langpolicy.lang.describe import Description, describe_pick, describe_pour
from langpolicy.sim.env import EnvConfig, TabletopEnv
from langpolicy.sim.objects import object_class
from langpolicy.sim.scene import sample_scene
from langpolicy.sim.seeds import split_of, stream

STREAM_LANGUAGE: Final[int] = 5
"""Seed stream of the sentences: ``np.random.default_rng([seed, 5])``."""
FRAME_VIDEO: Final[VideoSettings] = VideoSettings(CONTROL_HZ)
"""How `generate --frames` stores the frames of a sub-task: one mp4 at the control rate."""


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of an (H, W, 3) uint8 RGB image."""
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise InvalidInputError(f"image must be (H, W, 3) uint8, got {image.shape} {image.dtype}")
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
    return buf.getvalue()


def decode_png(data: bytes | np.ndarray) -> np.ndarray:
    """The (H, W, 3) uint8 RGB image of PNG bytes."""
    raw = data.tobytes() if isinstance(data, np.ndarray) else bytes(data)
    with Image.open(io.BytesIO(raw)) as img:
        return np.asarray(img.convert("RGB"))


def _box(value: Any) -> tuple[float, float, float, float] | None:
    if value is None:
        return None
    x0, y0, x1, y1 = (float(v) for v in value)
    return (x0, y0, x1, y1)


def scene_objects(ground_truth: Sequence[Mapping[str, Any]]) -> list[SceneObject]:
    """Scene objects from ``env.ground_truth()`` dicts."""
    out = []
    for obj in ground_truth:
        x, y, z = (float(v) for v in obj["position"])
        out.append(
            SceneObject(
                str(obj["id"]),
                object_class(str(obj["id"])).index,
                (x, y, z),
                float(obj["yaw"]),
                _box(obj.get("bbox")),
            )
        )
    return out


def candidates(ground_truth: Sequence[Mapping[str, Any]]) -> list[Candidate]:
    """The objects visible in the image (those with a box), in scene order."""
    out = []
    for obj in ground_truth:
        box = _box(obj.get("bbox"))
        if box is not None:
            out.append(Candidate(str(obj["id"]), object_class(str(obj["id"])).index, box))
    return out


def _subtask(rec: SubtaskRecord, description: Description, quantity: str = "") -> SubtaskSample:
    if rec.image is None:
        raise InvalidInputError(f"the {rec.name} record has no image; use record_images=True")
    return SubtaskSample(
        image_png=encode_png(rec.image),
        candidates=candidates(rec.objects),
        sentence=description.text,
        target=description.target,
        features=description.features,
        states=np.asarray(rec.states, dtype=np.float32),
        commands=np.asarray(rec.commands, dtype=np.float32),
        phase=np.asarray(rec.phase, dtype=np.float32),
        success=bool(rec.success),
        quantity=quantity,
        frames_mp4=b"" if rec.frames is None else encode_mp4(rec.frames, FRAME_VIDEO),
    )


def particle_counts(particles: Mapping[str, Any]) -> dict[str, int]:
    """The stored particle counts from the env's particle dict."""
    in_bowls = sum(int(v) for v in dict(particles.get("in_bowl", {})).values())
    in_target = int(particles.get("in_target", 0))
    return {
        PARTICLES_TOTAL: int(particles.get("total", 0)),
        PARTICLES_IN_CUP: int(particles.get("in_cup", 0)),
        PARTICLES_IN_TARGET: in_target,
        PARTICLES_IN_OTHER_BOWLS: in_bowls - in_target,
        PARTICLES_ELSEWHERE: int(particles.get("elsewhere", 0)),
    }


def failure_of(seed: int, episode: ExpertEpisode) -> FailureRecord:
    """The failure record of an unsuccessful demonstration."""
    if episode.status != "ok":
        status = str(episode.status)
    else:
        status = "pick" if not episode.pick.success else "pour"
    return FailureRecord(
        seed, status, episode.error, bool(episode.pick.success), bool(episode.pour.success)
    )


def record_of(episode: ExpertEpisode, heldout_words: bool) -> EpisodeRecord:
    """The stored record of a successful demonstration; sentences from the language stream."""
    scene = episode.scene
    classes = [o.cls for o in scene.objects]
    rng = stream(scene.seed, STREAM_LANGUAGE)
    pick_text = describe_pick(classes, scene.task.cup, rng, heldout_words)
    pour_text = describe_pour(classes, scene.task.bowl, scene.task.quantity, rng, heldout_words)
    return EpisodeRecord(
        seed=scene.seed,
        split=split_of(scene.seed),
        task_cup=scene.task.cup,
        task_bowl=scene.task.bowl,
        quantity=scene.task.quantity,
        objects=scene_objects(episode.pick.objects),
        pick=_subtask(episode.pick, pick_text),
        pour=_subtask(episode.pour, pour_text, scene.task.quantity),
        particles=particle_counts(episode.particles),
        poured_fraction=float(episode.poured_fraction),
    )


def make_env() -> TabletopEnv:
    """The environment a generation worker reuses for all its seeds."""
    return TabletopEnv(EnvConfig(), render_mode=None)


def build_episode(
    seed: int, env: TabletopEnv, heldout_words: bool = False, frames: bool = False
) -> EpisodeRecord | FailureRecord:
    """Demonstrate the scene of `seed`: its record if pick and pour succeed, else a failure.
    `frames` also records the camera before every command."""
    episode = run_expert(sample_scene(seed), env=env, record_images=True, record_frames=frames)
    if not episode.success:
        return failure_of(seed, episode)
    return record_of(episode, heldout_words)
