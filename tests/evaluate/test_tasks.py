"""`--tasks`: per-line overrides of a seed's targets and sentences, checked against its scene."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.runner import generated_descriptions, generated_texts
from langpolicy.evaluate.tasks import TaskSpec, parse_task, read_tasks, resolve
from langpolicy.sim.scene import sample_scene

SEED = 1_000_012  # cups blue, green (task: green); four bowls (task: large square green)


def write(tmp_path: Path, *lines: object) -> Path:
    path = tmp_path / "tasks.jsonl"
    path.write_text("".join((x if isinstance(x, str) else json.dumps(x)) + "\n" for x in lines))
    return path


def test_a_bare_seed_runs_the_seeds_own_task_and_sentences() -> None:
    task = resolve(TaskSpec(SEED))
    scene = sample_scene(SEED)
    assert task.scene == scene
    assert (task.pick_text, task.pour_text) == generated_texts(scene)
    assert task.pour_features == generated_descriptions(scene)[1].features


def test_given_sentences_replace_the_generated_ones() -> None:
    task = resolve(TaskSpec(SEED, pick_text="grab the green mug", pour_text="tip it all out"))
    assert (task.pick_text, task.pour_text) == ("grab the green mug", "tip it all out")
    assert task.scene.task == sample_scene(SEED).task


def test_an_overridden_target_gets_a_sentence_generated_for_it() -> None:
    seed_pick, seed_pour = generated_texts(sample_scene(SEED))
    task = resolve(TaskSpec(SEED, cup="cup-blue", bowl="bowl-small-square-red", quantity="all"))
    assert (task.scene.task.cup, task.scene.task.bowl, task.scene.task.quantity) == (
        "cup-blue",
        "bowl-small-square-red",
        "all",
    )
    assert task.scene.objects == sample_scene(SEED).objects  # the seed's layout
    # described for the new targets, from the seed's language stream
    assert (task.pick_text, task.pour_text) == generated_texts(task.scene)
    assert task.pick_text != seed_pick and task.pour_text != seed_pour
    assert (task.pick_features, task.pour_features) == ("C", "S")  # the only small bowl


def test_an_unchanged_target_keeps_the_seeds_sentence() -> None:
    seed_pick, seed_pour = generated_texts(sample_scene(SEED))
    task = resolve(TaskSpec(SEED, cup="cup-blue"))
    assert task.pour_text == seed_pour and task.pick_text != seed_pick


def test_a_target_absent_from_the_scene_names_the_objects_present(tmp_path: Path) -> None:
    path = write(tmp_path, {"seed": SEED}, {"seed": SEED, "cup": "cup-red"})
    with pytest.raises(InvalidInputError) as err:
        read_tasks(path)
    msg = str(err.value)
    assert f"{path}:2" in msg and "'cup-red' is not in the scene" in msg
    assert all(oid in msg for oid in sample_scene(SEED).ids)


def test_a_target_of_the_wrong_kind_is_refused() -> None:
    with pytest.raises(InvalidInputError, match="cup id"):
        resolve(TaskSpec(SEED, cup="bowl-small-square-red"))


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ({"cup": "cup-blue"}, "'seed' is required"),
        ({"seed": "1000012"}, "'seed' must be an integer"),
        ({"seed": SEED, "colour": "red"}, "unknown field 'colour'"),
        ({"seed": SEED, "quantity": "lots"}, "'quantity' must be one of some, all, got 'lots'"),
        ({"seed": SEED, "pick_text": ""}, "'pick_text' must be a non-empty string"),
        ([SEED], "must be a JSON object"),
    ],
)
def test_malformed_lines_name_the_field_and_value(line: object, message: str) -> None:
    with pytest.raises(InvalidInputError, match=message):
        parse_task(line, "tasks.jsonl:1")


def test_read_tasks_skips_blank_lines_and_reports_bad_json(tmp_path: Path) -> None:
    specs = read_tasks(write(tmp_path, {"seed": SEED}, "", {"seed": SEED, "quantity": "all"}))
    assert [s.quantity for s in specs] == [None, "all"]
    with pytest.raises(InvalidInputError, match=r"tasks.jsonl:1: not valid JSON"):
        read_tasks(write(tmp_path, "{seed: 1}"))
    with pytest.raises(InvalidInputError, match="holds no task"):
        read_tasks(write(tmp_path, ""))
