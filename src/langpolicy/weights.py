"""Checkpoint files shared by the policy and the detector: safetensors + a JSON-string header,
written atomically, and the training-state file beside them."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any, Final

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file

from langpolicy.errors import CheckpointError
from langpolicy.provenance import KEY as PROVENANCE
from langpolicy.provenance import provenance


def save_weights(path: str | Path, module: torch.nn.Module, meta: dict[str, str]) -> None:
    """Write `module`'s state to `path` (.safetensors) with `meta` and the provenance (a JSON
    string under "provenance") as its header, atomically."""
    meta = {**meta, PROVENANCE: json.dumps(provenance())}
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().cpu().contiguous() for k, v in module.state_dict().items()}
    tmp = p.with_name(p.name + ".tmp")
    save_file(tensors, str(tmp), metadata=meta)
    os.replace(tmp, p)


KIND_KEYS: Final[Mapping[str, str]] = MappingProxyType(
    {"policy": "model_version", "detector": "detector_version", "grounder": "grounder_version"}
)
"""Each kind of checkpoint file -> the header key that only its files hold."""
LOADERS: Final[Mapping[str, str]] = MappingProxyType(
    {
        "policy": "langpolicy.load_policy or --model",
        "detector": "langpolicy.load_detector or --detector",
        "grounder": "langpolicy.load_grounder",
    }
)


def read_meta(path: str | Path, what: str) -> dict[str, str]:
    """The header of a `what` ("policy", "detector", "grounder") checkpoint; missing, empty
    or unreadable files, and files of another kind, are a CheckpointError naming the file
    (and, for another kind, what it is and what loads it)."""
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"{what} checkpoint not found: {p}")
    if p.stat().st_size == 0:
        raise CheckpointError(f"{p} is empty, not a {what} checkpoint")
    try:
        with safe_open(str(p), framework="pt") as fh:
            meta = dict(fh.metadata() or {})
    except (SafetensorError, OSError, ValueError) as err:
        raise CheckpointError(f"{p} is not a readable {what} checkpoint ({err})") from err
    if KIND_KEYS.get(what, "") not in meta:
        for kind, key in KIND_KEYS.items():
            if key in meta:
                raise CheckpointError(
                    f"{p} is a {kind} file, not a {what} file; load it with {LOADERS[kind]}"
                )
    return meta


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
