"""`--tasks FILE.jsonl`: episodes given one per line, overriding a seed's targets and sentences."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from langpolicy.constants import QUANTITIES
from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.runner import generated_descriptions
from langpolicy.lang.tokenize import check_sentence
from langpolicy.sim.scene import Scene, sample_scene
from langpolicy.sim.seeds import validate_seed

TASK_FIELDS: Final[tuple[str, ...]] = ("seed", "cup", "bowl", "quantity", "pick_text", "pour_text")


@dataclass(frozen=True)
class TaskSpec:
    """One episode: a seed's scene, with optional overrides of the task and the sentences."""

    seed: int
    cup: str | None = None
    bowl: str | None = None
    quantity: str | None = None
    pick_text: str | None = None
    pour_text: str | None = None


@dataclass(frozen=True)
class ResolvedTask:
    """What an episode runs: the scene with its task, both sentences, and the feature set
    the generator's description of each target uses (for the by-feature statistics)."""

    scene: Scene
    pick_text: str
    pour_text: str
    pick_features: str
    pour_features: str


def resolve(spec: TaskSpec, heldout_words: bool = False, where: str = "") -> ResolvedTask:
    """The seed's scene with the overrides applied.

    A target absent from the scene is an error naming the objects present. A sentence not
    given is the seed's own if its target is unchanged, else one generated for the new one.
    For a given sentence the feature set is the one the generator would use for its target.
    """
    prefix = f"{where}: " if where else ""
    for key in ("pick_text", "pour_text"):
        value = getattr(spec, key)
        if value is not None:
            try:
                check_sentence(value, key)
            except InvalidInputError as err:
                raise InvalidInputError(f"{prefix}{err}") from None
    try:
        validate_seed(spec.seed)
    except InvalidInputError as err:
        raise InvalidInputError(f"{prefix}{err}") from None
    scene = sample_scene(spec.seed)
    for kind, oid in (("cup", spec.cup), ("bowl", spec.bowl)):
        if oid is not None and oid not in scene.ids:
            raise InvalidInputError(
                f"{prefix}{kind} {oid!r} is not in the scene of seed {spec.seed}; objects "
                f"present: {', '.join(scene.ids)} (`langpolicy scene --seed {spec.seed}`)"
            )
    try:
        task_scene = scene.with_task(spec.cup, spec.bowl, spec.quantity)
    except InvalidInputError as err:
        raise InvalidInputError(f"{prefix}{err}") from None
    seed_pick, seed_pour = generated_descriptions(scene, heldout_words)
    new_pick, new_pour = generated_descriptions(task_scene, heldout_words)
    pick = seed_pick if task_scene.task.cup == scene.task.cup else new_pick
    same_pour = (task_scene.task.bowl, task_scene.task.quantity) == (
        scene.task.bowl,
        scene.task.quantity,
    )
    pour = seed_pour if same_pour else new_pour
    return ResolvedTask(
        task_scene,
        spec.pick_text or pick.text,
        spec.pour_text or pour.text,
        pick.features,
        pour.features,
    )


def parse_task(obj: Any, where: str = "") -> TaskSpec:
    """A TaskSpec from one decoded JSON line; errors name the field and the value."""
    prefix = f"{where}: " if where else ""
    if not isinstance(obj, dict):
        raise InvalidInputError(f"{prefix}a task must be a JSON object, got {obj!r}")
    extra = [k for k in obj if k not in TASK_FIELDS]
    if extra:
        raise InvalidInputError(
            f"{prefix}unknown field {extra[0]!r}; valid: {', '.join(TASK_FIELDS)}"
        )
    if "seed" not in obj:
        raise InvalidInputError(f"{prefix}field 'seed' is required")
    seed = obj["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise InvalidInputError(f"{prefix}field 'seed' must be an integer, got {seed!r}")
    try:
        validate_seed(seed)
    except InvalidInputError as err:
        raise InvalidInputError(f"{prefix}field 'seed': {err}") from None
    values: dict[str, str | None] = {}
    for key in TASK_FIELDS[1:]:
        value = obj.get(key)
        if value is not None and (not isinstance(value, str) or not value.strip()):
            raise InvalidInputError(
                f"{prefix}field {key!r} must be a non-empty string, got {value!r}"
            )
        if key.endswith("_text") and value is not None:
            try:
                check_sentence(value, key)
            except InvalidInputError as err:
                raise InvalidInputError(f"{prefix}{err}") from None
        values[key] = value
    if values["quantity"] is not None and values["quantity"] not in QUANTITIES:
        raise InvalidInputError(
            f"{prefix}field 'quantity' must be one of {', '.join(QUANTITIES)}, "
            f"got {values['quantity']!r}"
        )
    return TaskSpec(seed, **values)


def read_tasks(path: str | Path, heldout_words: bool = False) -> list[TaskSpec]:
    """Every line of a JSONL file, checked against its seed's scene (blank lines skipped)."""
    p = Path(path)
    if p.is_dir():
        raise InvalidInputError(f"the tasks file {p} is a directory")
    try:
        raw = p.read_bytes().split(b"\n")
    except OSError as err:
        raise InvalidInputError(f"cannot read the tasks file {p}: {err.strerror}") from None
    specs = []
    for number, data in enumerate(raw, start=1):
        where = f"{p}:{number}"
        try:
            line = data.decode("utf-8-sig" if number == 1 else "utf-8")
        except UnicodeDecodeError as err:
            raise InvalidInputError(
                f"{where}: not UTF-8 text (byte 0x{data[err.start]:02x} at column "
                f"{err.start + 1}); save the file as UTF-8"
            ) from None
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as err:
            raise InvalidInputError(f"{where}: not valid JSON ({err.msg})") from None
        spec = parse_task(obj, where)
        resolve(spec, heldout_words, where)  # fail before any episode runs
        specs.append(spec)
    if not specs:
        raise InvalidInputError(f"the tasks file {p} holds no task")
    return specs
