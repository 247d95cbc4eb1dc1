"""The compiled GRU recurrence (gru_kernel.c): built with the system C compiler on first
use, cached, loaded with ctypes; None where no compiler is found (langpolicy.policy.gru
then trains with nn.GRU, with a warning)."""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import warnings
from functools import cache
from importlib import resources
from pathlib import Path

FLAGS = ("-O3", "-march=native", "-ffast-math", "-fopenmp-simd", "-fPIC")
"""Compile flags: -ffast-math with -fopenmp-simd lets gcc call glibc's vector expf (libmvec)."""
LINK_FLAGS = ("-shared",)
"""Link flags, apart from FLAGS: -ffast-math at the link step would add crtfastmath.o, whose
constructor switches the whole process to flush-to-zero when the library is loaded (every
subnormal float of numpy, torch and MuJoCo becomes 0)."""
DISABLE_ENV = "LANGPOLICY_NATIVE"
"""Set to 0 to do without the kernel (the controller GRU then trains with nn.GRU)."""
CACHE_ENV = "LANGPOLICY_CACHE_DIR"
"""Where the compiled library is kept (default ~/.cache/langpolicy)."""

FLOAT_P = ctypes.POINTER(ctypes.c_float)


def cache_dir() -> Path:
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "langpolicy")


def _compiler() -> str | None:
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return name
    return None


def _build(source: bytes, compiler: str) -> Path:
    """Compile once per source, flags, compiler and machine; written atomically."""
    version = subprocess.run(
        [compiler, "--version"], capture_output=True, text=True, check=False
    ).stdout
    key = hashlib.sha256(
        b"\0".join(
            [
                source,
                " ".join((*FLAGS, "|", *LINK_FLAGS)).encode(),
                version.encode(),
                platform.machine().encode(),
            ]
        )
    ).hexdigest()[:16]
    target = cache_dir() / f"gru_kernel-{key}.so"
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        src = Path(tmp) / "gru_kernel.c"
        src.write_bytes(source)
        obj, lib = Path(tmp) / "gru_kernel.o", Path(tmp) / "gru_kernel.so"
        for cmd in (
            [compiler, *FLAGS, "-c", "-o", str(obj), str(src)],
            [compiler, *LINK_FLAGS, "-o", str(lib), str(obj), "-lm", *_vector_maths(compiler)],
        ):
            done = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if done.returncode != 0:
                raise OSError(f"{compiler} failed on gru_kernel.c: {done.stderr.strip()[-2000:]}")
        os.replace(lib, target)  # concurrent builders each write a whole file
    return target


def _vector_maths(compiler: str) -> list[str]:
    """["-lmvec"] where the compiler links glibc's vector maths, else []."""
    with tempfile.TemporaryDirectory() as tmp:
        probe = Path(tmp) / "probe.c"
        probe.write_text("int main(void) { return 0; }\n")
        done = subprocess.run(
            [compiler, str(probe), "-o", str(Path(tmp) / "probe"), "-lmvec"],
            capture_output=True,
            check=False,
        )
    return ["-lmvec"] if done.returncode == 0 else []


@cache
def kernel() -> ctypes.CDLL | None:
    """The loaded library with gru_forward / gru_backward, or None (disabled, or no
    compiler, or the source unreadable, or the build or the load failed: then one warning
    says why; cached, so a process warns once)."""
    if os.environ.get(DISABLE_ENV, "1") == "0":
        return None
    compiler = _compiler()
    if compiler is None:
        _fall_back("no C compiler found")
        return None
    try:
        source = resources.files("langpolicy.policy").joinpath("gru_kernel.c").read_bytes()
        lib = ctypes.CDLL(str(_build(source, compiler)))
        ints = [ctypes.c_int] * 3
        lib.gru_forward.argtypes = [*ints, *([FLOAT_P] * 8)]
        lib.gru_backward.argtypes = [*ints, *([FLOAT_P] * 11)]
        lib.gru_forward.restype = lib.gru_backward.restype = ctypes.c_int
    except (OSError, AttributeError, subprocess.SubprocessError) as err:
        _fall_back(f"the compiled GRU is unavailable ({err})")
        return None
    return lib


def _fall_back(why: str) -> None:
    warnings.warn(
        f"{why}: the controller GRU trains with nn.GRU",
        RuntimeWarning,
        stacklevel=3,
    )
