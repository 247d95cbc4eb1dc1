"""langpolicy: language-conditioned imitation learning for robot manipulation."""

__version__ = "0.1.0"
