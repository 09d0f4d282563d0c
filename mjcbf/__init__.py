"""mjcbf: task-space singularity avoidance with control barrier functions on MuJoCo models."""

import os as _os

# Offscreen rendering without a display: choose EGL unless the user picked a backend.
_os.environ.setdefault("MUJOCO_GL", "egl")

#: Why MuJoCo's OpenGL backend could not be loaded (None when it loaded): then mujoco is
#: imported without rendering, runs still simulate and write their data, and a video request
#: raises render.VideoUnavailable with this reason.
GL_IMPORT_ERROR: str | None = None


def import_mujoco() -> None:
    """Import mujoco; if its GL backend fails to load (e.g. MUJOCO_GL=osmesa without libOSMesa:
    PyOpenGL raises AttributeError, which mujoco does not catch), import it without rendering.

    The command line calls this first (inside its error and Ctrl-C handling); importing mjcbf
    itself stays light.
    """
    global GL_IMPORT_ERROR
    try:
        import mujoco  # noqa: F401
    except Exception as exc:
        import sys

        if "mujoco._structs" not in sys.modules:  # the bindings themselves are broken
            raise
        gl = _os.environ.get("MUJOCO_GL")
        GL_IMPORT_ERROR = f"MUJOCO_GL={gl!r} cannot be loaded ({type(exc).__name__}: {exc})"
        _os.environ["MUJOCO_GL"] = "disable"
        for name in [n for n in sys.modules if n == "OpenGL" or n.startswith("OpenGL.")]:
            del sys.modules[name]  # half-initialized by the failed backend
        import mujoco  # noqa: F401, F811


__version__ = "0.1.0"
