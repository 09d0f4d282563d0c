"""Optional acceleration of the control step, behind one explicit switch.

Two backends compute the same quantities:

- ``"numpy"`` (the default, and the reference the tests compare against): numpy's public
  functions;
- ``"numba"`` (``pip install 'mjcbf[fast]'``): compiled functions for the small dense pieces of a
  3+ joint arm's step (thin SVD by one-sided Jacobi, dJ/dq, the eigenvalue rows, the QP's
  assembly and margins, phi^+ v, the SO(3) task error; :mod:`mjcbf.accel.numba_kernels`). Their
  answers agree with numpy's to rounding, not bit for bit.

The backend is chosen by :func:`set_backend` or the ``MJCBF_BACKEND`` environment variable
(read once, on first use), never by what happens to be installed. Objects choose their path when
they are built, so select the backend before building systems, barriers and filters.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from mjcbf.exceptions import MjcbfError

BACKENDS = ("numpy", "numba")
#: Smallest problem side (min(d, m): task rows, inputs) the numba backend is used for: on a
#: planar 2-joint arm numpy's calls cost about what the kernels' dispatch saves.
MIN_SIDE = 3
#: flags of the compiled QP assembly (``assemble_qp``): a row without input gradient, a
#: non-finite entry
UNREACHABLE, NOT_FINITE = 1, 2

_backend: str | None = None


class BackendError(MjcbfError, ValueError):
    """An unknown backend, or one whose package is not installed."""


def set_backend(name: str) -> None:
    """Select the backend for objects built from now on (it overrides ``MJCBF_BACKEND``).

    Args:
        name: ``"numpy"`` or ``"numba"`` (case and surrounding spaces ignored).

    Raises:
        BackendError: An unknown name, or ``"numba"`` without numba installed.
    """
    global _backend
    _backend = _checked(name, "set_backend")


def get_backend() -> str:
    """The selected backend.

    Returns:
        ``"numpy"`` or ``"numba"``: the one set by :func:`set_backend`, else the
        ``MJCBF_BACKEND`` environment variable's (read once), else ``"numpy"``.

    Raises:
        BackendError: ``MJCBF_BACKEND`` names an unknown backend, or numba without numba
            installed.
    """
    global _backend
    if _backend is None:
        _backend = _checked(os.environ.get("MJCBF_BACKEND", "numpy"), "MJCBF_BACKEND")
    return _backend


def _checked(name: str, where: str) -> str:
    value = str(name).strip().lower()
    if value not in BACKENDS:
        raise BackendError(f"{where}: unknown backend {name!r}; allowed: {list(BACKENDS)}")
    if value == "numba" and importlib.util.find_spec("numba") is None:
        raise BackendError(f"{where}: the numba backend needs numba: pip install 'mjcbf[fast]'")
    return value


def wanted(*sizes: int) -> bool:
    """Whether an object of these sizes (task rows, inputs) uses the compiled functions: the
    numba backend is selected and every size is at least :data:`MIN_SIDE`."""
    return min(sizes) >= MIN_SIDE and get_backend() == "numba"


def compiled() -> Any:
    """The numba backend's module of compiled functions (imported on first call)."""
    if "numba" not in sys.modules:  # numba reads its cache folder when it is imported
        os.environ.setdefault("NUMBA_CACHE_DIR", str(_numba_cache_dir()))
    from mjcbf.accel import numba_kernels

    return numba_kernels


def _numba_cache_dir() -> Path:
    """numba's compiled-function cache under the user's cache folder (as
    :func:`mjcbf.storage.cache.default_cache_dir`: $MJCBF_CACHE_DIR, $XDG_CACHE_HOME/mjcbf or
    ~/.cache/mjcbf), in a folder of its own made 0700: its pickles are code, never the
    package folder (read-only, or shared by every user of an installation)."""
    root = os.environ.get("MJCBF_CACHE_DIR") or str(
        Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mjcbf"
    )
    folder = Path(root) / "numba"
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError:
        pass  # numba then reports what it cannot write, and compiles without a cache
    return folder


def describe() -> str:
    """The backend in use, in words (for reports)."""
    if get_backend() == "numba":
        import numba

        return f"numba {numba.__version__}"
    return f"numpy {np.__version__}"


class SmallSvd:
    """Thin SVDs of (d, m) matrices of one shape through the numba kernel, LAPACK where it
    declines (a zero singular value, no convergence, non-finite entries).

    Calls return (U (d, k), s (k,) descending, Vt (k, m)), k = min(d, m), fresh arrays.
    """

    def __init__(self, d: int, m: int) -> None:
        self.d, self.m = d, m
        self.transposed = d < m  # Jacobi on the columns of the taller side
        rows, cols = (m, d) if self.transposed else (d, m)
        self._w = np.empty((rows, cols))
        self._v = np.empty((cols, cols))
        self._svd_into = compiled().svd_into

    def __call__(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = self._w
        k = w.shape[1]
        u, s, vt = np.empty(w.shape), np.empty(k), np.empty((k, k))
        if self.transposed:  # a^T = u s vt, so a = vt^T s u^T
            if not self._svd_into(a.T, u, s, vt, w, self._v):
                return _lapack_svd(a)
            return np.ascontiguousarray(vt.T), s, np.ascontiguousarray(u.T)
        if not self._svd_into(a, u, s, vt, w, self._v):
            return _lapack_svd(a)
        return u, s, vt


def _lapack_svd(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u, s, vt = np.linalg.svd(a, full_matrices=False)
    return u, s, vt
