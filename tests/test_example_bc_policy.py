"""examples/bc_policy.py: it trains (its loss falls) on a dataset's LeRobot export, which
it reads back as the source dataset holds it (frames, sentence, candidates and target
slot of each sub-task, the candidates in another slot order); its weights load into a
protocol policy; and `evaluate --policy examples.bc_policy:make_policy` writes a
metrics.json with every key of the shipped policy's run of the same size."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from data.conftest import fake_physics  # noqa: F401 (a fixture)
from langpolicy.cli import main
from langpolicy.data.dataset import DatasetConfig, DemonstrationDataset
from langpolicy.data.export.lerobot import export_lerobot
from langpolicy.data.generate import GenerateConfig

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def bc(monkeypatch: pytest.MonkeyPatch) -> Any:
    monkeypatch.syspath_prepend(str(REPO))
    import examples.bc_policy as module

    return module


def _key_paths(d: Any, prefix: str = "") -> set[str]:
    if not isinstance(d, dict):
        return set()
    out = set()
    for k, v in d.items():
        out |= {prefix + k} | _key_paths(v, prefix + k + ".")
    return out


@pytest.fixture
def exported(
    tmp_path: Path,
    fake_physics: Callable[..., Any],  # noqa: F811 (the fixture imported above)
) -> tuple[Path, Path]:
    """4 fake episodes (all train) and their LeRobot export."""
    ds, export = tmp_path / "ds", tmp_path / "lerobot"
    fake_physics(GenerateConfig(ds, 4, seed=0, chunk_size=2, workers=1, progress=False))
    export_lerobot(ds, export, progress=False)
    return ds, export


def test_it_trains_and_its_weights_act_through_the_protocol(
    bc: Any, tmp_path: Path, exported: tuple[Path, Path]
) -> None:
    _, export = exported
    first = bc.train(export, tmp_path / "w0.safetensors", steps=1, batch=64)
    summary = bc.train(export, tmp_path / "w.safetensors", steps=150, batch=64)
    assert summary["sub_tasks"] == 8 and summary["frames"] > 0
    assert summary["final_loss"] < first["final_loss"]  # it learns the demonstrations
    policy = bc.make_policy(str(tmp_path / "w.safetensors"))
    obs = {
        "state": np.zeros(7),
        "subtask": 0,
        "candidates": np.array(
            [[0.0, 0.1, 0.1, 0.2, 0.2], [0.5, 0.5, 0.5, 0.6, 0.6], *[[0.0] * 5] * 4]
        ),
        "candidate_mask": np.array([True, True, False, False, False, False]),
        "candidate_ids": ("cup-red", "bowl-small-round-red", "", "", "", ""),
    }
    policy.reset("pick up the red cup", obs)
    assert set(policy.attention) == {"cup-red", "bowl-small-round-red"}
    assert sum(policy.attention.values()) == pytest.approx(1.0, abs=1e-6)
    action = policy.act(obs)
    assert action.target.shape == (7,) and 0.0 <= action.target[6] <= 1.0
    with pytest.raises(FileNotFoundError, match=r"python -m examples\.bc_policy train"):
        bc.make_policy(str(tmp_path / "none.safetensors"))


def test_the_export_is_read_back_as_the_dataset_holds_it(
    bc: Any, exported: tuple[Path, Path]
) -> None:
    ds, export = exported
    data = bc.load_samples(export, seed=1)
    native = DemonstrationDataset(ds, DatasetConfig(split="train", shuffle_candidates=False))
    source = [native[i] for i in range(len(native))]
    native.close()
    source.sort(key=lambda d: (d["seed"], d["subtask"] != "pick"))  # the export's order
    assert len(data["items"]) == len(source) == 8
    for i, (item, src) in enumerate(zip(data["items"], source, strict=True)):
        rows = data["item"] == i
        np.testing.assert_array_equal(data["state"][rows], src["states"].numpy())
        np.testing.assert_array_equal(data["target"][rows], src["commands"].numpy())
        np.testing.assert_array_equal(data["phase"][rows], src["phase"].numpy())
        assert item["sentence"] == src["sentence"]
        assert item["sub"] == (src["subtask"] == "pour")
        f, mask = src["F"].numpy(), src["candidate_mask"].numpy()
        # the same candidates, each slot's row kept whole, in some order
        assert sorted(map(tuple, item["F"][item["mask"]])) == sorted(map(tuple, f[mask]))
        np.testing.assert_array_equal(item["F"][item["label"]], f[src["attention_label"]])
    with pytest.raises(ValueError, match="no 'test' episode"):
        bc.load_samples(export, split="test")
    with pytest.raises(FileNotFoundError, match="dataset export"):
        bc.load_samples(ds)  # the native dataset is no export


def test_evaluate_with_the_example_gives_every_key_of_the_shipped_policys_metrics(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(REPO)  # `--policy examples...` is imported from the current directory
    common = ["--workers", "1", "--episodes", "1", "--seed", "1000000", "--grounding", "off"]
    common += ["--perception", "oracle"]
    metrics = {}
    for name, policy in (("ours", []), ("bc", ["--policy", "examples.bc_policy:make_policy"])):
        out = tmp_path / name
        assert main(["evaluate", *policy, *common, "--out", str(out)]) == 0
        metrics[name] = json.loads((out / "metrics.json").read_text())
    assert _key_paths(metrics["bc"]) == _key_paths(metrics["ours"])
    assert metrics["bc"]["config"]["policy"] == "examples.bc_policy:make_policy"
    assert metrics["ours"]["config"]["policy"] is None
    assert str(REPO) not in sys.path[:1]  # the loader put the directory back as it was
