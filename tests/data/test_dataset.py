"""The torch Dataset: documented batch shapes, attention labels, splits, workers, bad chunks."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from langpolicy.data.candidates import candidate_slots, slots_from_ground_truth
from langpolicy.data.dataset import DatasetConfig, DemonstrationDataset, collate
from langpolicy.data.generate import GenerateConfig
from langpolicy.data.manifest import chunk_files
from langpolicy.data.schema import CorruptChunkError, DatasetError
from langpolicy.errors import InvalidInputError
from langpolicy.sim.objects import object_class

from .conftest import REAL_EPISODES

Run = Callable[..., Any]


@pytest.fixture
def mixed_splits(tmp_path: Path, fake_physics: Run) -> Path:
    """Fake episodes of seeds 899_997 .. 900_002: three training, three validation."""
    root = tmp_path / "mixed"
    cfg = GenerateConfig(root, 6, seed=899_997, chunk_size=4, progress=False)
    assert fake_physics(cfg).complete
    return root


def test_real_batches_have_the_documented_shapes(real_dataset: Path) -> None:
    ds = DemonstrationDataset(real_dataset, DatasetConfig(images=True))
    assert len(ds) == 2 * REAL_EPISODES
    batch = collate([ds[i] for i in range(len(ds))])
    b, t = len(ds), int(batch["lengths"].max())
    assert batch["states"].shape == (b, t, 7) and batch["states"].dtype == torch.float32
    assert batch["commands"].shape == (b, t, 7)
    assert batch["phase"].shape == (b, t)
    assert batch["mask"].shape == (b, t) and batch["mask"].dtype == torch.bool
    assert batch["F"].shape == (b, 6, 5) and batch["F"].dtype == torch.float32
    assert batch["candidate_mask"].shape == (b, 6) and batch["candidate_mask"].dtype == torch.bool
    assert batch["attention_label"].shape == (b,)
    assert batch["image"].shape == (b, 3, 320, 569) and batch["image"].dtype == torch.uint8
    assert batch["mask"].sum(1).tolist() == batch["lengths"].tolist()
    for i in range(b):
        n = int(batch["lengths"][i])
        assert not batch["states"][i, n:].any()  # zero padding past the end
        assert float(batch["phase"][i, n - 1]) == pytest.approx(1.0)
    seeds = batch["seed"].tolist()
    assert seeds[::2] == seeds[1::2] == sorted(set(seeds)) and len(set(seeds)) == REAL_EPISODES
    assert batch["subtask"] == ["pick", "pour"] * REAL_EPISODES
    assert all(q == "" for q in batch["quantity"][::2])
    assert all(q in ("some", "all") for q in batch["quantity"][1::2])
    assert all(isinstance(s, str) and s for s in batch["sentence"])
    assert batch["tokens"][0] == batch["sentence"][0].split()


def test_the_attention_label_points_at_the_target(real_dataset: Path) -> None:
    ds = DemonstrationDataset(real_dataset)
    for i in range(len(ds)):
        item = ds[i]
        label, target = item["attention_label"], item["target"]
        assert 0 <= label < 6 and item["candidate_ids"][label] == target
        assert bool(item["candidate_mask"][label])
        cls = object_class(target)
        assert float(item["F"][label, 0]) == pytest.approx(cls.class_value)
        kind = "cup" if item["subtask"] == "pick" else "bowl"
        assert cls.kind == kind
        n = int(item["candidate_mask"].sum())
        assert item["candidate_mask"][:n].all() and not item["candidate_mask"][n:].any()
        boxes = item["F"][:n, 1:]
        assert ((boxes >= 0) & (boxes <= 1)).all() and (boxes[:, 2:] > boxes[:, :2]).all()


def test_candidate_order_is_seeded_and_hides_the_target() -> None:
    ids = ["cup-red", "bowl-large-round-red", "bowl-small-round-red", "cup-blue"]
    classes = [object_class(i).index for i in ids]
    boxes = [[0.1 * k, 0.1, 0.1 * k + 0.05, 0.2] for k in range(4)]
    labels = {
        candidate_slots(ids, classes, boxes, "cup-red", np.random.default_rng(s)).label
        for s in range(40)
    }
    assert labels == {0, 1, 2, 3}
    a = candidate_slots(ids, classes, boxes, "cup-blue", np.random.default_rng(3))
    b = candidate_slots(ids, classes, boxes, "cup-blue", np.random.default_rng(3))
    assert np.array_equal(a.features, b.features) and a.label == b.label
    kept = candidate_slots(ids, classes, boxes, "cup-blue", None)
    assert kept.label == 3 and kept.ids[:4] == tuple(ids)
    gt: list[dict[str, Any]] = [
        {"id": "cup-red", "bbox": [0, 0, 0.1, 0.1]},
        {"id": "cup-blue", "bbox": None},
    ]
    unseen = slots_from_ground_truth(gt, "cup-blue", None)
    assert unseen.label == -1 and unseen.mask.tolist() == [True] + [False] * 5
    with pytest.raises(InvalidInputError, match="at most 6 candidates"):
        candidate_slots(["cup-red"] * 7, [0] * 7, [[0, 0, 1, 1]] * 7, "cup-red", None)


def test_split_filter_and_subtasks(mixed_splits: Path) -> None:
    train = DemonstrationDataset(mixed_splits, DatasetConfig(split="train"))
    val = DemonstrationDataset(mixed_splits, DatasetConfig(split="validation"))
    assert {int(s) for s in train.index[:, 3]} == {899_997, 899_998, 899_999}
    assert {int(s) for s in val.index[:, 3]} == {900_000, 900_001, 900_002}
    assert all(val[i]["split"] == "validation" for i in range(len(val)))
    assert len(DemonstrationDataset(mixed_splits, DatasetConfig(split="test"))) == 0
    pours = DemonstrationDataset(mixed_splits, DatasetConfig(subtasks=("pour",)))
    assert len(pours) == 6 and {pours[i]["subtask"] for i in range(6)} == {"pour"}
    with pytest.raises(InvalidInputError, match="unknown split 'dev'"):
        DatasetConfig(split="dev")
    with pytest.raises(InvalidInputError, match="subtasks must be"):
        DatasetConfig(subtasks=("place",))


def test_dataloader_workers_open_their_own_files(mixed_splits: Path) -> None:
    ds = DemonstrationDataset(mixed_splits, DatasetConfig(cache_chunks=1))
    ds[0]  # the parent has open handles; workers must not reuse them
    loader = DataLoader(ds, batch_size=4, num_workers=2, collate_fn=collate)
    seeds = torch.cat([b["seed"] for b in loader]).tolist()
    assert sorted(seeds) == sorted(int(s) for s in ds.index[:, 3])
    ds.close()


def test_a_corrupted_chunk_is_named_by_the_reader(mixed_splits: Path, tmp_path: Path) -> None:
    root = tmp_path / "copy"
    shutil.copytree(mixed_splits, root)
    path = chunk_files(root)[1]
    path.write_bytes(path.read_bytes()[:-500])
    with pytest.raises(CorruptChunkError, match=r"chunk-000001\.h5"):
        DemonstrationDataset(root)


def test_an_incomplete_dataset_is_refused(tmp_path: Path, fake_physics: Run) -> None:
    root = tmp_path / "part"
    with pytest.raises(RuntimeError):
        fake_physics(GenerateConfig(root, 4, chunk_size=2, progress=False), raise_at=3)
    with pytest.raises(DatasetError, match=r"not complete.*chunk 1"):
        DemonstrationDataset(root)


def test_dataset_sentences_are_the_training_splits_distinct_sentences(mixed_splits: Path) -> None:
    from langpolicy.data.dataset import dataset_sentences

    train = DemonstrationDataset(mixed_splits, DatasetConfig(split="train"))
    want = list(dict.fromkeys(train[i]["sentence"] for i in range(len(train))))
    assert dataset_sentences([mixed_splits]) == want  # validation episodes left out
    assert len(want) == len(set(want)) > 0
