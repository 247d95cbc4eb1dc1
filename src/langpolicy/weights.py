"""Checkpoint files shared by the policy and the detector: safetensors + a JSON-string header,
written atomically, and the training-state file beside them."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file

from langpolicy.errors import CheckpointError


def save_weights(path: str | Path, module: torch.nn.Module, meta: dict[str, str]) -> None:
    """Write `module`'s state to `path` (.safetensors) with `meta` as its header, atomically."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().cpu().contiguous() for k, v in module.state_dict().items()}
    tmp = p.with_name(p.name + ".tmp")
    save_file(tensors, str(tmp), metadata=meta)
    os.replace(tmp, p)


def read_meta(path: str | Path, what: str) -> dict[str, str]:
    """The header of a `what` ("policy", "detector") checkpoint; missing, empty or unreadable
    files are a CheckpointError naming the file."""
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"{what} checkpoint not found: {p}")
    if p.stat().st_size == 0:
        raise CheckpointError(f"{p} is empty, not a {what} checkpoint")
    try:
        with safe_open(str(p), framework="pt") as fh:
            return dict(fh.metadata() or {})
    except (SafetensorError, OSError, ValueError) as err:
        raise CheckpointError(f"{p} is not a readable {what} checkpoint ({err})") from err


def load_weights(module: torch.nn.Module, path: str | Path, what: str) -> None:
    """Load `path`'s tensors into `module`; a mismatch is a CheckpointError naming the file."""
    try:
        module.load_state_dict(load_file(str(path)))
    except (SafetensorError, RuntimeError, OSError) as err:
        raise CheckpointError(f"{path}: {what} weights do not load ({err})") from err


def save_state(path: str | Path, state: dict[str, Any]) -> None:
    """A training-state file (optimizer, RNG, step), written atomically."""
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    torch.save(state, tmp)
    tmp.replace(p)


def load_state(path: str | Path) -> dict[str, Any]:
    """A training-state file, loaded with weights_only=True."""
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"training state not found: {p}")
    try:
        out: dict[str, Any] = torch.load(p, weights_only=True, map_location="cpu")
        return out
    except Exception as err:  # torch raises a variety of types for a corrupt file
        raise CheckpointError(f"{p}: corrupted training state ({err})") from err
