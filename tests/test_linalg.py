"""mjcbf.systems.linalg against numpy's own functions, with tolerances (bits differ across CPUs
and BLAS builds)."""

from __future__ import annotations

import numpy as np

from mjcbf.systems import linalg


def _matrices(n: int = 500):
    rng = np.random.default_rng(0)
    for t in range(n):
        d, m = rng.integers(1, 8, 2)
        a = rng.normal(size=(d, m)) * 10.0 ** rng.uniform(-6, 6)
        if t % 3 == 0 and m > 1:
            a[:, 0] = 2.0 * a[:, 1]  # rank deficient
        if t % 5 == 0:
            a[:, -1] = 0.0
        yield a


def test_pinv_from_svd_is_numpys_pinv() -> None:
    for a in _matrices():
        scale = np.abs(a).max() or 1.0
        want = np.linalg.pinv(a)
        got = linalg.pinv_from_svd(*linalg.svd_thin(a))
        # rank-deficient matrices: the pseudo-inverse of the numerically kept part
        np.testing.assert_allclose(got * scale, want * scale, rtol=1e-6, atol=1e-6)


def test_singular_values_of_a_stack() -> None:
    mats = np.random.default_rng(1).normal(size=(20, 3, 4))
    s = linalg.singular_values(mats)
    assert s.shape == (20, 3)
    for a, row in zip(mats, s, strict=True):
        np.testing.assert_allclose(row, np.linalg.svd(a, compute_uv=False), rtol=1e-12)


def test_all_finite() -> None:
    assert linalg.all_finite(np.ones(3))
    assert not linalg.all_finite(np.array([1.0, np.nan]))
    assert not linalg.all_finite(np.array([np.inf, -np.inf]))
    assert linalg.all_finite(np.full(3, 1e308))  # the sum overflows, the entries do not
