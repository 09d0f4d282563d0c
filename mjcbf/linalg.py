"""Small dense linear algebra for the control loop: numpy's own LAPACK calls, without its
wrappers' per-call overhead.

``numpy.linalg.svd`` and ``pinv`` spend most of their time on a 6x6 matrix in Python checks
around one LAPACK call (dgesdd). These functions call the same gufuncs numpy's wrappers call,
and do exactly the same arithmetic afterwards, so every result is bit for bit what numpy returns
(``tests/test_linalg.py`` checks it); a non-finite matrix goes through numpy's wrappers, which
raise ``LinAlgError`` as before. Where a numpy release no longer has these private gufuncs, the
public functions are used (same results, slower).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

_SVD_THIN: Any = None  # u, s, vt with full_matrices=False
_SVD_VALUES: Any = None
try:  # numpy.linalg._umath_linalg in numpy 1.x and 2.x
    from numpy.linalg import _umath_linalg

    _SVD_THIN, _SVD_VALUES = _umath_linalg.svd_s, _umath_linalg.svd
except (ImportError, AttributeError):  # pragma: no cover - depends on numpy's internals
    pass

#: numpy.linalg.pinv's default cutoff, relative to the largest singular value
PINV_RCOND = 1e-15


#: arrays up to this size are summed in Python floats (a list's sum of a few floats costs a
#: quarter of numpy's reduction call); larger ones by numpy
SMALL_SUM = 64


def entries_sum(a: np.ndarray) -> float:
    """The sum of a's entries (in any order: only its finiteness is used)."""
    return sum(a.ravel().tolist()) if a.size <= SMALL_SUM else float(a.sum())


def _finite(a: np.ndarray) -> bool:
    """Every entry finite (a huge but finite sum counts as not: numpy's path decides then)."""
    return math.isfinite(entries_sum(a))


def all_finite(a: np.ndarray) -> bool:
    """No inf or NaN in a: one sum first, the exact check only when the sum is not finite
    (inf - inf, or finite entries whose sum overflows)."""
    return math.isfinite(entries_sum(a)) or bool(np.isfinite(a).all())


def svd_thin(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(U (d, k), s (k,) descending, Vt (k, m)) of a float (d, m) matrix, k = min(d, m):
    ``numpy.linalg.svd(a, full_matrices=False)`` bit for bit."""
    if _SVD_THIN is None or not _finite(a):
        return tuple(np.linalg.svd(a, full_matrices=False))  # type: ignore[return-value]
    return _SVD_THIN(a, signature="d->ddd")


def singular_values(a: np.ndarray) -> np.ndarray:
    """Singular values (k,), descending: ``numpy.linalg.svd(a, compute_uv=False)`` bit for
    bit (LAPACK computes them without the vectors, so they may differ from ``svd_thin``'s in
    the last bits)."""
    if _SVD_VALUES is None or not _finite(a):
        return np.linalg.svd(a, compute_uv=False)
    return _SVD_VALUES(a, signature="d->d")


def pinv_from_svd(u: np.ndarray, s: np.ndarray, vt: np.ndarray) -> np.ndarray:
    """The Moore-Penrose pseudo-inverse (m, d) from ``svd_thin``'s factors: the arithmetic of
    ``numpy.linalg.pinv`` (default cutoff), so ``pinv_from_svd(*svd_thin(a)) ==
    numpy.linalg.pinv(a)`` exactly."""
    if s.size and s[-1] > PINV_RCOND * s[0]:  # s descending: every value above the cutoff
        inv = 1.0 / s
    else:
        inv = s.copy()
        cutoff = PINV_RCOND * float(s.max()) if s.size else 0.0
        large = inv > cutoff
        np.divide(1, inv, where=large, out=inv)
        inv[~large] = 0
    return np.matmul(vt.T, np.multiply(inv[:, np.newaxis], u.T))


def pinv(a: np.ndarray) -> np.ndarray:
    """``numpy.linalg.pinv(a)`` (default cutoff), bit for bit."""
    return pinv_from_svd(*svd_thin(a))
