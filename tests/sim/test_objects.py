"""The 23 object classes: counts, ids, lookup, class values, geometry."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest

from langpolicy.constants import BOWL_COLORS, BOWL_SHAPES, BOWL_SIZES, CUP_COLORS
from langpolicy.errors import InvalidInputError
from langpolicy.sim.objects import (
    BOWL_CLASSES,
    BOWL_GEOMETRY,
    COLOR_RGBA,
    CUP_CLASSES,
    CUP_HEIGHT,
    CUP_INNER_RADIUS,
    CUP_WALL,
    OBJECT_CLASSES,
    OBJECT_IDS,
    object_class,
)

ID_RE = re.compile(
    r"^(cup-(red|green|blue)|bowl-(large|small)-(round|square)-(red|green|blue|yellow|pink))$"
)


def test_there_are_23_classes_3_cups_and_20_bowls() -> None:
    assert len(OBJECT_CLASSES) == 23
    assert len(CUP_CLASSES) == 3
    assert len(BOWL_CLASSES) == 20
    assert all(c.kind == "cup" for c in CUP_CLASSES)
    assert all(c.kind == "bowl" for c in BOWL_CLASSES)
    assert set(CUP_CLASSES) | set(BOWL_CLASSES) == set(OBJECT_CLASSES)


def test_ids_are_unique_and_well_formed() -> None:
    assert len(set(OBJECT_IDS)) == 23
    assert tuple(c.id for c in OBJECT_CLASSES) == OBJECT_IDS
    for cid in OBJECT_IDS:
        assert ID_RE.match(cid), cid


def test_ids_spell_out_the_class_features() -> None:
    for c in OBJECT_CLASSES:
        if c.kind == "cup":
            assert c.id == f"cup-{c.color}"
            assert c.size is None and c.shape is None
        else:
            assert c.id == f"bowl-{c.size}-{c.shape}-{c.color}"
        assert c.features() == {"color": c.color, "size": c.size, "shape": c.shape}


def test_every_bowl_feature_combination_exists_exactly_once() -> None:
    combos = [(c.size, c.shape, c.color) for c in BOWL_CLASSES]
    assert sorted(combos) == sorted(itertools.product(BOWL_SIZES, BOWL_SHAPES, BOWL_COLORS))
    assert sorted(c.color for c in CUP_CLASSES) == sorted(CUP_COLORS)


def test_indices_are_positions_in_the_class_tuple() -> None:
    assert [c.index for c in OBJECT_CLASSES] == list(range(23))


@pytest.mark.parametrize("cid", OBJECT_IDS)
def test_object_class_looks_up_every_id(cid: str) -> None:
    assert object_class(cid).id == cid


@pytest.mark.parametrize("bad", ["bowl-huge-round-red", "cup-pink", "Cup-red", "", None, 3])
def test_object_class_rejects_unknown_ids_listing_valid_ones(bad: object) -> None:
    with pytest.raises(ValueError) as info:
        object_class(bad)  # type: ignore[arg-type]
    assert isinstance(info.value, InvalidInputError)
    msg = str(info.value)
    assert repr(bad) in msg
    for cid in OBJECT_IDS:
        assert repr(cid) in msg


def test_class_values_are_distinct_and_span_0_to_1() -> None:
    values = [c.class_value for c in OBJECT_CLASSES]
    assert all(0.0 <= v <= 1.0 for v in values)
    assert len(set(values)) == 23
    assert min(values) == 0.0
    assert max(values) == 1.0
    assert values == sorted(values)


def test_geometry_radius_and_height() -> None:
    for c in CUP_CLASSES:
        assert c.radius == pytest.approx(CUP_INNER_RADIUS + CUP_WALL)
        assert c.height == CUP_HEIGHT
    for c in BOWL_CLASSES:
        half, height = BOWL_GEOMETRY[c.size]  # type: ignore[index]
        expected = half * np.sqrt(2.0) if c.shape == "square" else half
        assert c.radius == pytest.approx(expected)
        assert c.height == height
    # Large bowls are larger than small ones of the same shape.
    large = object_class("bowl-large-round-red")
    small = object_class("bowl-small-round-red")
    assert large.radius > small.radius and large.height > small.height


def test_rgba_is_the_colour_table_entry() -> None:
    for c in OBJECT_CLASSES:
        assert c.rgba == COLOR_RGBA[c.color]
        assert all(0.0 <= v <= 1.0 for v in c.rgba)
    assert len(set(COLOR_RGBA.values())) == len(COLOR_RGBA)
