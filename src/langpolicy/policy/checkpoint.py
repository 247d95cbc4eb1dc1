"""Saving and loading a policy: safetensors weights + a JSON header (config, vocabulary)."""

from __future__ import annotations

import errno
import hashlib
import io
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import torch
from safetensors.torch import save

from langpolicy.atomic import replace_with
from langpolicy.errors import CheckpointError, InvalidInputError
from langpolicy.policy.base import PolicyModule
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.ensemble import EnsemblePolicy
from langpolicy.policy.language import WordTable
from langpolicy.policy.model import MODEL_VERSION
from langpolicy.policy.variants import build_policy
from langpolicy.provenance import KEY as PROVENANCE
from langpolicy.provenance import provenance
from langpolicy.shipped import SHIPPED_POLICY
from langpolicy.weights import load_state, load_weights, read_meta

__all__ = [
    "CheckpointError",
    "ensemble_policies",
    "export_policy",
    "extra_info",
    "load_policy",
    "load_state",
    "load_training_checkpoint",
    "read_header",
    "save_policy",
    "save_training_checkpoint",
]


def save_policy(
    policy: PolicyModule, path: str | Path, extra: dict[str, Any] | None = None
) -> None:
    """Write `path` (.safetensors) atomically; the header carries everything to rebuild
    (an ensemble's: each member's config and vocabulary, under "ensemble")."""
    _write_file(Path(path), _weights_bytes(policy, _policy_meta(policy, extra)))


def _policy_meta(policy: PolicyModule, extra: dict[str, Any] | None) -> dict[str, str]:
    meta = {
        "model_version": str(MODEL_VERSION),
        "extra": json.dumps(extra or {}),
        PROVENANCE: json.dumps(provenance()),
    }
    if isinstance(policy, EnsemblePolicy):
        members = policy.policies()
        meta["ensemble"] = json.dumps([_member_header(m) for m in members])
        banks = {m.bank.sentences for m in members}
        if len(banks) != 1:
            raise InvalidInputError("the members of an ensemble must hold the same sentence bank")
        meta["sentence_bank"] = json.dumps(list(banks.pop()))  # once, for every member
    else:
        meta.update(_member_header(policy))
        meta["sentence_bank"] = json.dumps(list(policy.bank.sentences))
    return meta


def _weights_bytes(policy: PolicyModule, meta: dict[str, str]) -> bytes:
    """The .safetensors file of `policy` with header `meta`, built in memory."""
    tensors = {k: v.detach().cpu().contiguous() for k, v in policy.state_dict().items()}
    return save(tensors, metadata=meta)


def _write_file(p: Path, data: bytes) -> None:
    """`data` to `p` atomically (`atomic.replace_with`); a failed write (ENOSPC, EFBIG, EIO)
    is a CheckpointError naming the file, which is left as it was."""
    try:
        replace_with(p, data)
    except OSError as err:
        raise CheckpointError(
            f"writing {p} failed ({_why(err)}); the file there is unchanged"
        ) from None


def _why(err: BaseException) -> str:
    if isinstance(err, OSError) and err.errno:
        return f"{errno.errorcode.get(err.errno, err.errno)}: {err.strerror}"
    return f"{type(err).__name__}: {err}"


# --- the training checkpoint: weights and state as one unit ---------------------------------
WEIGHTS_NAME: Final[str] = "last.safetensors"
STATE_NAME: Final[str] = "state.pt"
HISTORY_NAME: Final[str] = "history.json"
INDEX_NAME: Final[str] = "checkpoint.json"
"""Renamed last: the step and the SHA-256 of the weights and of the state of the pair."""
PAIR_KEY: Final[str] = "weights_sha256"
"""The training state holds the SHA-256 of the weights file saved with it, and its step."""


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_flushed(d: Path, blobs: tuple[tuple[Path, bytes], ...]) -> None:
    """Write and fsync each (temporary path, bytes); on a failure remove them all and raise
    a CheckpointError (an OSError) or the error itself."""
    try:
        for tmp, data in blobs:
            with open(tmp, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
    except BaseException as err:
        for tmp, _ in blobs:
            tmp.unlink(missing_ok=True)
        if isinstance(err, OSError):
            raise CheckpointError(
                f"writing the checkpoint in {d} failed ({_why(err)}); the previous checkpoint "
                "is intact"
            ) from None
        raise


def save_training_checkpoint(
    directory: str | Path,
    policy: PolicyModule,
    extra: dict[str, Any],
    state: dict[str, Any],
    history: list[dict[str, float]],
) -> None:
    """DIR/last.safetensors, DIR/state.pt and DIR/history.json as one unit.

    All three are written in full to temporary files and flushed first; only then are they
    renamed over the old ones (renames write no data, so a full disk cannot stop them half
    way). A failed write (ENOSPC, EFBIG, EIO) removes the temporary files and raises a
    CheckpointError: the previous checkpoint stays as it was. The state holds the weights
    file's SHA-256 and step, which load_training_checkpoint checks."""
    d = Path(directory)
    tag = f".tmp-{os.getpid()}"
    tmp_w, tmp_s, tmp_h = (d / f".{n}{tag}" for n in (WEIGHTS_NAME, STATE_NAME, HISTORY_NAME))
    weights = _weights_bytes(policy, _policy_meta(policy, extra))
    buf = io.BytesIO()
    torch.save({**state, PAIR_KEY: hashlib.sha256(weights).hexdigest()}, buf)
    state_bytes = buf.getvalue()
    index = {
        "step": int(state["step"]) if "step" in state else None,
        WEIGHTS_NAME: hashlib.sha256(weights).hexdigest(),
        STATE_NAME: hashlib.sha256(state_bytes).hexdigest(),
    }
    tmp_i = d / f".{INDEX_NAME}{tag}"
    blobs = (
        (tmp_w, weights),
        (tmp_s, state_bytes),
        (tmp_h, json.dumps(history).encode()),
        (tmp_i, json.dumps(index, indent=2).encode()),
    )
    _write_flushed(d, blobs)
    names = ((tmp_w, WEIGHTS_NAME), (tmp_s, STATE_NAME), (tmp_h, HISTORY_NAME), (tmp_i, INDEX_NAME))
    for tmp, name in names:
        os.replace(tmp, d / name)  # renames write no data: a full disk does not stop them
    _fsync(d)  # the directory: the renames themselves


def load_training_checkpoint(
    directory: str | Path, expect: PolicyConfig | None = None
) -> tuple[PolicyModule, dict[str, Any]]:
    """The policy and the training state of DIR's last checkpoint, checked to be one pair
    and undamaged: weights and state of different steps are refused naming the stale
    (older) file; a file that does not match checkpoint.json's hash (a bit flip, a copy of
    another save) is refused by name."""
    d = Path(directory)
    weights, state_path = d / WEIGHTS_NAME, d / STATE_NAME
    policy = load_policy(weights, expect=expect)
    state = load_state(state_path)
    w_step = extra_info(weights).get("step")
    s_step = int(state["step"]) if "step" in state else None
    if w_step is not None and s_step is not None and int(w_step) != s_step:
        stale, fresh = (state_path, weights) if s_step < int(w_step) else (weights, state_path)
        raise CheckpointError(
            f"{d}: the weights and the training state are not one checkpoint "
            f"({weights.name} is of step {w_step}, {state_path.name} of step {s_step}): "
            f"{stale} is stale, {fresh} newer. Resuming would mix two saves; restore the "
            "pair, or train from scratch into another --out"
        )
    if (d / INDEX_NAME).is_file():
        _check_index(d)
    elif state.get(PAIR_KEY) not in (None, _sha256(weights)):
        raise CheckpointError(
            f"{d}: {state_path.name} was saved with other weights than {weights.name} holds "
            "(one of them is damaged or of another save); restore the pair, or train from "
            "scratch into another --out"
        )
    return policy, state


def _check_index(d: Path) -> None:
    """Each file of the pair against checkpoint.json: a damaged file, or one of another
    save, is named."""
    path = d / INDEX_NAME
    try:
        index = json.loads(path.read_text())
        want = {name: str(index[name]) for name in (WEIGHTS_NAME, STATE_NAME)}
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as err:
        raise CheckpointError(f"{path} is damaged ({type(err).__name__}: {err})") from None
    for name, digest in want.items():
        if _sha256(d / name) != digest:
            raise CheckpointError(
                f"{d / name} does not match {path} (step {index.get('step')}): it is damaged "
                "or of another save. Resuming would mix two saves; restore the pair, or train "
                "from scratch into another --out"
            )


def _member_header(policy: PolicyModule) -> dict[str, str]:
    return {
        "config": json.dumps(policy.config.to_dict()),
        "encoder": policy.words.encoder,
        "vocab": json.dumps(policy.words.vocab),
        "word_dim": str(policy.words.dim),
    }


def read_header(path: str | Path) -> dict[str, str]:
    return read_meta(path, "policy")


def load_policy(path: str | Path | None = None, expect: PolicyConfig | None = None) -> PolicyModule:
    """Rebuild a policy from `path` (the shipped one when None; its config's variant; a
    header without one is "ours"; an ensemble's members each by their own); `expect` (if
    given) must equal the saved config, and an ensemble is then refused."""
    p = Path(path) if path is not None else SHIPPED_POLICY
    meta = read_header(p)
    if meta.get("model_version") != str(MODEL_VERSION):
        raise CheckpointError(
            f"{p} holds model version {meta.get('model_version')!r}; this langpolicy reads "
            f"version {MODEL_VERSION}"
        )
    policy: PolicyModule
    if "ensemble" in meta:
        try:
            headers = json.loads(meta["ensemble"])
            policy = EnsemblePolicy([_build(p, {k: str(v) for k, v in h.items()}) for h in headers])
        except (ValueError, TypeError, AttributeError, InvalidInputError) as err:
            raise CheckpointError(f"{p}: damaged ensemble header ({err})") from err
        if expect is not None:
            raise CheckpointError(
                f"{p} is an ensemble of {len(policy.members)} policies, not one policy "
                f"with config {expect.to_dict()}"
            )
    else:
        policy = _build(p, meta)
        if expect is not None and expect != policy.config:
            raise CheckpointError(
                f"{p} was trained with config {policy.config.to_dict()}, not the requested "
                f"{expect.to_dict()}"
            )
    try:
        bank = json.loads(meta.get("sentence_bank", "[]"))  # absent: saved before it existed
    except ValueError as err:
        raise CheckpointError(f"{p}: damaged sentence bank ({err})") from err
    if not isinstance(bank, list) or not all(isinstance(t, str) for t in bank):
        raise CheckpointError(f"{p}: the sentence bank must be a list of sentences")
    policy.set_sentence_bank(bank)
    load_weights(policy, p, "policy")
    policy.eval()
    return policy


def _build(p: Path, meta: dict[str, str]) -> PolicyModule:
    """The untrained model a (member's) header describes."""
    try:
        config = PolicyConfig.from_dict(json.loads(meta["config"]))
        vocab = json.loads(meta["vocab"])
        dim = int(meta["word_dim"])
        encoder = meta["encoder"]
    except (KeyError, ValueError, TypeError, InvalidInputError) as err:
        raise CheckpointError(f"{p}: damaged header ({err})") from err
    with torch.random.fork_rng(devices=[]):  # initial weights, overwritten by the file's:
        return build_policy(config, WordTable(encoder, vocab, dim))  # no draw is the caller's


def extra_info(path: str | Path) -> dict[str, Any]:
    """The free-form `extra` dict saved with a checkpoint (training figures, data hash)."""
    out: dict[str, Any] = json.loads(read_header(path).get("extra", "{}"))
    return out


RUNTIME_SETTINGS: tuple[str, ...] = (
    "phase_floor",
    "phase_ceiling",
    "snap_sentence",
    "commit_attention",
)
"""PolicyConfig fields that act at run time only, so a trained policy may change them."""


def ensemble_policies(sources: Sequence[str | Path], dst: str | Path) -> EnsemblePolicy:
    """Write the policies at `sources` as one EnsemblePolicy file at `dst`. Its `extra` keeps
    each member's (under "members") and the largest step limits, which the evaluation
    reads (max_pick_steps, max_pour_steps)."""
    out = Path(dst).resolve()
    if any(Path(s).resolve() == out for s in sources):
        raise InvalidInputError(f"write the ensemble to a new file, not onto {dst}")
    members = [load_policy(s) for s in sources]
    ensemble = EnsemblePolicy(members)
    extras = [extra_info(s) for s in sources]
    pairs = zip(sources, extras, strict=True)
    extra: dict[str, Any] = {"members": [{"source": str(Path(s).resolve()), **e} for s, e in pairs]}
    for key in ("max_pick_steps", "max_pour_steps"):
        values = [int(e[key]) for e in extras if key in e]
        if values:
            extra[key] = max(values)
    save_policy(ensemble, dst, extra)
    return ensemble


def export_policy(
    src: str | Path,
    dst: str | Path,
    runtime: dict[str, Any] | None = None,
    sentence_bank: Sequence[str] | None = None,
) -> PolicyModule:
    """Copy a trained policy to `dst` (e.g. the shipped asset), with run-time-only settings
    (RUNTIME_SETTINGS) changed and, if given, the training sentences it keeps replaced; the
    weights, vocabulary and normalizer stay as trained."""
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
    models = policy.policies() if isinstance(policy, EnsemblePolicy) else [policy]
    try:
        for model in models:
            model.config = PolicyConfig.from_dict({**model.config.to_dict(), **changes})
    except TypeError as err:
        raise InvalidInputError(f"bad run-time setting: {err}") from err
    if isinstance(policy, EnsemblePolicy):
        policy.config = models[0].config
    if sentence_bank is not None:
        policy.set_sentence_bank(sentence_bank)
    for model in models:
        semantic = model.config.semantic_settings
        if semantic and not model.semantic_runtime:
            raise InvalidInputError(
                f"{' and '.join(semantic)} need the paper's semantic model; variant "
                f"{model.config.variant!r} has none"
            )
        if model.config.snap_sentence and not len(model.bank):
            raise InvalidInputError(
                "snap_sentence needs the training sentences: give the training data "
                "(--sentence-bank DATA_DIR)"
            )
    extra = {**extra_info(src), "exported_from": str(Path(src).resolve()), "runtime": changes}
    save_policy(policy, dst, extra)
    return policy
