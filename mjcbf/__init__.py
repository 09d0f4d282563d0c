"""mjcbf: task-space singularity avoidance with control barrier functions on MuJoCo models."""

import os as _os

# Offscreen rendering without a display: choose EGL unless the user picked a backend.
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
