"""Which torch device a command runs on: cpu, cuda, or auto (cuda where present)."""

from __future__ import annotations

from typing import Final, TypeVar

import torch

from langpolicy.errors import LangPolicyError, unknown

DEVICES: Final[tuple[str, ...]] = ("cpu", "cuda", "auto")


class DeviceError(LangPolicyError):
    """The device asked for is not available on this machine."""


def available_devices() -> list[str]:
    """The devices this machine can run on ("cpu", and "cuda" where torch sees a GPU)."""
    return ["cpu", "cuda"] if torch.cuda.is_available() else ["cpu"]


def resolve_device(name: str) -> torch.device:
    """torch.device for --device NAME; DeviceError, listing what is available, for cuda on
    a machine without CUDA (rather than torch's error deep inside the first step)."""
    if name not in DEVICES:
        raise unknown("device", name, DEVICES)
    have = available_devices()
    if name == "auto":
        return torch.device(have[-1])
    if name not in have:
        build = f"CUDA {torch.version.cuda}" if torch.version.cuda else "a CPU-only build"
        raise DeviceError(
            f"--device {name}: no CUDA device here (torch {torch.__version__}, {build}); "
            f"available: {', '.join(have)} (or auto)"
        )
    return torch.device(name)


P = TypeVar("P", bound=torch.nn.Module)


def policy_on(policy: P, name: str) -> P:
    """`policy` moved to --device NAME for acting (evaluate, run). On CUDA only the paper's
    policy (LanguagePolicy and its subclasses) acts; an ensemble is refused, by name."""
    from langpolicy.policy.model import LanguagePolicy

    device = resolve_device(name)
    if device.type == "cpu":
        return policy
    if not isinstance(policy, LanguagePolicy):
        raise DeviceError(
            f"--device {name}: a {type(policy).__name__} acts on the CPU only; "
            "use --device cpu for it"
        )
    return policy.to(device)
