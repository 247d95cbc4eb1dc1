"""Shared fixtures of the data tests: fake (physics-free) episodes and one real tiny dataset."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from langpolicy.data import generate as gen
from langpolicy.data.generate import GenerateConfig, GenerateResult, generate
from langpolicy.data.manifest import chunk_files
from langpolicy.data.record import FRAME_VIDEO, STREAM_LANGUAGE, encode_png
from langpolicy.data.schema import (
    PARTICLE_FIELDS,
    Candidate,
    EpisodeRecord,
    FailureRecord,
    SceneObject,
    SubtaskSample,
)
from langpolicy.data.shards import read_chunk_info
from langpolicy.data.video import encode_mp4
from langpolicy.lang.describe import describe_pick, describe_pour
from langpolicy.sim.scene import sample_scene
from langpolicy.sim.seeds import split_of, stream

REAL_SEED = 157
"""Seeds 157-159 all succeed with the expert of 2026-12-18 (158 and 159 failed with an earlier
one), so this dataset has no failure records; the accounting of failures is checked either way
(test_real.py), and failed seeds are tested with fake physics (test_generate.py)."""
REAL_EPISODES = 3


def f32(x: float) -> float:
    """`x` as the float32 it is stored as."""
    return float(np.float32(x))


def _fake_subtask(seed: int, sub: int, ids: list[str], classes: list[int]) -> Any:
    rng = np.random.default_rng([seed, 99, sub])
    t = 4 + (seed + sub) % 5
    cands = []
    for i, c in zip(ids, classes, strict=True):
        x0, x1 = sorted(f32(v) for v in rng.uniform(0, 1, 2))
        y0, y1 = sorted(f32(v) for v in rng.uniform(0, 1, 2))
        cands.append(Candidate(i, c, (x0, y0, x1, y1)))
    return cands, t, rng


FAKE_FRAME_SHAPE = (24, 33, 3)
"""Size of the fake recorded frames (odd width, like the real 569)."""


def fake_frames(seed: int, sub: int, t: int) -> np.ndarray:
    """(t, 24, 33, 3) uint8 smooth random frames, distinct per step: blocks of 3x3 pixels."""
    rng = np.random.default_rng([seed, 98, sub])
    small = rng.integers(30, 225, size=(t, 8, 11, 3), dtype=np.uint8)
    return np.repeat(np.repeat(small, 3, axis=1), 3, axis=2)


def fake_episode(seed: int, heldout: bool = False, frames: bool = False) -> EpisodeRecord:
    """A deterministic stand-in for a demonstration: real scene and sentences, fake motion;
    `frames`: fake frames at every step too."""
    scene = sample_scene(seed)
    ids = [o.id for o in scene.objects]
    classes = [o.cls.index for o in scene.objects]
    lang = stream(seed, STREAM_LANGUAGE)
    texts = [
        describe_pick([o.cls for o in scene.objects], scene.task.cup, lang, heldout),
        describe_pour(
            [o.cls for o in scene.objects], scene.task.bowl, scene.task.quantity, lang, heldout
        ),
    ]
    subs = []
    for k, text in enumerate(texts):
        cands, t, rng = _fake_subtask(seed, k, ids, classes)
        image = rng.integers(0, 255, size=(6, 8, 3), dtype=np.uint8)
        subs.append(
            SubtaskSample(
                image_png=encode_png(image),
                candidates=cands,
                sentence=text.text,
                target=text.target,
                features=text.features,
                states=rng.normal(size=(t, 7)).astype(np.float32),
                commands=rng.normal(size=(t, 7)).astype(np.float32),
                phase=np.linspace(0, 1, t, dtype=np.float32),
                success=True,
                quantity=scene.task.quantity if k == 1 else "",
                frames_mp4=encode_mp4(fake_frames(seed, k, t), FRAME_VIDEO) if frames else b"",
            )
        )
    objects = [
        SceneObject(o.id, o.cls.index, tuple(f32(v) for v in o.position), f32(o.yaw), c.bbox)  # type: ignore[arg-type]
        for o, c in zip(scene.objects, subs[0].candidates, strict=True)
    ]
    particles = {k: (seed + j) % 24 for j, k in enumerate(PARTICLE_FIELDS)}
    return EpisodeRecord(
        seed,
        split_of(seed),
        scene.task.cup,
        scene.task.bowl,
        scene.task.quantity,
        objects,
        subs[0],
        subs[1],
        particles,
        f32((seed % 10) / 10),
    )


def fake_builder(
    failing: Iterable[int] = (), raise_at: int | None = None
) -> Callable[..., EpisodeRecord | FailureRecord]:
    """A build_episode stand-in: `failing` seeds fail, `raise_at` crashes the run."""
    bad = set(failing)

    def build(
        seed: int, env: Any, heldout: bool = False, frames: bool = False
    ) -> EpisodeRecord | FailureRecord:
        if seed == raise_at:
            raise RuntimeError(f"simulated crash at seed {seed}")
        if seed in bad:
            return FailureRecord(seed, "pour", "", True, False)
        return fake_episode(seed, heldout, frames)

    return build


@pytest.fixture
def fake_physics(monkeypatch: pytest.MonkeyPatch) -> Callable[..., GenerateResult]:
    """Run `generate` in-process on fake episodes: fake_physics(cfg, failing=..., raise_at=...)."""
    monkeypatch.setattr(gen, "make_env", lambda: None)

    def run(cfg: GenerateConfig, failing: Iterable[int] = (), raise_at: int | None = None) -> Any:
        monkeypatch.setattr(gen, "build_episode", fake_builder(failing, raise_at))
        return generate(cfg)

    return run


def digests(root: Path) -> dict[int, str]:
    """Chunk index -> content checksum of every chunk file in a dataset directory."""
    return {i: read_chunk_info(p, verify=True).digest for i, p in chunk_files(root).items()}


@pytest.fixture(scope="session")
def real_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Seeds from 157 with the real expert: 3 episodes (and any failures), chunks of 2 seeds."""
    root = tmp_path_factory.mktemp("real") / "ds"
    cfg = GenerateConfig(
        root, REAL_EPISODES, seed=REAL_SEED, chunk_size=2, workers=1, progress=False
    )
    result = generate(cfg)
    assert result.complete, result
    return root
