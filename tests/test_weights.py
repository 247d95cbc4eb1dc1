"""Checkpoint headers: each written one carries the provenance; a file of one kind (policy,
detector, grounder) given to another's loader says what it is and what loads it; the
shipped files, written before provenance existed, still load."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from langpolicy.errors import CheckpointError
from langpolicy.grounding.parser import load_grounder
from langpolicy.perception.detector import load_detector
from langpolicy.policy.checkpoint import load_policy
from langpolicy.shipped import SHIPPED_DETECTOR, SHIPPED_GROUNDER, SHIPPED_POLICY
from langpolicy.weights import read_meta, save_weights


def test_a_written_header_carries_the_provenance(tmp_path: Path) -> None:
    save_weights(tmp_path / "m.safetensors", torch.nn.Linear(2, 1), {"x": "1"})
    meta = read_meta(tmp_path / "m.safetensors", "thing")
    prov = json.loads(meta["provenance"])
    assert meta["x"] == "1" and prov["threads"] == torch.get_num_threads()
    assert isinstance(prov["torch"], str) and isinstance(prov["cpu"], str)


def test_the_shipped_files_predate_provenance_and_still_load() -> None:
    for path, what in ((SHIPPED_POLICY, "policy"), (SHIPPED_DETECTOR, "detector")):
        assert "provenance" not in read_meta(path, what)
    assert load_policy().config is not None  # no argument: the shipped policy
    load_detector()


@pytest.mark.parametrize(
    ("path", "loader", "kind", "fix"),
    [
        (SHIPPED_DETECTOR, load_policy, "detector", "load_detector"),
        (SHIPPED_GROUNDER, load_policy, "grounder", "load_grounder"),
        (SHIPPED_POLICY, load_detector, "policy", "load_policy"),
        (SHIPPED_DETECTOR, load_grounder, "detector", "load_detector"),
    ],
)
def test_a_file_of_another_kind_says_what_it_is(
    path: Path, loader: object, kind: str, fix: str
) -> None:
    with pytest.raises(CheckpointError, match=rf"is a {kind} file, not a .* file; .*{fix}"):
        loader(path)  # type: ignore[operator]


def test_a_header_of_no_known_kind_is_a_version_error(tmp_path: Path) -> None:
    save_weights(tmp_path / "m.safetensors", torch.nn.Linear(2, 1), {})
    with pytest.raises(CheckpointError, match="model version None"):
        load_policy(tmp_path / "m.safetensors")
