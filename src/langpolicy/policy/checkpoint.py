"""Saving and loading a policy: safetensors weights + a JSON header (config, vocabulary)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from langpolicy.errors import CheckpointError, InvalidInputError
from langpolicy.policy.base import PolicyModule
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.language import WordTable
from langpolicy.policy.model import MODEL_VERSION
from langpolicy.policy.variants import build_policy


def save_policy(
    policy: PolicyModule, path: str | Path, extra: dict[str, Any] | None = None
) -> None:
    """Write `path` (.safetensors) atomically; the header carries everything to rebuild."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "model_version": str(MODEL_VERSION),
        "config": json.dumps(policy.config.to_dict()),
        "encoder": policy.words.encoder,
        "vocab": json.dumps(policy.words.vocab),
        "word_dim": str(policy.words.dim),
        "extra": json.dumps(extra or {}),
    }
    tensors = {k: v.detach().contiguous() for k, v in policy.state_dict().items()}
    tmp = p.with_name(p.name + ".tmp")
    save_file(tensors, str(tmp), metadata=meta)
    os.replace(tmp, p)


def read_header(path: str | Path) -> dict[str, str]:
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"checkpoint not found: {p}")
    try:
        from safetensors import safe_open

        with safe_open(str(p), framework="pt") as fh:
            return dict(fh.metadata() or {})
    except (SafetensorError, OSError, ValueError) as err:
        raise CheckpointError(f"{p} is not a readable policy checkpoint ({err})") from err


def load_policy(path: str | Path, expect: PolicyConfig | None = None) -> PolicyModule:
    """Rebuild a policy from `path` (its config's variant; a header without one is "ours");
    `expect` (if given) must equal the saved config."""
    p = Path(path)
    meta = read_header(p)
    if meta.get("model_version") != str(MODEL_VERSION):
        raise CheckpointError(
            f"{p} holds model version {meta.get('model_version')!r}; this langpolicy reads "
            f"version {MODEL_VERSION}"
        )
    try:
        config = PolicyConfig.from_dict(json.loads(meta["config"]))
        vocab = json.loads(meta["vocab"])
        dim = int(meta["word_dim"])
    except (KeyError, ValueError, TypeError, InvalidInputError) as err:
        raise CheckpointError(f"{p}: damaged header ({err})") from err
    if expect is not None and expect != config:
        raise CheckpointError(
            f"{p} was trained with config {config.to_dict()}, not the requested {expect.to_dict()}"
        )
    policy = build_policy(config, WordTable(meta["encoder"], vocab, dim))
    try:
        state = load_file(str(p))
        policy.load_state_dict(state)
    except (SafetensorError, RuntimeError, OSError) as err:
        raise CheckpointError(f"{p}: weights do not load ({err})") from err
    policy.eval()
    return policy


def extra_info(path: str | Path) -> dict[str, Any]:
    """The free-form `extra` dict saved with a checkpoint (training figures, data hash)."""
    out: dict[str, Any] = json.loads(read_header(path).get("extra", "{}"))
    return out


def load_state(path: str | Path) -> dict[str, Any]:
    """A training-state file (optimizer, RNG, step), loaded with weights_only=True."""
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"training state not found: {p}")
    try:
        out: dict[str, Any] = torch.load(p, weights_only=True)
        return out
    except Exception as err:  # torch raises a variety of types for a corrupt file
        raise CheckpointError(f"{p}: corrupted training state ({err})") from err
