"""langpolicy.distributed: two gloo processes on a tiny model give the one-process
gradients of the global batch (within 1e-6), however the masks and labels fall between the
slices; the trainer under DDP follows the one-process run, rank 0 alone writes, and
--resume continues a DDP run exactly."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest
import torch
import torch.multiprocessing as mp

from langpolicy import distributed as D
from langpolicy.policy import batch as K
from langpolicy.policy.checkpoint import load_policy
from langpolicy.train import Trainer
from policy.conftest import make_batch, make_policy
from test_train import samples, tiny

WORLD = 2
STEPS = 4


def _batch() -> dict[str, torch.Tensor]:
    """5 sequences (slices of 3 and 2) of unequal lengths; one target matched no candidate."""
    batch = make_batch(b=5)
    batch[K.ATTENTION_LABEL][1] = -1
    return batch


def _grads(policy: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {n: p.grad.clone() for n, p in policy.named_parameters() if p.grad is not None}


def _trainer(out: Path, steps: int = STEPS) -> Trainer:
    return Trainer(tiny(steps), samples(12), samples(4, seed=1), out, log=lambda _: None,
                   progress=False)  # fmt: skip


def _rank_main(rank: int, port: int, root: str) -> None:
    os.environ.update(RANK=str(rank), WORLD_SIZE=str(WORLD), MASTER_ADDR="127.0.0.1")
    os.environ["MASTER_PORT"] = str(port)
    torch.set_num_threads(1)
    ranks = D.from_env(torch.device("cpu"))
    assert ranks is not None
    base = Path(root)
    for sharded in (True, False):  # the sharded means, then a plain per-slice mean
        model = D.wrap(make_policy(), torch.device("cpu"))
        if sharded:
            loss, _ = D.sharded_loss(model, _batch(), ranks)
        else:
            loss, _ = model(D.local_batch(_batch(), ranks))
        loss.backward()
        if ranks.is_main:
            torch.save(_grads(model.module), base / f"grads-{sharded}.pt")
    # each rank its own directory: rank 1's must stay empty
    _trainer(base / f"run-{rank}").run()
    _trainer(base / "resumed").run(until=2)  # both ranks: interrupted at step 2 ...
    again = _trainer(base / "resumed")
    again.resume()  # ... and continued
    again.run()
    D.shutdown()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def ddp_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("ddp")
    mp.spawn(_rank_main, args=(_free_port(), str(root)), nprocs=WORLD, join=True)
    return root


def test_two_gloo_processes_give_the_global_batch_gradients(ddp_run: Path) -> None:
    policy = make_policy()
    loss, _ = policy(_batch())
    loss.backward()
    want = _grads(policy)
    got = torch.load(ddp_run / "grads-True.pt")
    assert set(got) == set(want)
    worst = max(float((got[n] - want[n]).abs().max()) for n in want)
    assert worst <= 1e-6
    # the check can fail: averaging each slice's own mean is not the batch's gradient
    plain = torch.load(ddp_run / "grads-False.pt")
    assert max(float((plain[n] - want[n]).abs().max()) for n in want) > 1e-4


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return dict(load_policy(path).state_dict())


def _close(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> float:
    assert set(a) == set(b)
    return max(float((a[k].float() - b[k].float()).abs().max()) for k in a)


def test_ddp_training_follows_one_process_and_rank_0_alone_writes(
    ddp_run: Path, tmp_path: Path
) -> None:
    _trainer(tmp_path).run()
    assert _close(_weights(ddp_run / "run-0" / "last.safetensors"),
                  _weights(tmp_path / "last.safetensors")) < 1e-5  # fmt: skip
    written = {p.name for p in (ddp_run / "run-0").iterdir()}
    assert {"last.safetensors", "best.safetensors", "tb"} <= written
    assert not any((ddp_run / "run-1").iterdir())  # rank 1 wrote nothing


def test_resume_under_ddp_continues_the_run(ddp_run: Path) -> None:
    resumed = _weights(ddp_run / "resumed" / "last.safetensors")
    straight = _weights(ddp_run / "run-0" / "last.safetensors")
    assert _close(resumed, straight) < 1e-6


@pytest.mark.parametrize(
    ("batch", "rank", "rows"),
    [(5, 0, slice(0, 3)), (5, 1, slice(3, 5)), (2, 1, slice(1, 2)), (4, 1, slice(2, 4))],
)
def test_shards_are_contiguous_and_cover_the_batch(batch: int, rank: int, rows: slice) -> None:
    assert D.shard(batch, D.Ranks(rank, 2)) == rows


def test_a_batch_smaller_than_the_ranks_is_refused() -> None:
    with pytest.raises(D.DistributedError, match="batch_size 1 is smaller than the 2 DDP"):
        D.shard(1, D.Ranks(0, 2))


def test_without_torchrun_training_is_one_process(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    assert D.from_env(torch.device("cpu")) is None
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.delenv("RANK", raising=False)
    with pytest.raises(D.DistributedError, match="use torchrun"):
        D.from_env(torch.device("cpu"))
