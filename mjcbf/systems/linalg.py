"""Small dense linear algebra the control loop shares: numpy's public functions only.

One way to compute each quantity: the thin SVD and the singular values are numpy's
(``numpy.linalg.svd``), the pseudo-inverse is formed from that SVD with numpy.linalg.pinv's
default cutoff. Results are compared with tolerances, never by bits (they differ across CPUs
and BLAS builds).
"""

from __future__ import annotations

import math

import numpy as np

#: numpy.linalg.pinv's default cutoff, relative to the largest singular value
PINV_RCOND = 1e-15

#: arrays up to this size are summed in Python floats (cheaper than numpy's reduction call on a
#: few entries); larger ones by numpy
SMALL_SUM = 64


def entries_sum(a: np.ndarray) -> float:
    """The sum of a's entries (in any order: only its finiteness is used)."""
    return sum(a.ravel().tolist()) if a.size <= SMALL_SUM else float(a.sum())


def all_finite(a: np.ndarray) -> bool:
    """No inf or NaN in ``a``: one sum first, the exact check only when the sum is not finite
    (inf - inf, or finite entries whose sum overflows)."""
    return math.isfinite(entries_sum(a)) or bool(np.isfinite(a).all())


def svd_thin(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(U (d, k), s (k,) descending, Vt (k, m)) of a (d, m) matrix, k = min(d, m)."""
    u, s, vt = np.linalg.svd(a, full_matrices=False)
    return u, s, vt


def singular_values(a: np.ndarray) -> np.ndarray:
    """Singular values (..., k), descending, of one matrix or a stack of them."""
    return np.linalg.svd(a, compute_uv=False)


def pinv_from_svd(u: np.ndarray, s: np.ndarray, vt: np.ndarray) -> np.ndarray:
    """The Moore-Penrose pseudo-inverse (m, d) from ``svd_thin``'s factors, singular values
    below ``PINV_RCOND`` times the largest taken as zero (numpy.linalg.pinv's default)."""
    cutoff = PINV_RCOND * float(s[0]) if s.size else 0.0
    inv = np.zeros_like(s)
    np.divide(1.0, s, out=inv, where=s > cutoff)
    return vt.T @ (inv[:, np.newaxis] * u.T)
