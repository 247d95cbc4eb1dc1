"""sim layer.

MuJoCo picks its OpenGL backend from MUJOCO_GL when first imported: offscreen rendering on
the CPU needs Mesa's EGL, so the import happens here, once, with MUJOCO_GL defaulting to
"egl" for that moment only (the caller's environment is left as it was)."""

from langpolicy.environ import preserved_environ

with preserved_environ(MUJOCO_GL="egl"):
    import gymnasium as gymnasium
    import mujoco as mujoco
