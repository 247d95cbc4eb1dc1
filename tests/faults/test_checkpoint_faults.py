"""Training checkpoints under faults: the file-size limit hit while the pair is written
(between the weights and the state), a mismatched pair, a state file with a bit flipped."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

from langpolicy.errors import CheckpointError
from langpolicy.policy.checkpoint import extra_info, load_training_checkpoint
from langpolicy.train import Trainer
from test_train import samples, tiny

TESTS = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent(
    """
    import json, resource, sys
    sys.path.insert(0, {tests!r})
    from pathlib import Path
    from langpolicy.errors import CheckpointError
    from langpolicy.train import Trainer
    from test_train import samples, tiny

    out = Path(sys.argv[1])
    trainer = Trainer(tiny(10), samples(6), None, out, log=lambda _: None, progress=False)
    trainer.run(until=5)  # a whole checkpoint at step 5
    weights = (out / "last.safetensors").stat().st_size
    state = (out / "state.pt").stat().st_size
    assert state > 1.3 * weights, (weights, state)
    limit = (weights + state) // 2  # the weights fit, the state does not
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    try:
        trainer.run()  # its checkpoint at step 10 fails
    except CheckpointError as err:
        print(json.dumps({{"error": str(err)}}))
        sys.exit(2)
    """
)


def test_a_full_disk_while_the_pair_is_written_keeps_the_previous_pair(tmp_path: Path) -> None:
    out = tmp_path / "run"
    res = subprocess.run(
        [sys.executable, "-c", SCRIPT.format(tests=str(TESTS)), str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    error = json.loads(res.stdout.strip().splitlines()[-1])["error"]
    assert "File too large" in error and "previous checkpoint is intact" in error
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []
    _, state = load_training_checkpoint(out)  # the step-5 pair, whole
    assert int(state["step"]) == 5 and extra_info(out / "last.safetensors")["step"] == 5
    # resuming it gives the weights of an uninterrupted run
    again = Trainer(tiny(10), samples(6), None, out, log=lambda _: None, progress=False)
    again.resume()
    again.run()
    straight = Trainer(tiny(10), samples(6), None, tmp_path / "b", log=lambda _: None)
    straight.progress = False
    straight.run()
    a, b = again.policy.state_dict(), straight.policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_a_pair_of_two_saves_is_refused_naming_the_stale_file(tmp_path: Path) -> None:
    trainer = Trainer(tiny(10), samples(6), None, tmp_path, log=lambda _: None, progress=False)
    trainer.run(until=5)
    old_state = (tmp_path / "state.pt").read_bytes()
    trainer.run()
    (tmp_path / "state.pt").write_bytes(old_state)  # weights of step 10, state of step 5
    with pytest.raises(CheckpointError, match=r"state\.pt is stale"):
        Trainer(tiny(10), samples(6), None, tmp_path, log=lambda _: None).resume()


@pytest.mark.parametrize("name", ["last.safetensors", "state.pt"])
def test_a_bit_flip_in_the_weights_or_the_state_is_refused_by_name(
    name: str, tmp_path: Path
) -> None:
    trainer = Trainer(tiny(5), samples(6), None, tmp_path, log=lambda _: None, progress=False)
    trainer.run()
    path = tmp_path / name
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x10  # in tensor bytes: the file still loads
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=rf"{re.escape(name)}( does not match|: corrupt)"):
        Trainer(tiny(5), samples(6), None, tmp_path, log=lambda _: None).resume()
