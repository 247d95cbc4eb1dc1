"""Saving and loading a policy: safetensors weights + a JSON header (config, vocabulary)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from langpolicy.errors import CheckpointError, InvalidInputError
from langpolicy.policy.base import PolicyModule
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.language import WordTable
from langpolicy.policy.model import MODEL_VERSION
from langpolicy.policy.variants import build_policy
from langpolicy.weights import load_state, load_weights, read_meta, save_weights

__all__ = [
    "CheckpointError",
    "export_policy",
    "extra_info",
    "load_policy",
    "load_state",
    "read_header",
    "save_policy",
]


def save_policy(
    policy: PolicyModule, path: str | Path, extra: dict[str, Any] | None = None
) -> None:
    """Write `path` (.safetensors) atomically; the header carries everything to rebuild."""
    meta = {
        "model_version": str(MODEL_VERSION),
        "config": json.dumps(policy.config.to_dict()),
        "encoder": policy.words.encoder,
        "vocab": json.dumps(policy.words.vocab),
        "word_dim": str(policy.words.dim),
        "extra": json.dumps(extra or {}),
    }
    save_weights(path, policy, meta)


def read_header(path: str | Path) -> dict[str, str]:
    return read_meta(path, "policy")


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
    load_weights(policy, p, "policy")
    policy.eval()
    return policy


def extra_info(path: str | Path) -> dict[str, Any]:
    """The free-form `extra` dict saved with a checkpoint (training figures, data hash)."""
    out: dict[str, Any] = json.loads(read_header(path).get("extra", "{}"))
    return out


RUNTIME_SETTINGS: tuple[str, ...] = ("phase_floor",)
"""PolicyConfig fields that act at run time only, so a trained policy may change them."""


def export_policy(
    src: str | Path, dst: str | Path, runtime: dict[str, float] | None = None
) -> PolicyModule:
    """Copy a trained policy to `dst` (e.g. the shipped asset), with run-time-only settings
    (RUNTIME_SETTINGS) changed; the weights, vocabulary and normalizer stay as trained."""
    changes = dict(runtime or {})
    bad = sorted(set(changes) - set(RUNTIME_SETTINGS))
    if bad:
        raise InvalidInputError(
            f"{', '.join(bad)} changed the trained model; only {RUNTIME_SETTINGS} can be set "
            "on export"
        )
    if Path(src).resolve() == Path(dst).resolve():
        raise InvalidInputError(f"export to a new file, not onto {src}")
    policy = load_policy(src)
    try:
        policy.config = PolicyConfig.from_dict({**policy.config.to_dict(), **changes})
    except TypeError as err:
        raise InvalidInputError(f"bad run-time setting: {err}") from err
    extra = {**extra_info(src), "exported_from": str(Path(src).resolve()), "runtime": changes}
    save_policy(policy, dst, extra)
    return policy
