"""With the real expert: failures counted, kill -9 and resume, the CLI, stats and contact sheet."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from langpolicy.cli import main
from langpolicy.data.columns import read_records
from langpolicy.data.generate import GenerateConfig, generate
from langpolicy.data.manifest import chunk_files, load_manifest
from langpolicy.data.shards import read_chunk_info
from langpolicy.data.stats import compute_stats
from langpolicy.lang.tokenize import tokenize

from .conftest import REAL_EPISODES, REAL_SEED, digests


def test_real_dataset_keeps_only_successes_and_counts_failures(real_dataset: Path) -> None:
    m = load_manifest(real_dataset)
    assert (m["status"], m["episodes"]) == ("complete", REAL_EPISODES)
    records = [read_records(p) for p in chunk_files(real_dataset).values()]
    kept = [e for eps, _ in records for e in eps]
    failed = [f for _, fails in records for f in fails]
    # which seeds fail depends on the expert of the day; the accounting does not
    assert len(kept) == REAL_EPISODES and m["failures"] == len(failed)
    assert m["last_seed"] == kept[-1].seed == REAL_SEED + REAL_EPISODES + len(failed) - 1
    assert sorted(e.seed for e in kept + failed) == list(range(REAL_SEED, m["last_seed"] + 1))  # type: ignore[operator]
    for f in failed:
        assert f.status in ("blowup", "no-plan", "timeout", "pick", "pour", "error")
        assert not (f.pick_success and f.pour_success)
    for e in kept:
        assert e.split == "train" and e.pick.success and e.pour.success
        assert e.pick.states.shape[1] == 7 and e.pour.commands.dtype == np.float32
        assert e.pick.target == e.task_cup and e.pour.target == e.task_bowl
        assert e.pour.quantity == e.quantity and tokenize(e.pick.sentence)
        assert e.particles["particles_total"] == sum(
            e.particles[k]
            for k in (
                "particles_in_cup",
                "particles_in_target",
                "particles_in_other_bowls",
                "particles_elsewhere",
            )
        )
        assert 0.0 < e.poured_fraction <= 1.0
        assert e.pick.image_png.startswith(b"\x89PNG") and len(e.pick.image_png) > 5000
        assert {o.id for o in e.objects} >= {c.id for c in e.pick.candidates}


def test_kill_9_mid_run_then_resume_gives_the_same_dataset(
    real_dataset: Path, tmp_path: Path
) -> None:
    root = tmp_path / "killed"
    argv = ["generate", "--out", str(root), "--episodes", str(REAL_EPISODES)]
    argv += ["--seed", str(REAL_SEED), "--chunk-size", "2", "--no-progress"]
    # The child kills itself (SIGKILL) as soon as its first chunk is on disk: the same
    # point every time, with no clock involved.
    child = (
        "import os, signal, sys\n"
        "import langpolicy.data.generate as g\n"
        "write = g.write_chunk\n"
        "def write_then_die(*a, **kw):\n"
        "    write(*a, **kw)\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n"
        "g.write_chunk = write_then_die\n"
        "from langpolicy.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", child, *argv],
        env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        check=False,
    )
    assert sorted(p.name for p in (root / "chunks").glob("*.h5")) == ["chunk-000000.h5"]
    assert proc.returncode == -signal.SIGKILL
    assert load_manifest(root)["status"] == "in-progress"  # it never got to say anything
    done_before = 0
    for path in chunk_files(root).values():
        info = read_chunk_info(path, verify=True)  # whatever is there is whole
        done_before += info.seed_end - info.seed_start
    result = generate(
        GenerateConfig(root, REAL_EPISODES, seed=REAL_SEED, chunk_size=2, progress=False)
    )
    assert result.complete
    assert result.attempted == load_manifest(root)["last_seed"] + 1 - REAL_SEED - done_before
    assert digests(root) == digests(real_dataset)  # bit-identical to the uninterrupted run


def test_cli_generate_with_two_workers_and_stats(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = tmp_path / "cli"
    argv = ["generate", "--out", str(root), "--episodes", "2", "--workers", "2"]
    assert main([*argv, "--chunk-size", "50", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "complete; 2 episodes, 0 expert failures" in out and "episodes/s" in out
    assert main(["dataset", "stats", str(root)]) == 0
    out = capsys.readouterr().out
    assert "episodes: 2  (train 2)" in out and "pick " in out and "poured fraction" in out
    with Image.open(root / "contact_sheet.png") as sheet:
        assert sheet.size[0] >= 569 and sheet.mode == "RGB"
    # the same arguments again: nothing to do; other arguments: a clear error
    assert main([*argv, "--chunk-size", "50", "--no-progress"]) == 0
    assert "0 seeds attempted" in capsys.readouterr().out
    assert main([*argv, "--chunk-size", "10", "--no-progress"]) == 2
    assert "chunk_size: 50 there, 10 asked" in capsys.readouterr().err


def test_stats_report_failures_and_name_a_corrupted_chunk(
    real_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    st = compute_stats(real_dataset, verify=True)
    assert st.episodes == 3 and st.n_failures == load_manifest(real_dataset)["failures"]
    assert st.lengths["pick"] and min(st.lengths["pour"]) > 50
    assert sum(st.feature_sets["pick"].values()) == 3 and sum(st.quantities.values()) == 3
    assert 20_000 < st.bytes_per_episode < 200_000
    root = tmp_path / "copy"
    shutil.copytree(real_dataset, root)
    path = list(chunk_files(root).values())[-1]
    path.write_bytes(path.read_bytes()[:2048])
    assert main(["dataset", "stats", str(root)]) == 2
    assert path.name in capsys.readouterr().err


def test_cli_refuses_test_seeds_and_bad_shards(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "t")
    assert main(["generate", "--out", out, "--episodes", "1", "--seed", "1000000"]) == 2
    err = capsys.readouterr().err
    assert "seed 1000000 is a test seed" in err and "--allow-test-seeds" in err
    assert not (tmp_path / "t").exists()
    with pytest.raises(SystemExit) as info:
        main(["generate", "--out", out, "--episodes", "1", "--shard", "4/4"])
    assert info.value.code == 2
    assert "0 <= i < n" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["generate", "--out", out, "--episodes", "0"])
    assert "must be an integer >= 1" in capsys.readouterr().err


def test_frames_record_the_camera_before_every_command(tmp_path: Path) -> None:
    """With the real expert and renderer: one frame per state, the first one is the start
    image (same render, within the codec's loss), and the arm moves during the pick."""
    from langpolicy.data.record import build_episode, decode_png, make_env
    from langpolicy.data.schema import EpisodeRecord
    from langpolicy.data.video import decode_mp4

    env = make_env()
    try:
        rec = build_episode(REAL_SEED, env, frames=True)
    finally:
        env.close()
    assert isinstance(rec, EpisodeRecord)
    for sub in (rec.pick, rec.pour):
        frames = decode_mp4(sub.frames_mp4)
        assert frames.shape == (len(sub.states), 320, 569, 3)
        start = decode_png(sub.image_png).astype(np.float64)
        assert np.abs(frames[0] - start).mean() < 3.0
        assert np.abs(frames[-1] - start).mean() > 3.0
