"""Process environment: settings scoped to a block, so langpolicy leaves `os.environ` as found.

Third-party packages write to the environment as they are imported or first used: MuJoCo
sets PYOPENGL_PLATFORM, gymnasium PYGAME_HIDE_SUPPORT_PROMPT, torch's inductor
TORCHINDUCTOR_CACHE_DIR. Each reads what it needs at that moment, so the block that imports
or loads them can put every variable back afterwards."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def preserved_environ(**defaults: str) -> Iterator[None]:
    """Inside the block, each of `defaults` is set unless the caller had set it; on leaving,
    `os.environ` is exactly what it was on entering (additions removed, changes undone).

    >>> import os
    >>> had = "LANGPOLICY_DOCTEST" in os.environ
    >>> with preserved_environ(LANGPOLICY_DOCTEST="1"):
    ...     os.environ["LANGPOLICY_DOCTEST"]
    '1'
    >>> ("LANGPOLICY_DOCTEST" in os.environ) == had
    True
    """
    before = dict(os.environ)
    for name, value in defaults.items():
        os.environ.setdefault(name, value)
    try:
        yield
    finally:
        for name in [n for n in os.environ if n not in before]:
            del os.environ[name]
        for name, value in before.items():
            if os.environ.get(name) != value:
                os.environ[name] = value
