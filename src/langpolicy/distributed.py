"""Data-parallel training (DDP): the ranks of a `torchrun` launch each take one slice of the
same global batch, and their averaged gradients are the whole batch's.

Every rank draws the same batch (the same data order and noise, from the same seeds), keeps
rows `shard(B, rank, world)` of it, and computes its losses with denominators summed over
the ranks (langpolicy.policy.losses.sharded_batch); DDP's all-reduce then averages the
gradients. The result is the gradient of the global batch's loss, however the sequences'
lengths, masks and labels fall between the slices: training with N processes follows the
one-process run (up to float rounding in the all-reduce). Rank 0 alone writes checkpoints
and logs. gloo on the CPU, nccl on CUDA.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import torch
import torch.distributed as dist

from langpolicy.errors import LangPolicyError
from langpolicy.policy.losses import sharded_batch


class DistributedError(LangPolicyError):
    """The data-parallel launch is inconsistent (a batch smaller than the ranks, a bad env)."""


@dataclass(frozen=True)
class Ranks:
    """This process's place in the launch."""

    rank: int
    world: int
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def from_env(device: torch.device) -> Ranks | None:
    """Join the process group a torchrun launch describes (RANK, WORLD_SIZE, LOCAL_RANK and
    MASTER_ADDR/PORT in the environment); None for a plain one-process run."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return None
    try:
        ranks = Ranks(int(os.environ["RANK"]), world, int(os.environ.get("LOCAL_RANK", "0")))
    except (KeyError, ValueError) as err:
        raise DistributedError(
            f"WORLD_SIZE={world} but no valid RANK ({err}); use torchrun"
        ) from None
    if not dist.is_initialized():
        if device.type == "cuda":
            torch.cuda.set_device(ranks.local_rank)
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return ranks


def shard(batch_size: int, ranks: Ranks) -> slice:
    """Rank's rows of a batch: contiguous, sizes differing by one at most."""
    if batch_size < ranks.world:
        raise DistributedError(
            f"batch_size {batch_size} is smaller than the {ranks.world} DDP processes; "
            "each needs one sequence at least"
        )
    base, extra = divmod(batch_size, ranks.world)
    start = ranks.rank * base + min(ranks.rank, extra)
    return slice(start, start + base + (ranks.rank < extra))


def local_batch(batch: dict[str, torch.Tensor], ranks: Ranks) -> dict[str, torch.Tensor]:
    """This rank's slice of every (B, ...) tensor of a global batch."""
    rows = shard(int(next(iter(batch.values())).shape[0]), ranks)
    return {k: v[rows] for k, v in batch.items()}


def _sum_over_ranks(count: torch.Tensor) -> tuple[torch.Tensor, int]:
    total = count.clone()
    dist.all_reduce(total)
    return total, dist.get_world_size()


def wrap(policy: torch.nn.Module, device: torch.device) -> torch.nn.Module:
    """The policy under DistributedDataParallel (one device per process on CUDA). Its buffers
    (the normalizer's bounds, the basis centres) are fixed before training and DDP copies
    rank 0's at construction, so they are not broadcast again before every forward: that
    would be one more point a step where the ranks wait for each other."""
    if device.type != "cuda":
        return torch.nn.parallel.DistributedDataParallel(policy, broadcast_buffers=False)
    index = device.index if device.index is not None else torch.cuda.current_device()
    return torch.nn.parallel.DistributedDataParallel(
        policy, device_ids=[index], broadcast_buffers=False
    )


class RankMeans(Mapping[str, float]):
    """The info dict averaged over the ranks, its all-reduce started asynchronously: it runs
    behind the backward (every rank starts it at the same point of its sequence of
    collectives, as gloo requires) and is waited for on first read."""

    def __init__(self, info: dict[str, float], world: int) -> None:
        self._keys = sorted(info)
        self._values = torch.tensor([info[k] for k in self._keys], dtype=torch.float64)
        self._work: Any = dist.all_reduce(self._values, async_op=True)
        self._world = world
        self._means: dict[str, float] | None = None

    def _resolved(self) -> dict[str, float]:
        if self._means is None:
            self._work.wait()
            values = self._values.tolist()
            self._means = {k: v / self._world for k, v in zip(self._keys, values, strict=True)}
        return self._means

    def __getitem__(self, key: str) -> float:
        return self._resolved()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys)

    def __len__(self) -> int:
        return len(self._keys)


def sharded_loss(
    model: torch.nn.Module, batch: dict[str, torch.Tensor], ranks: Ranks
) -> tuple[torch.Tensor, Mapping[str, float]]:
    """The DDP model's loss on this rank's slice of the global batch, and the info averaged
    over the ranks (each loss term then equals the global batch's; the attention accuracy
    is the mean of the slices'). Two collectives a step besides the gradients': the loss
    denominators (one, inside the forward) and the info (asynchronous)."""
    with sharded_batch(_sum_over_ranks):
        loss, info = model(local_batch(batch, ranks))
    return loss, RankMeans(info, ranks.world)


def any_rank(flag: bool) -> bool:
    """True on every rank if `flag` is true on one (a decision all ranks must share)."""
    t = torch.tensor([int(flag)])
    dist.all_reduce(t, op=dist.ReduceOp.MAX)
    return bool(t.item())


def barrier() -> None:
    if dist.is_initialized():
        dist.barrier()


def shutdown() -> None:
    if dist.is_initialized():
        dist.destroy_process_group()


def launch(nproc: int, argv: list[str]) -> int:
    """`torchrun --nproc-per-node NPROC -m langpolicy.train ARGV` on this machine (for
    `policy train --ddp N`); the exit status of the launch."""
    from torch.distributed import run

    args: Any = run.parse_args(
        ["--standalone", f"--nproc-per-node={nproc}", "-m", "langpolicy.train", *argv]
    )
    try:
        run.run(args)
    except Exception as err:  # ChildFailedError: a rank failed; its own message was printed
        raise DistributedError(f"a DDP process failed: {type(err).__name__}") from None
    return 0
