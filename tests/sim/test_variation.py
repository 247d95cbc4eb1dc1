"""Variations: disjoint train / held-out lighting, applying lights and colours, the push."""

from __future__ import annotations

import numpy as np
import pytest

from langpolicy.sim.scene import sample_scene
from langpolicy.sim.variation import (
    DEFAULT_ILLUMINATION,
    LIGHTING_RANGES,
    Illumination,
    Push,
    apply_appearance,
    sample_illumination,
)
from langpolicy.sim.world import World

N = 400


def _draws(lighting: str, seed: int = 0) -> list[Illumination]:
    rng = np.random.default_rng(seed)
    return [sample_illumination(rng, lighting) for _ in range(N)]


def _elevation_deg(light: Illumination) -> float:
    return float(np.rad2deg(np.arcsin(-light.direction[2])))


def _tint(light: Illumination) -> float:
    return float(1.0 - min(light.color))


def test_train_and_heldout_intensities_do_not_overlap() -> None:
    train = [x.intensity for x in _draws("train")]
    held = np.array([x.intensity for x in _draws("heldout")])
    lo, hi = min(train), max(train)
    assert not np.any((held >= lo) & (held <= hi))
    # Held-out lighting is both darker and brighter than training lighting.
    assert (held < lo).any() and (held > hi).any()


def test_train_and_heldout_elevations_do_not_overlap() -> None:
    train = [_elevation_deg(x) for x in _draws("train")]
    held = [_elevation_deg(x) for x in _draws("heldout")]
    assert max(held) < min(train)
    assert min(train) >= 60.0 and max(train) <= 90.0
    assert min(held) >= 20.0 and max(held) <= 45.0


def test_train_and_heldout_tints_do_not_overlap() -> None:
    train = [_tint(x) for x in _draws("train")]
    held = [_tint(x) for x in _draws("heldout")]
    assert max(train) < min(held)


@pytest.mark.parametrize("lighting", LIGHTING_RANGES)
def test_sampled_lights_are_valid(lighting: str) -> None:
    for light in _draws(lighting)[:50]:
        d = np.array(light.direction)
        assert np.linalg.norm(d) == pytest.approx(1.0)
        assert d[2] < 0.0  # pointing down at the table
        assert all(0.0 <= c <= 1.0 for c in light.color)
        assert 0.0 < light.ambient < 0.5


def test_sampling_is_reproducible_with_a_fixed_rng() -> None:
    assert _draws("heldout", seed=3)[:10] == _draws("heldout", seed=3)[:10]
    assert _draws("heldout", seed=3)[:10] != _draws("heldout", seed=4)[:10]


@pytest.mark.parametrize("bad", ["test", "Train", "", None])
def test_unknown_lighting_range_raises_value_error(bad: object) -> None:
    with pytest.raises(ValueError, match="lighting range") as info:
        sample_illumination(np.random.default_rng(0), bad)  # type: ignore[arg-type]
    assert "'train'" in str(info.value) and "'heldout'" in str(info.value)


def test_illumination_apply_sets_the_key_light_and_ambient() -> None:
    model = World(sample_scene(0)).model
    key = model.light("key").id
    fill = model.light("fill").id
    before_fill = model.light_diffuse[fill].copy()
    before_key = model.light_diffuse[key].copy()
    light = _draws("heldout")[0]
    light.apply(model)
    np.testing.assert_allclose(model.light_diffuse[key], light.intensity * np.array(light.color))
    assert not np.allclose(model.light_diffuse[key], before_key)
    np.testing.assert_allclose(model.light_dir[key], light.direction)
    np.testing.assert_allclose(model.vis.headlight.ambient, [light.ambient] * 3)
    np.testing.assert_array_equal(model.light_diffuse[fill], before_fill)  # fill untouched


def test_default_illumination_matches_the_scene_file() -> None:
    model = World(sample_scene(0)).model
    key = model.light("key").id
    before = (
        model.light_diffuse[key].copy(),
        model.light_dir[key].copy(),
        model.vis.headlight.ambient.copy(),
    )
    DEFAULT_ILLUMINATION.apply(model)
    np.testing.assert_allclose(model.light_diffuse[key], before[0], atol=1e-6)
    np.testing.assert_allclose(model.light_dir[key], before[1], atol=1e-6)
    np.testing.assert_allclose(model.vis.headlight.ambient, before[2], atol=1e-6)


def test_apply_appearance_perturbs_colours_within_scale_and_reproducibly() -> None:
    def perturbed(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        model = World(sample_scene(0)).model
        geom, mat = model.geom_rgba.copy(), model.mat_rgba.copy()
        apply_appearance(model, np.random.default_rng(seed), scale=0.06)
        return geom, mat, model.geom_rgba.copy(), model.mat_rgba.copy()

    geom0, mat0, geom1, mat1 = perturbed(1)
    assert not np.allclose(geom0, geom1)
    assert not np.allclose(mat0, mat1)  # the table material too
    assert np.abs(geom1 - geom0).max() <= 0.06 + 1e-6
    assert geom1.min() >= 0.0 and geom1.max() <= 1.0
    np.testing.assert_array_equal(geom1[:, 3], geom0[:, 3])  # alpha untouched
    np.testing.assert_array_equal(perturbed(1)[2], geom1)
    assert not np.array_equal(perturbed(2)[2], geom1)


@pytest.mark.parametrize("force", [5.0, 20.0, 75.0])
def test_push_wrench_is_horizontal_with_norm_equal_to_force(force: float) -> None:
    rng = np.random.default_rng(0)
    angles = []
    for _ in range(50):
        w = Push(force=force).wrench(rng)
        assert w.shape == (6,)
        assert w[2] == 0.0
        np.testing.assert_array_equal(w[3:], 0.0)  # no torque
        assert np.linalg.norm(w[:2]) == pytest.approx(force)
        angles.append(np.arctan2(w[1], w[0]))
    assert np.ptp(angles) > np.pi  # directions spread around the circle


def test_push_defaults() -> None:
    p = Push()
    assert (p.force, p.duration, p.body) == (20.0, 0.2, "wrist_3_link")
