"""langpolicy: language-conditioned imitation learning for robot manipulation."""

import os

# Offscreen rendering on the CPU (Mesa EGL); must be set before MuJoCo is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
