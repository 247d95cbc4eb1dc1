"""The trained models that ship inside the package (src/langpolicy/assets/): light to import,
so a user's script or the CLI can name them without loading torch."""

from __future__ import annotations

from pathlib import Path
from typing import Final

ASSETS: Final[Path] = Path(__file__).resolve().parent / "assets"
SHIPPED_POLICY: Final[Path] = ASSETS / "policy.safetensors"
"""The language-conditioned policy that `langpolicy run`, `demo` and `evaluate` use by default
(docs/model_card.md)."""
SHIPPED_DETECTOR: Final[Path] = ASSETS / "detector.safetensors"
"""The object detector whose candidates the policy reads by default (docs/detector.md)."""
SHIPPED_GROUNDER: Final[Path] = ASSETS / "grounder.safetensors"
"""The sentence grounder (docs/grounding.md)."""
