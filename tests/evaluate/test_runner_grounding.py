"""evaluate/runner.py with fakes: sentences are grounded before any step, a refused one moves
nothing unless forced, the outcome is judged against the objects the sentences name (the
scene's own task without sentences), and the policy reads the grounded instruction or the
user's words."""

from __future__ import annotations

import pytest

from evaluate.fakes import FakeEnv, FakeGrounder, FakePerception, FakePolicy, belief
from evaluate.runner_cases import GROUNDER, PICK_TEXT, POUR_TEXT, SEED, _run
from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.runner import RunnerConfig, generated_texts, run_episode
from langpolicy.sim.scene import Scene


def test_a_sentence_that_fits_no_object_is_refused_before_any_step(scene: Scene) -> None:
    env = FakeEnv(pick_from=1, pour_from=1)
    policy = FakePolicy({"pick": 1, "pour": 1})
    out = _run(
        scene, policy, env, grounding="instruction", pick_text="grab the green cup",
        pour_text=POUR_TEXT,
    )  # fmt: skip
    assert out.status == "refused" and env.steps == 0 and policy.resets == []
    assert out.pick_success is False and out.pour_success is False and not out.seq_success
    assert out.pick.text == "grab the green cup" and out.pour is not None
    assert out.pour.text == POUR_TEXT
    assert out.grounding["pick"]["status"] == "no_match" and out.grounding["pour"]["status"] == "ok"
    assert out.to_json()["pick_grounding"] == "no_match"
    assert (out.cup, out.bowl, out.quantity) == (
        scene.task.cup,
        scene.task.bowl,
        scene.task.quantity,
    )


def test_an_ambiguous_sentence_is_refused_too_and_force_runs_it(scene: Scene) -> None:
    texts = {"pick_text": "grab the cup", "pour_text": POUR_TEXT}
    for grounding in ("instruction", "check"):
        out = _run(
            scene, FakePolicy({"pick": 1, "pour": 1}), FakeEnv(), grounding=grounding, **texts
        )
        assert out.status == "refused" and out.grounding["pick"]["status"] == "ambiguous"
    env = FakeEnv(pick_from=1, pour_from=1)
    forced = _run(scene, FakePolicy({"pick": 1, "pour": 1}), env, grounding="instruction",
                  force=True, **texts)  # fmt: skip
    assert forced.status == "ok" and env.steps == 1 + 20 + 1 + 10
    assert forced.grounding["pick"]["status"] == "ambiguous"


def test_with_grounding_off_no_sentence_is_grounded(scene: Scene) -> None:
    texts = {"pick_text": "grab the green cup", "pour_text": POUR_TEXT}
    policy, nothing = FakePolicy({"pick": 1, "pour": 1}), FakeGrounder({})  # reads no sentence
    out = _run(scene, policy, FakeEnv(), grounding="off", grounder=nothing, **texts)
    assert out.status == "ok" and out.grounding == {} and out.cup == scene.task.cup


def test_success_is_judged_against_the_objects_the_sentences_name(scene: Scene) -> None:
    perception = FakePerception()
    cfg = RunnerConfig(max_pick_steps=4, max_pour_steps=4)
    out = run_episode(
        FakePolicy({"pick": 2, "pour": 2}), scene, perception, pick_text=PICK_TEXT,  # type: ignore[arg-type]
        pour_text=POUR_TEXT, cfg=cfg, env=FakeEnv(), grounder=GROUNDER,  # type: ignore[arg-type]
    )  # fmt: skip
    assert (out.cup, out.bowl, out.quantity) == ("cup-blue", "bowl-small-square-yellow", "all")
    # perception is asked about the sentence's objects: "" while grounding, then the targets
    assert perception.targets == ["", "cup-blue", "bowl-small-square-yellow"]
    scene_judged = run_episode(
        FakePolicy({"pick": 2, "pour": 2}), scene, FakePerception(), pick_text=PICK_TEXT,  # type: ignore[arg-type]
        pour_text=POUR_TEXT, cfg=cfg, env=FakeEnv(), grounder=GROUNDER, judge="scene",  # type: ignore[arg-type]
    )  # fmt: skip
    assert (scene_judged.cup, scene_judged.quantity) == ("cup-red", "some")


def test_without_sentences_the_judge_is_the_scene(scene: Scene) -> None:
    texts = generated_texts(scene)
    grounder = FakeGrounder(
        {texts[0]: belief(texts[0], kind="cup", color="blue"),  # misread on purpose
         texts[1]: belief(texts[1], kind="bowl", quantity="all")}
    )  # fmt: skip
    out = _run(scene, FakePolicy({"pick": 1, "pour": 1}), FakeEnv(), grounding="check",
               grounder=grounder)  # fmt: skip
    assert out.status == "ok" and (out.cup, out.quantity) == ("cup-red", "some")


def test_a_judge_that_does_not_exist_is_refused(scene: Scene) -> None:
    with pytest.raises(InvalidInputError, match=r"^unknown judge 'teacher'; valid: 'sentence'"):
        _run(scene, FakePolicy({"pick": 1, "pour": 1}), FakeEnv(), judge="teacher")


@pytest.mark.parametrize("grounding", ["instruction", "check"])
def test_the_policy_reads_the_grounded_instruction_or_the_users_words(
    scene: Scene, grounding: str
) -> None:
    from langpolicy.evaluate.sentences import perceive
    from langpolicy.grounding.resolve import ground

    env = FakeEnv()
    policy = FakePolicy({"pick": 1, "pour": 1})
    out = _run(scene, policy, env, grounding=grounding, pick_text=PICK_TEXT, pour_text=POUR_TEXT)
    env.reset(options={"scene": scene})
    seen = perceive(env, FakePerception())  # type: ignore[arg-type]
    want = {k: ground(GROUNDER.table[t], k, seen).instruction for k, t in
            (("pick", PICK_TEXT), ("pour", POUR_TEXT))}  # fmt: skip
    assert want["pick"] and want["pick"] != PICK_TEXT
    read = [text for text, _ in policy.resets]
    assert read == (
        [want["pick"], want["pour"]] if grounding == "instruction" else [PICK_TEXT, POUR_TEXT]
    )
    assert [obs["instruction"] for obs in policy.acts] == read
    assert (out.pick.text, out.pour.text if out.pour else None) == (PICK_TEXT, POUR_TEXT)


def test_a_given_sentence_replaces_only_its_own(scene: Scene) -> None:
    policy = FakePolicy({"pick": 1, "pour": 1})
    out = _run(scene, policy, FakeEnv(), pick_text="grab the red cup")
    assert out.pick.text == "grab the red cup" and out.pour is not None
    assert out.pour.text == generated_texts(scene)[1]
    out = _run(scene, policy, FakeEnv(), pour_text=POUR_TEXT)
    assert out.pick.text == generated_texts(scene)[0]


def test_one_given_sentence_makes_the_sentences_the_judge(scene: Scene) -> None:
    cfg = RunnerConfig(max_pick_steps=2, max_pour_steps=2)
    generated = generated_texts(scene)[1]
    grounder = FakeGrounder(
        {PICK_TEXT: GROUNDER.table[PICK_TEXT], generated: belief(generated, kind="bowl")}
    )
    out = run_episode(
        FakePolicy({"pick": 1, "pour": 1}), scene, FakePerception(), pick_text=PICK_TEXT,  # type: ignore[arg-type]
        cfg=cfg, env=FakeEnv(), grounder=grounder,  # type: ignore[arg-type]
    )  # fmt: skip
    assert out.cup == "cup-blue"  # judged against the pick sentence given


def test_a_forced_sentence_that_fits_no_single_object_keeps_the_seeds_target(scene: Scene) -> None:
    texts = {"pick_text": "grab the cup", "pour_text": "grab the green cup"}  # ambiguous, no match
    out = _run(scene, FakePolicy({"pick": 1, "pour": 1}), FakeEnv(), grounding="check",
               force=True, judge="sentence", **texts)  # fmt: skip
    assert out.status == "ok"
    assert (out.cup, out.bowl, out.quantity) == (scene.task.cup, scene.task.bowl, "some")


def test_a_refused_episode_records_that_nothing_moved(scene: Scene) -> None:
    out = _run(scene, FakePolicy({"pick": 1, "pour": 1}), FakeEnv(), grounding="instruction",
               pick_text="grab the green cup", pour_text=POUR_TEXT)  # fmt: skip
    for sub in (out.pick, out.pour):
        assert sub is not None
        assert (sub.steps, sub.timed_out, sub.attended, sub.states, sub.tools) == (
            0,
            False,
            "",
            [],
            [],
        )
        assert (sub.candidate_ids, sub.attention) == ((), {})
    assert out.events == {"grasp": None, "pour_event": None, "push": None}
    assert out.mode == "cl" and out.particles == {} and out.seed == SEED
