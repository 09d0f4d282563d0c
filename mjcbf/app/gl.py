"""OpenGL for offscreen rendering: the backend, chosen where rendering starts.

``import mjcbf`` touches no environment variable. MuJoCo picks its GL backend when it is first
imported, from ``MUJOCO_GL`` (unset: GLFW, which needs a display). mjcbf respects a
``MUJOCO_GL`` the user set; when it is unset, the video renderer asks for EGL itself (headless,
Mesa's software renderer where there is no GPU) and falls back to MuJoCo's default.
"""

from __future__ import annotations

import contextlib
import gc
import os
import sys
import warnings
from typing import Any

import mujoco
import numpy as np

from mjcbf.exceptions import VideoUnavailable

#: Why MuJoCo's OpenGL backend could not be loaded (None when it loaded): then mujoco is
#: imported without rendering, runs still simulate and write their data, and a video request
#: raises VideoUnavailable with this reason.
GL_IMPORT_ERROR: str | None = None


def import_mujoco() -> None:
    """Import mujoco; if its GL backend fails to load (e.g. MUJOCO_GL=osmesa without libOSMesa:
    PyOpenGL raises AttributeError, which mujoco does not catch), import it without rendering.

    The command line calls this first (inside its error and Ctrl-C handling).
    """
    global GL_IMPORT_ERROR
    if "mujoco" in sys.modules:
        return
    try:
        import mujoco  # noqa: F401
    except Exception as exc:
        if "mujoco._structs" not in sys.modules:  # the bindings themselves are broken
            raise
        gl = os.environ.get("MUJOCO_GL")
        GL_IMPORT_ERROR = f"MUJOCO_GL={gl!r} cannot be loaded ({type(exc).__name__}: {exc})"
        os.environ["MUJOCO_GL"] = "disable"
        for name in [n for n in sys.modules if n == "OpenGL" or n.startswith("OpenGL.")]:
            del sys.modules[name]  # half-initialized by the failed backend
        import mujoco  # noqa: F401, F811


def _context_classes() -> list[tuple[str, Any]]:
    """GL context classes to try, in order: EGL first when MUJOCO_GL is unset (Linux)."""
    from mujoco.rendering.classic import gl_context

    default = getattr(gl_context, "GLContext", None)
    candidates: list[tuple[str, Any]] = []
    if not os.environ.get("MUJOCO_GL") and sys.platform.startswith("linux"):
        try:
            from mujoco.egl import GLContext as EglContext

            candidates.append(("egl", EglContext))
        except Exception:  # noqa: BLE001 - no libEGL, or PyOpenGL set to another platform
            pass
    if default is not None:
        candidates.append((os.environ.get("MUJOCO_GL") or "mujoco default", default))
    return candidates


_OPENED = [0]


def opened_gl_contexts() -> int:
    """How many GL contexts this process has opened: a process that holds (or held) one must
    not fork renderers (the GL driver's state does not survive a fork)."""
    return _OPENED[0]


def open_render_context(model: mujoco.MjModel, width: int, height: int) -> tuple[Any, Any]:
    """A current offscreen GL context of at least width x height and MuJoCo's render context
    on it, from the first backend that works; VideoUnavailable naming why none did."""
    failures: list[str] = []
    with _quiet_half_made_contexts(failures):
        found = _first_context(model, width, height, failures)
    if found is not None:
        return found
    reason = GL_IMPORT_ERROR or (
        f"MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}: " + "; ".join(failures or ["no backend"])
    )
    raise VideoUnavailable(
        f"offscreen rendering is unavailable ({reason}); install EGL (libegl1 and Mesa, "
        "MUJOCO_GL=egl) or OSMesa (MUJOCO_GL=osmesa), or pass --no-video to skip video"
    )


@contextlib.contextmanager
def _quiet_half_made_contexts(failures: list[str]):
    """A GL context class whose constructor failed (e.g. mujoco.osmesa without libOSMesa) still
    runs its ``__del__``, which fails again on the missing handle: Python would print that as
    "Exception ignored ... Traceback" after the clear error. Those are swallowed here."""
    previous = sys.unraisablehook

    def hook(unraisable: Any) -> None:
        if "GLContext" not in getattr(unraisable.object, "__qualname__", ""):
            previous(unraisable)

    sys.unraisablehook = hook
    try:
        yield
    finally:
        if failures:
            gc.collect()  # the failed contexts' __del__, while the hook is in place
        sys.unraisablehook = previous


def _first_context(
    model: mujoco.MjModel, width: int, height: int, failures: list[str]
) -> tuple[Any, Any] | None:
    for name, cls in _context_classes():
        with warnings.catch_warnings(record=True) as caught:  # GLFW warns before it fails
            warnings.simplefilter("always")
            ctx = None
            try:
                _OPENED[0] += 1
                ctx = cls(width, height)
                ctx.make_current()
                mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
                return ctx, mjr
            except Exception as exc:  # context creation fails with several types
                cause = str(caught[0].message) if caught else f"{type(exc).__name__}: {exc}"
                failures.append(f"{name}: {cause}")
                if ctx is not None:
                    with contextlib.suppress(Exception):
                        ctx.free()
    return None


class OffscreenRenderer:
    """mujoco.Renderer's offscreen path on a context from :func:`open_gl_context`."""

    def __init__(self, model: mujoco.MjModel, height: int, width: int, max_geom: int = 2000):
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        self.model, self.width, self.height = model, width, height
        self._gl, self._mjr = open_render_context(model, width, height)
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self.option = mujoco.MjvOption()
        self.camera = mujoco.MjvCamera()
        self._rect = mujoco.MjrRect(0, 0, width, height)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr)
        self._pixels = np.empty((height, width, 3), dtype=np.uint8)

    def update_scene(
        self, data: mujoco.MjData, camera: int = -1, keep_free_camera: bool = False
    ) -> None:
        """The scene of ``data`` seen from camera ``camera`` (-1: the free camera, MuJoCo's
        default unless ``keep_free_camera``: then as the caller set ``self.camera``)."""
        cam = self.camera
        if camera < 0:
            if not keep_free_camera:
                cam.type = mujoco.mjtCamera.mjCAMERA_FREE
                mujoco.mjv_defaultFreeCamera(self.model, cam)
        else:
            cam.type, cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, camera
        mujoco.mjv_updateScene(
            self.model, data, self.option, None, cam, mujoco.mjtCatBit.mjCAT_ALL, self.scene
        )

    def render(self) -> np.ndarray:
        """RGB pixels (height, width, 3) of the current scene (a new array)."""
        self.draw(0, self.width)
        return self.read()

    def draw(self, left: int, width: int) -> None:
        """Rasterize the current scene into the columns [left, left + width) of the buffer
        (a viewport of the full height); the scene may change for the next ``draw`` at once:
        GL takes what it needs at the call."""
        self._gl.make_current()
        mujoco.mjr_render(mujoco.MjrRect(left, 0, width, self.height), self.scene, self._mjr)

    def read(self) -> np.ndarray:
        """RGB pixels (height, width, 3) of the whole buffer, as drawn so far (a new array)."""
        self._gl.make_current()
        mujoco.mjr_readPixels(self._pixels, None, self._rect, self._mjr)
        return np.flipud(self._pixels).copy()

    def close(self) -> None:
        if self._gl is not None:
            with self._gl.as_current():
                self._mjr.free()
            self._gl.free()
            self._gl = None

    def __enter__(self) -> OffscreenRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
