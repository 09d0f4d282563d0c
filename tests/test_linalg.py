"""mjcbf.linalg: numpy's LAPACK calls without the wrappers, bit for bit what numpy returns.

The shipped sweeps' results are compared byte for byte across versions; the loop's nominal
pseudo-inverse and recorded sigma_min go through these functions, so exact equality is the
contract (a numpy release that changed it would fail here first).
"""

from __future__ import annotations

import numpy as np
import pytest

from mjcbf import linalg


def _matrices(n: int = 3000):
    rng = np.random.default_rng(0)
    for t in range(n):
        d, m = rng.integers(1, 8, 2)
        a = rng.normal(size=(d, m)) * 10.0 ** rng.uniform(-8, 8)
        if t % 3 == 0 and m > 1:
            a[:, 0] = 2.0 * a[:, 1]  # rank deficient
        if t % 5 == 0:
            a[:, -1] = 0.0
        if t % 7 == 0:
            a = a[:, ::-1]  # not contiguous
        yield a


def test_svd_pinv_and_singular_values_are_numpys_bit_for_bit() -> None:
    for a in _matrices():
        for mine, ref in zip(
            linalg.svd_thin(a), np.linalg.svd(a, full_matrices=False), strict=True
        ):
            np.testing.assert_array_equal(mine, ref)
        np.testing.assert_array_equal(linalg.singular_values(a), np.linalg.svd(a, compute_uv=False))
        np.testing.assert_array_equal(linalg.pinv(a), np.linalg.pinv(a))


def _outcome(f, a):
    try:
        out = f(a)
    except np.linalg.LinAlgError:
        return "LinAlgError"
    return [np.asarray(x) for x in (out if isinstance(out, tuple) else (out,))]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_matrices_behave_as_in_numpy(bad) -> None:
    a = np.array([[1.0, bad], [0.0, 1.0]])
    pairs = [
        (linalg.svd_thin, lambda a: tuple(np.linalg.svd(a, full_matrices=False))),
        (linalg.singular_values, lambda a: np.linalg.svd(a, compute_uv=False)),
        (linalg.pinv, np.linalg.pinv),
    ]
    for mine, ref in pairs:
        got, want = _outcome(mine, a), _outcome(ref, a)
        if isinstance(want, str):
            assert got == want
        else:
            for x, y in zip(got, want, strict=True):
                np.testing.assert_array_equal(x, y)
