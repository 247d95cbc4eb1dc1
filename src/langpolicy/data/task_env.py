"""PickPourEnv: the benchmark's task as a gymnasium env, with its sentences and its reward.

The scene of a seed is the dataset's and the evaluation's (`sample_scene`), and so are its
two sentences (the language stream of `data.record`). Registered as
``langpolicy/PickPour-v0`` and ``langpolicy/Pick-v0`` (`langpolicy.sim.registration`).

Observation (a Dict):

* ``state`` (7,) float64: 6 joint angles (rad) + gripper command in [0, 1];
* ``subtask`` 0 (pick) or 1 (pour);
* ``instruction`` (Text): the current sub-task's sentence;
* ``image`` (H, W, 3) uint8, the camera, only with ``image=True`` (rendered every step).

The detector's or the oracle's candidates are added by
`langpolicy.evaluate.candidate_observation.CandidateObservation` (sim knows no perception).

Reward, ``reward="sparse"`` (the default): 1 on the step the pick succeeds (the cup held
by both fingers, lifted >= 5 cm, for 1 s in a row), 1 on the step the pour succeeds (>= 10%
of the cup's particles out, more than half of those in the named bowl), else 0; at most 2
per PickPour-v0 episode, 1 per Pick-v0 episode. ``reward="shaped"`` adds a potential-based
term, ``d_prev - d`` with d the distance (m) from the tool point to the current sub-task's
object (the cup, then the bowl): it sums to the distance closed and leaves the best
policies as they were. ``terminated`` on the task's success (or a physics blow-up, with
``info["status"] == "blowup"``); ``truncated`` at `MAX_STEPS` of the task.

Success here is judged at every step, as an RL env needs; ``langpolicy evaluate`` judges a
policy's sub-task once it says it is done (a time-out fails), so its figures are the
benchmark's, not these rewards.
"""

from __future__ import annotations

import string
from typing import Any, Final

import gymnasium as gym
import numpy as np

from langpolicy.constants import IMAGE_HEIGHT, IMAGE_WIDTH, VALIDATION_SEED_START
from langpolicy.data.record import STREAM_LANGUAGE
from langpolicy.errors import InvalidInputError, unknown
from langpolicy.lang.describe import describe_pick, describe_pour
from langpolicy.sim.env import ACTION_HIGH, ACTION_LOW, EnvConfig, TabletopEnv
from langpolicy.sim.registration import MAX_STEPS
from langpolicy.sim.scene import Scene, sample_scene
from langpolicy.sim.seeds import stream, validate_seed

TASKS: Final[tuple[str, ...]] = tuple(MAX_STEPS)
REWARDS: Final[tuple[str, ...]] = ("sparse", "shaped")
RENDER_MODES: Final[tuple[str | None, ...]] = (None, "rgb_array")
INSTRUCTION_CHARSET: Final[str] = string.ascii_letters + string.digits + string.punctuation + " "
"""Printable ASCII: every generated sentence (lower-case words and spaces) and a user's
own, with capitals and punctuation."""
MAX_INSTRUCTION_CHARS: Final[int] = 256
"""Longer than any generated sentence (at most 15 words)."""


class PickPourEnv(gym.Env[dict[str, Any], np.ndarray]):
    """The pick-then-pour task of a seed's scene, in the user's or the generator's words.

    Action: (7,) joint targets (rad) + gripper command in [0, 1] (> 0.5 closes), 20 Hz.
    ``reset(seed=S)`` builds the scene of seed S, exactly; without a seed one is drawn from
    the training seeds by the env's generator. Options: ``pick_text`` and ``pour_text``
    replace the generated sentences.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012 (gymnasium API)

    def __init__(
        self,
        task: str = "pickpour",
        *,
        render_mode: str | None = None,
        image: bool = False,
        reward: str = "sparse",
        lighting: str | None = None,
        heldout_words: bool = False,
    ) -> None:
        if task not in TASKS:
            raise unknown("task", task, TASKS)
        if reward not in REWARDS:
            raise unknown("reward", reward, REWARDS)
        if render_mode not in RENDER_MODES:
            raise unknown("render_mode", render_mode, RENDER_MODES)
        self.task, self.reward_kind, self.image = task, reward, image
        self.render_mode = render_mode
        self.heldout_words = heldout_words
        self.max_steps = MAX_STEPS[task]
        self.sim = TabletopEnv(EnvConfig(lighting=lighting, max_steps=self.max_steps), None)
        spaces: dict[str, gym.Space[Any]] = {
            "state": gym.spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float64),
            "subtask": gym.spaces.Discrete(2),
            "instruction": gym.spaces.Text(
                MAX_INSTRUCTION_CHARS, min_length=1, charset=INSTRUCTION_CHARSET
            ),
        }
        if image:
            shape = (IMAGE_HEIGHT, IMAGE_WIDTH, 3)
            spaces["image"] = gym.spaces.Box(0, 255, shape, dtype=np.uint8)
        self._spaces = spaces
        self.observation_space = gym.spaces.Dict(spaces)
        self.action_space = gym.spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float64)
        self.texts: dict[str, str] = {}
        self.subtask = 0
        self._distance = 0.0

    @property
    def scene(self) -> Scene:
        """The current scene (after reset)."""
        return self.sim._require_world().scene

    @property
    def target_id(self) -> str:
        """The object of the current sub-task: the cup, then the bowl."""
        task = self.scene.task
        return task.cup if self.subtask == 0 else task.bowl

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        super().reset(seed=seed)
        options = dict(options or {})
        scene_seed = (
            validate_seed(seed)
            if seed is not None
            else int(self.np_random.integers(0, VALIDATION_SEED_START))
        )
        scene = sample_scene(scene_seed)
        classes = [o.cls for o in scene.objects]
        rng = stream(scene_seed, STREAM_LANGUAGE)
        task = scene.task
        self.texts = {
            "pick": describe_pick(classes, task.cup, rng, self.heldout_words).text,
            "pour": describe_pour(classes, task.bowl, task.quantity, rng, self.heldout_words).text,
        }
        for key in ("pick", "pour"):
            given = options.pop(f"{key}_text", None)
            if given is not None:
                self.texts[key] = self._checked_text(given, f"{key}_text")
        if options:
            raise unknown("reset option", sorted(options)[0], ("pick_text", "pour_text"))
        _, info = self.sim.reset(options={"scene": scene})
        self.subtask = 0
        self._distance = self._tool_distance()
        return self._observation(), self._info(info)

    def step(self, action: np.ndarray) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        _, _, blown, truncated, info = self.sim.step(action)
        reward, terminated = 0.0, blown
        if not blown:
            if self.subtask == 0 and info["pick_success"]:
                reward += 1.0
                terminated = self.task == "pick"
                self.subtask = 1 if not terminated else 0
                self._distance = self._tool_distance() if not terminated else self._distance
            elif self.subtask == 1 and info["pour_success"]:
                reward += 1.0
                terminated = True
            if self.reward_kind == "shaped":
                d = self._tool_distance()
                reward += self._distance - d
                self._distance = d
        return (
            self._observation(),
            reward,
            terminated,
            truncated and not terminated,
            self._info(info),
        )

    def render(self) -> np.ndarray | None:
        """The camera image in "rgb_array" mode; None without a render mode."""
        if self.render_mode is None:
            return None
        return self.sim.render()

    def close(self) -> None:
        self.sim.close()

    def _checked_text(self, text: object, what: str) -> str:
        space = self._spaces["instruction"]
        if not isinstance(text, str) or not space.contains(text):
            bad = sorted(set(str(text)) - set(INSTRUCTION_CHARSET))
            raise InvalidInputError(
                f"{what} must be 1 to {MAX_INSTRUCTION_CHARS} printable ASCII characters, got "
                f"{text!r}" + (f" (not allowed: {''.join(bad)!r})" if bad else "")
            )
        return text

    def _tool_distance(self) -> float:
        world = self.sim._require_world()
        return float(np.linalg.norm(world.tool_position - world.object_position(self.target_id)))

    def _observation(self) -> dict[str, Any]:
        world = self.sim._require_world()
        obs: dict[str, Any] = {
            "state": world.state.astype(np.float64),
            "subtask": self.subtask,
            "instruction": self.texts["pick" if self.subtask == 0 else "pour"],
        }
        if self.image:
            obs["image"] = self.sim.render()
        return obs

    def _info(self, sim_info: dict[str, Any]) -> dict[str, Any]:
        task = self.scene.task
        return {
            **sim_info,
            "seed": self.scene.seed,
            "task": {"cup": task.cup, "bowl": task.bowl, "quantity": task.quantity},
            "target": self.target_id,
            "texts": dict(self.texts),
        }
