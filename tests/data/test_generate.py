"""Generation: which seeds, resume after a crash or ENOSPC, shards and merge, bad directories."""

from __future__ import annotations

import errno
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from langpolicy.data import shards
from langpolicy.data.columns import read_records
from langpolicy.data.generate import GenerateConfig, ShardSpec, parse_shard
from langpolicy.data.manifest import chunk_files, load_manifest, running_alone
from langpolicy.data.merge import merge
from langpolicy.data.schema import DatasetError, DatasetWriteError
from langpolicy.errors import InvalidInputError

from .conftest import digests

Run = Callable[..., Any]
FAILING = (2, 3, 7)
"""With these failing, the first 5 kept seeds >= 0 are 0, 1, 4, 5, 6."""


def _cfg(root: Path, **kw: Any) -> GenerateConfig:
    base: dict[str, Any] = {"episodes": 5, "seed": 0, "chunk_size": 3, "progress": False}
    base.update(kw)
    return GenerateConfig(root, **base)


@pytest.fixture
def reference(tmp_path: Path, fake_physics: Run) -> Path:
    root = tmp_path / "ref"
    result = fake_physics(_cfg(root), failing=FAILING)
    assert result.complete and result.episodes == 5 and result.failures == 2
    return root


def test_the_dataset_is_the_first_n_kept_seeds(reference: Path) -> None:
    m = load_manifest(reference)
    assert m["status"] == "complete" and m["last_seed"] == 6 and m["failures"] == 2
    infos = {i: shards.read_chunk_info(p) for i, p in chunk_files(reference).items()}
    assert [infos[i].seeds for i in sorted(infos)] == [(0, 1), (4, 5), (6,)]
    assert [infos[i].failure_seeds for i in sorted(infos)] == [(2,), (3,), ()]
    assert infos[2].seed_end == 7  # the last chunk stops at the last seed needed
    assert [u["episodes_used"] for u in m["used"]] == [2, 2, 1]
    assert m["shards"]["0/1"]["status"] == "done"
    assert m["args"] == {"seed": 0, "episodes": 5, "chunk_size": 3, "heldout_words": False}


@pytest.mark.parametrize("crash_seed", [1, 3, 5, 6])
def test_resume_after_a_crash_gives_the_same_dataset(
    crash_seed: int, tmp_path: Path, fake_physics: Run, reference: Path
) -> None:
    root = tmp_path / "crashed"
    with pytest.raises(RuntimeError, match="simulated crash"):
        fake_physics(_cfg(root), failing=FAILING, raise_at=crash_seed)
    m = load_manifest(root)
    assert m["status"] == "incomplete" and m["shards"]["0/1"]["status"] == "interrupted"
    before = digests(root)
    assert all(digests(reference)[i] == d for i, d in before.items())
    result = fake_physics(_cfg(root), failing=FAILING)
    assert result.complete and result.episodes == 5
    assert digests(root) == digests(reference)
    assert set(result.chunks_written) == set(digests(reference)) - set(before)
    again = fake_physics(_cfg(root), failing=FAILING)  # a complete dataset: nothing to do
    assert again.attempted == 0 and again.chunks_written == ()


def test_disk_full_stops_the_run_and_a_rerun_completes_it(
    tmp_path: Path, fake_physics: Run, reference: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    root = tmp_path / "full"
    real_fill = shards._fill
    calls = {"n": 0}

    def fill_until_full(path: Path, *args: Any) -> None:
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_fill(path, *args)

    monkeypatch.setattr(shards, "_fill", fill_until_full)
    with pytest.raises(DatasetWriteError, match=r"chunk-000001\.h5"):
        fake_physics(_cfg(root), failing=FAILING)
    assert sorted(chunk_files(root)) == [0]
    assert not [p for p in (root / "chunks").iterdir() if ".tmp-" in p.name]
    monkeypatch.setattr(shards, "_fill", real_fill)
    assert fake_physics(_cfg(root), failing=FAILING).complete
    assert digests(root) == digests(reference)


def test_a_corrupted_chunk_is_detected_and_redone(
    tmp_path: Path, fake_physics: Run, reference: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = tmp_path / "corrupt"
    fake_physics(_cfg(root), failing=FAILING)
    path = chunk_files(root)[1]
    path.write_bytes(path.read_bytes()[:1000])
    (root / "chunks" / ".chunk-000002.h5.tmp-1-dead").write_bytes(b"left by kill -9")
    result = fake_physics(_cfg(root), failing=FAILING)
    assert "chunk-000001.h5" in capsys.readouterr().err
    assert result.chunks_redone == (1,) and result.attempted == 3
    assert digests(root) == digests(reference)
    assert not [p for p in (root / "chunks").iterdir() if ".tmp-" in p.name]


def test_shards_made_apart_and_merged_give_the_same_dataset(
    tmp_path: Path, fake_physics: Run, reference: Path
) -> None:
    parts = []
    for i in range(2):
        part = tmp_path / f"shard{i}"
        result = fake_physics(_cfg(part, shard=ShardSpec(i, 2)), failing=FAILING)
        assert not result.complete
        parts.append(part)
    assert sorted(chunk_files(parts[0])) == [0] and sorted(chunk_files(parts[1])) == [1]
    merged = tmp_path / "merged"
    asm = merge(parts, merged)
    assert not asm.complete and "chunk 2" in asm.reason
    result = fake_physics(_cfg(merged), failing=FAILING)  # finishes the tail
    assert result.complete and result.chunks_written == (2,)
    assert digests(merged) == digests(reference)


def test_a_partial_chunk_of_a_shard_is_extended(tmp_path: Path, fake_physics: Run) -> None:
    ref = tmp_path / "ref"
    fake_physics(_cfg(ref), failing=(2,))  # kept: 0, 1, 3, 4, 5
    shared = tmp_path / "shared"
    fake_physics(_cfg(shared, shard=ShardSpec(1, 2)), failing=(2,))
    assert shards.read_chunk_info(chunk_files(shared)[1]).seed_end == 5  # assumed 0..2 kept
    fake_physics(_cfg(shared, shard=ShardSpec(0, 2)), failing=(2,))
    m = load_manifest(shared)
    assert m["status"] == "incomplete" and "extended" in m["reason"]
    assert fake_physics(_cfg(shared), failing=(2,)).complete
    assert digests(shared) == digests(ref)


def test_other_arguments_or_version_are_refused_and_nothing_changes(
    reference: Path, fake_physics: Run
) -> None:
    before = digests(reference)
    manifest = (reference / "manifest.json").read_text()
    with pytest.raises(DatasetError, match=r"episodes: 5 there, 6 asked; chunk_size: 3 there, 4"):
        fake_physics(_cfg(reference, episodes=6, chunk_size=4))
    with pytest.raises(DatasetError, match="heldout_words: False there, True asked"):
        fake_physics(_cfg(reference, heldout_words=True))
    data = json.loads(manifest)
    data["dataset_version"] = 0
    (reference / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(DatasetError, match="dataset version 0"):
        fake_physics(_cfg(reference))
    assert digests(reference) == before


def test_other_physics_or_none_recorded_are_refused_and_nothing_changes(
    reference: Path, fake_physics: Run, tmp_path: Path
) -> None:
    """A dataset never mixes chunks of two simulations: resuming or merging one made with
    other physics (or by a langpolicy that recorded none) is refused, naming the setting."""
    from dataclasses import asdict

    from langpolicy.sim.mjcf import PhysicsConfig

    data = load_manifest(reference)
    assert data["physics"] == asdict(PhysicsConfig())
    before = digests(reference)
    data["physics"]["particle_joint"] = "free"
    (reference / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(DatasetError, match="particle_joint: 'free' there, 'slide' here"):
        fake_physics(_cfg(reference))
    with pytest.raises(DatasetError, match="particle_joint: 'free' there"):
        merge([reference], tmp_path / "merged")
    del data["physics"]
    (reference / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(DatasetError, match="records no physics"):
        fake_physics(_cfg(reference))
    data["physics"] = asdict(PhysicsConfig())  # the same physics again: it resumes
    (reference / "manifest.json").write_text(json.dumps(data))
    assert fake_physics(_cfg(reference), failing=FAILING).complete
    assert digests(reference) == before


def test_a_directory_that_is_not_a_dataset_is_refused(tmp_path: Path, fake_physics: Run) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(DatasetError, match=r"not empty and holds no manifest\.json"):
        fake_physics(_cfg(tmp_path))
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_a_second_process_on_the_same_shard_is_refused(tmp_path: Path, fake_physics: Run) -> None:
    fake_physics(_cfg(tmp_path / "d", episodes=1))
    with running_alone(tmp_path / "d", "shard-0-of-1"):  # as if another run held it
        with pytest.raises(DatasetError, match="another process is already generating"):
            fake_physics(_cfg(tmp_path / "d", episodes=1))
        fake_physics(_cfg(tmp_path / "d", episodes=1, shard=ShardSpec(1, 2)))  # others may


def test_test_seeds_are_refused_unless_allowed(tmp_path: Path, fake_physics: Run) -> None:
    with pytest.raises(DatasetError, match=r"seed 1000000 is a test seed.*--allow-test-seeds"):
        _cfg(tmp_path / "a", seed=999_999, episodes=2)
    with pytest.raises(DatasetError, match=r"test \[1000000, 4294967296\)"):
        _cfg(tmp_path / "a", seed=2_000_000)
    # failures that push the seed sequence into the test range stop the run there
    with pytest.raises(DatasetError, match="seed 1000000 is a test seed"):
        fake_physics(_cfg(tmp_path / "b", seed=999_998, episodes=2), failing=(999_999,))
    ok = fake_physics(_cfg(tmp_path / "c", seed=999_999, episodes=2, allow_test_seeds=True))
    assert ok.complete


@pytest.mark.parametrize("text", ["2/2", "a/b", "1", "-1/2", "0/0", "1/2/3", ""])
def test_bad_shards_are_refused(text: str) -> None:
    with pytest.raises(InvalidInputError, match="shard"):
        parse_shard(text)


def test_shard_parsing_and_config_validation() -> None:
    assert parse_shard(" 3/8 ") == ShardSpec(3, 8)
    assert str(ShardSpec(3, 8)) == "3/8" and ShardSpec(3, 8).owns(11)
    with pytest.raises(InvalidInputError, match="workers must be an integer >= 1, got 0"):
        GenerateConfig(Path("x"), 1, workers=0)
    with pytest.raises(InvalidInputError, match="chunk_size must be an integer >= 1, got 0"):
        GenerateConfig(Path("x"), 1, chunk_size=0)
    with pytest.raises(InvalidInputError, match="episodes must be an integer >= 1"):
        GenerateConfig(Path("x"), 0)


def test_the_manifest_records_its_provenance_and_one_without_still_resumes(
    reference: Path, fake_physics: Run
) -> None:
    from langpolicy.provenance import PACKAGES

    m = load_manifest(reference)
    prov = m["provenance"]
    assert prov["langpolicy"] == "0.1.0" and all(isinstance(prov[p], str) for p in PACKAGES)
    # a manifest written before provenance existed: the dataset still resumes and completes
    del m["provenance"]
    (reference / "manifest.json").write_text(json.dumps(m))
    before = digests(reference)
    result = fake_physics(_cfg(reference), failing=FAILING)
    assert result.complete and result.episodes == 5 and digests(reference) == before


def test_frames_are_an_argument_of_the_dataset(tmp_path: Path, fake_physics: Run) -> None:
    """`frames` is recorded in the manifest only when true (older manifests stay valid), is
    kept in every chunk, and resuming with the other setting is refused."""
    plain, framed = tmp_path / "plain", tmp_path / "framed"
    fake_physics(_cfg(plain), failing=FAILING)
    fake_physics(_cfg(framed, frames=True), failing=FAILING)
    assert "frames" not in load_manifest(plain)["args"]
    assert load_manifest(framed)["args"]["frames"] is True
    assert not any(shards.read_chunk_info(p).frames for p in chunk_files(plain).values())
    assert all(shards.read_chunk_info(p).frames for p in chunk_files(framed).values())
    with pytest.raises(DatasetError, match="frames: True there, False asked"):
        fake_physics(_cfg(framed))
    with pytest.raises(DatasetError, match="frames: False there, True asked"):
        fake_physics(_cfg(plain, frames=True))


def test_frames_survive_the_extension_of_a_partial_chunk(tmp_path: Path, fake_physics: Run) -> None:
    """A chunk cut short and extended later keeps the frames of its first episodes."""
    root = tmp_path / "d"
    fake_physics(_cfg(root, episodes=2, frames=True))
    with pytest.raises(DatasetError, match="episodes: 2 there, 3 asked"):
        fake_physics(_cfg(root, episodes=3, frames=True))
    data = json.loads((root / "manifest.json").read_text())
    data["args"]["episodes"] = 3
    (root / "manifest.json").write_text(json.dumps(data))
    assert fake_physics(_cfg(root, episodes=3, frames=True)).complete
    episodes, _ = read_records(chunk_files(root)[0])
    assert [bool(e.pick.frames_mp4) and bool(e.pour.frames_mp4) for e in episodes] == [True] * 3
