"""Dataset schema: the version, file and field names, records in memory, and data errors."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np

from langpolicy.errors import InvalidInputError, LangPolicyError
from langpolicy.sim.scene import MAX_OBJECTS

DATASET_VERSION: Final[int] = 1
"""Bump whenever the layout or the meaning of a field changes."""
DATASET_FORMAT: Final[str] = "langpolicy-dataset"
CHUNK_FORMAT: Final[str] = "langpolicy-dataset-chunk"

# --- directory layout -----------------------------------------------------------------
MANIFEST_NAME: Final[str] = "manifest.json"
CHUNK_DIR: Final[str] = "chunks"
CONTACT_SHEET_NAME: Final[str] = "contact_sheet.png"
LOCK_NAME: Final[str] = ".lock"
TMP_MARKER: Final[str] = ".tmp-"


def chunk_name(index: int) -> str:
    """File name of chunk `index`: ``chunk-000012.h5``."""
    return f"chunk-{index:06d}.h5"


# --- sizes ----------------------------------------------------------------------------
MAX_CANDIDATES: Final[int] = MAX_OBJECTS
"""Object slots per scene (and candidate slots per sub-task image): 6."""
CANDIDATE_DIM: Final[int] = 5
"""Per candidate: class value in [0, 1], then the normalized box x0, y0, x1, y1."""
STATE_DIM: Final[int] = 7
SUBTASKS: Final[tuple[str, str]] = ("pick", "pour")
PNG_COMPRESS_LEVEL: Final[int] = 6

# --- chunk file attributes ------------------------------------------------------------
ATTR_FORMAT: Final[str] = "format"
ATTR_VERSION: Final[str] = "dataset_version"
ATTR_CHUNK_INDEX: Final[str] = "chunk_index"
ATTR_SEED_START: Final[str] = "seed_start"
ATTR_SEED_END: Final[str] = "seed_end"
ATTR_N_EPISODES: Final[str] = "n_episodes"
ATTR_N_FAILURES: Final[str] = "n_failures"
ATTR_HELDOUT: Final[str] = "heldout_words"
ATTR_DIGEST: Final[str] = "content_sha256"
ATTR_COMPLETE: Final[str] = "complete"

# --- groups ---------------------------------------------------------------------------
G_EPISODE: Final[str] = "episode"
G_FAILURE: Final[str] = "failure"

# --- /episode fields (E = episodes in the chunk) --------------------------------------
SEED: Final[str] = "seed"  # (E,) int64
SPLIT: Final[str] = "split"  # (E,) str
TASK_CUP: Final[str] = "task_cup"  # (E,) str
TASK_BOWL: Final[str] = "task_bowl"  # (E,) str
QUANTITY: Final[str] = "quantity"  # (E,) str: some | all (also in /pour)
N_OBJECTS: Final[str] = "n_objects"  # (E,) int8
OBJECT_ID: Final[str] = "object_id"  # (E, 6) str, "" padding
OBJECT_CLASS: Final[str] = "object_class"  # (E, 6) int16, -1 padding
OBJECT_POSITION: Final[str] = "object_position"  # (E, 6, 3) float32, NaN padding
OBJECT_YAW: Final[str] = "object_yaw"  # (E, 6) float32, NaN padding
OBJECT_BBOX: Final[str] = "object_bbox"  # (E, 6, 4) float32, NaN padding / not visible
PARTICLES_TOTAL: Final[str] = "particles_total"  # (E,) int32
PARTICLES_IN_CUP: Final[str] = "particles_in_cup"  # (E,) int32
PARTICLES_IN_TARGET: Final[str] = "particles_in_target"  # (E,) int32
PARTICLES_IN_OTHER_BOWLS: Final[str] = "particles_in_other_bowls"  # (E,) int32
PARTICLES_ELSEWHERE: Final[str] = "particles_elsewhere"  # (E,) int32
POURED_FRACTION: Final[str] = "poured_fraction"  # (E,) float32: left the cup / total
PARTICLE_FIELDS: Final[tuple[str, ...]] = (
    PARTICLES_TOTAL,
    PARTICLES_IN_CUP,
    PARTICLES_IN_TARGET,
    PARTICLES_IN_OTHER_BOWLS,
    PARTICLES_ELSEWHERE,
)

# --- /pick and /pour fields (T = summed steps of the sub-task over the chunk) ---------
IMAGE_PNG: Final[str] = "image_png"  # (E,) vlen uint8: PNG bytes of the (320, 569, 3) RGB
FRAMES_MP4: Final[str] = "frames_mp4"  # (E,) vlen uint8: mp4 of the frame before each command
# (only in datasets made with `generate --frames`; H.264 yuv444p at the control rate)
N_CANDIDATES: Final[str] = "n_candidates"  # (E,) int8: visible objects
CANDIDATE_ID: Final[str] = "candidate_id"  # (E, 6) str, "" padding
CANDIDATE_CLASS: Final[str] = "candidate_class"  # (E, 6) int16, -1 padding
CANDIDATE_BBOX: Final[str] = "candidate_bbox"  # (E, 6, 4) float32, NaN padding
TARGET: Final[str] = "target"  # (E,) str: the object id the sentence refers to
TARGET_SLOT: Final[str] = "target_slot"  # (E,) int8: its row in candidate_*, -1 if unseen
SENTENCE: Final[str] = "sentence"  # (E,) str
FEATURES: Final[str] = "features"  # (E,) str: none, C, S, F, C+S, C+F, S+F, C+S+F
OFFSETS: Final[str] = "offsets"  # (E + 1,) int64: episode e is rows offsets[e]:offsets[e+1]
STATES: Final[str] = "states"  # (T, 7) float32: state observed before each command
COMMANDS: Final[str] = "commands"  # (T, 7) float32: command sent
PHASE: Final[str] = "phase"  # (T,) float32: 0 .. 1 over the sub-task
SUCCESS: Final[str] = "success"  # (E,) bool

# --- /failure fields (F = failed attempts in the chunk) -------------------------------
FAIL_STATUS: Final[str] = "status"  # (F,) str: blowup | no-plan | timeout | pick | pour
FAIL_ERROR: Final[str] = "error"  # (F,) str
FAIL_PICK: Final[str] = "pick_success"  # (F,) bool
FAIL_POUR: Final[str] = "pour_success"  # (F,) bool


class DatasetError(LangPolicyError):
    """A dataset directory cannot be used as asked (other version or arguments, incomplete)."""


class CorruptChunkError(DatasetError):
    """A chunk file is unreadable or fails its checks; the message names the file."""


class DatasetWriteError(DatasetError, OSError):
    """Writing a chunk or the manifest failed (e.g. the disk is full); nothing partial is left."""


@dataclass(frozen=True)
class Candidate:
    """An object visible in a sub-task image: its id, class index and normalized box."""

    id: str
    class_index: int
    bbox: tuple[float, float, float, float]


@dataclass(frozen=True)
class SceneObject:
    """An object of the scene at its start; `bbox` is None when it is not visible."""

    id: str
    class_index: int
    position: tuple[float, float, float]
    yaw: float
    bbox: tuple[float, float, float, float] | None


@dataclass
class SubtaskSample:
    """One sub-task of a kept demonstration, as stored."""

    image_png: bytes
    candidates: list[Candidate]
    sentence: str
    target: str
    features: str
    states: np.ndarray  # (T, 7) float32
    commands: np.ndarray  # (T, 7) float32
    phase: np.ndarray  # (T,) float32
    success: bool
    quantity: str = ""
    frames_mp4: bytes = b""  # the frame before each command, when recorded (else empty)

    def __post_init__(self) -> None:
        if len(self.candidates) > MAX_CANDIDATES:
            raise InvalidInputError(
                f"candidates: at most {MAX_CANDIDATES} allowed, got {len(self.candidates)}"
            )
        t = len(self.states)
        for name, arr, shape in (
            ("states", self.states, (t, STATE_DIM)),
            ("commands", self.commands, (t, STATE_DIM)),
            ("phase", self.phase, (t,)),
        ):
            if arr.shape != shape:
                raise InvalidInputError(f"{name}: shape must be {shape}, got {arr.shape}")

    @property
    def target_slot(self) -> int:
        ids = [c.id for c in self.candidates]
        return ids.index(self.target) if self.target in ids else -1


@dataclass
class EpisodeRecord:
    """A kept demonstration: the scene, both sub-tasks and the particle counts at the end."""

    seed: int
    split: str
    task_cup: str
    task_bowl: str
    quantity: str
    objects: list[SceneObject]
    pick: SubtaskSample
    pour: SubtaskSample
    particles: dict[str, int]  # keys: PARTICLE_FIELDS
    poured_fraction: float

    def __post_init__(self) -> None:
        if len(self.objects) > MAX_OBJECTS:
            raise InvalidInputError(
                f"objects: at most {MAX_OBJECTS} allowed, got {len(self.objects)}"
            )
        missing = [k for k in PARTICLE_FIELDS if k not in self.particles]
        if missing:
            raise InvalidInputError(f"particles: missing {missing}; need {list(PARTICLE_FIELDS)}")

    def subtask(self, name: str) -> SubtaskSample:
        if name not in SUBTASKS:
            raise InvalidInputError(f"subtask must be one of {SUBTASKS}, got {name!r}")
        return self.pick if name == "pick" else self.pour


@dataclass(frozen=True)
class FailureRecord:
    """An attempted seed whose expert did not succeed (it is counted, not kept)."""

    seed: int
    status: str
    error: str
    pick_success: bool
    pour_success: bool
