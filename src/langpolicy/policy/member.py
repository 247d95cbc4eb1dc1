"""One trained policy from a file that holds it alone or as a member of an ensemble."""

from __future__ import annotations

from pathlib import Path
from typing import Final

from langpolicy.errors import InvalidInputError
from langpolicy.policy.base import PolicyModule
from langpolicy.policy.checkpoint import load_policy
from langpolicy.policy.ensemble import EnsemblePolicy

MEMBER_SEPARATOR: Final[str] = "#"


def load_member(spec: str | Path) -> PolicyModule:
    """One trained policy from `spec`: a policy file, or ``FILE#k`` for member k (0-based)
    of an ensemble file. A member keeps its own config, vocabulary and normalizer, and the
    ensemble's training sentences (its sentence bank)."""
    text = str(spec)
    path, sep, index = text.rpartition(MEMBER_SEPARATOR)
    if not sep or not index.isdigit():  # no "#k": the whole file
        path, index = text, ""
    policy = load_policy(path)
    if not index:
        if isinstance(policy, EnsemblePolicy):
            raise InvalidInputError(
                f"{path} is an ensemble of {len(policy.members)} policies; name one as "
                f"{path}{MEMBER_SEPARATOR}K, K in 0..{len(policy.members) - 1}"
            )
        return policy
    if not isinstance(policy, EnsemblePolicy):
        raise InvalidInputError(f"{path} is one policy, not an ensemble; drop '#{index}'")
    members = policy.policies()
    k = int(index)
    if k >= len(members):
        raise InvalidInputError(
            f"{path} has members 0..{len(members) - 1}, not {MEMBER_SEPARATOR}{k}"
        )
    return members[k]  # the ensemble's sentence bank is every member's
