"""Compiled calls into the libraries numpy and MuJoCo use: their results bit for bit, without
the per-call overhead of the Python wrappers (numba, optional, beside mjcbf.kernels).

The kernels of :mod:`mjcbf.kernels` do their own arithmetic, so their last bits differ from
numpy's; they are used where both sides of phi are 3 or more. A planar 2-joint arm (phi 2x2,
the paper's first case) keeps numpy's arithmetic exactly, because its shipped sweep's results
are compared byte for byte. On that arm most of a step was the wrappers around a few library
calls, not the calls. These functions make the same calls, with the same arguments, from
compiled code (mjcbf._exact_compiled):

- :class:`ExactSvd`: LAPACK's dgesdd as ``numpy.linalg.svd(a, full_matrices=False)`` calls it
  (a copied to column-major order, numpy's workspace size, the factors copied back); for
  2 x 2, dgesdd's own steps on its path for that shape (dgebrd, dbdsdc, dormbr), which skip
  its ten workspace queries and also give the values ``numpy.linalg.svd(a,
  compute_uv=False)`` computes;
- :func:`pinv_times`, :func:`pinv_times_tracking`: phi^+ v as ``pinv_from_svd(u, s, vt) @ v``
  (``numpy.linalg.pinv``'s arithmetic: reciprocals in plain floats, then cblas_dgemm and
  cblas_dgemv with the layouts and flags numpy.matmul passes), the second with the tracking
  controller's task velocity ``zdot_ref + kp (z_ref - z)`` in numpy's order of operations;
- ``one_row_two_inputs``: the safety filter's step for one row and two inputs (the margin
  through cblas_ddot, phi^T phi through cblas_dsyrk as numpy.matmul does, the projection in
  plain floats as ``active_set.project_2``);
- ``arm_site_state``: ``MujocoArm._prepare`` for a site's position rows (mj_kinematics,
  mj_comPos, mj_jacSite on the arm's scratch data, by the addresses its bindings give);
- ``arm_loop_step``: simulate()'s work around the filter for a kinematic arm tracking
  waypoints, one call a step (recording, mj_integratePos, the above and the tracking input;
  mjcbf.cases.arm.compiled_loop).

The linear algebra is used for phi with min(d, m) == 2 (the 2x2 arm; a 2-D task on more
joints), the arm's state for any site task without rotation rows, when the kernels are enabled
(``mjcbf.kernels.enabled()``) and the libraries export the calls under the names of the PyPI
wheels (numpy's scipy-openblas64, MuJoCo's C API). Each use is checked once against the numpy
path (each shape on seeded random matrices, some nearly singular; each arm on random states) and
left to numpy where one bit differs. ``tests/test_exact_kernels.py`` checks many more.
"""

from __future__ import annotations

import contextlib
import ctypes
from collections.abc import Iterator
from typing import Any

import numpy as np

from mjcbf import kernels
from mjcbf.linalg import PINV_RCOND, pinv_from_svd, singular_values, svd_thin

#: the library calls, as numpy's PyPI wheels (scipy-openblas64, 64-bit integers) name them:
#: (numpy's extension module that links them, symbol)
SYMBOLS = {
    "dgesdd": ("numpy.linalg._umath_linalg", "scipy_dgesdd_64_"),
    "dgemm": ("numpy._core._multiarray_umath", "scipy_cblas_dgemm64_"),
    "dgemv": ("numpy._core._multiarray_umath", "scipy_cblas_dgemv64_"),
    "ddot": ("numpy._core._multiarray_umath", "scipy_cblas_ddot64_"),
    "dsyrk": ("numpy._core._multiarray_umath", "scipy_cblas_dsyrk64_"),
    # MuJoCo's C API, from the library its Python bindings link
    "mj_kinematics": ("mujoco._functions", "mj_kinematics"),
    "mj_comPos": ("mujoco._functions", "mj_comPos"),
    "mj_jacSite": ("mujoco._functions", "mj_jacSite"),
    "mj_integratePos": ("mujoco._functions", "mj_integratePos"),
    # dgesdd's own steps on its path for small, near-square matrices (see svd_steps_into)
    "dgebrd": ("numpy.linalg._umath_linalg", "scipy_dgebrd_64_"),
    "dbdsdc": ("numpy.linalg._umath_linalg", "scipy_dbdsdc_64_"),
    "dormbr": ("numpy.linalg._umath_linalg", "scipy_dormbr_64_"),
}
#: ExactSvd's int block: dgesdd's integer and character arguments by position (characters as
#: their codes), then those of the routines its own steps call
SVD_INTS = (
    "d", "m", "lda", "ldu", "ldvt", "lwork", "info", "jobz", "lwork_rest", "one", "info2",
    "steps", "U", "I", "N", "Q", "L", "P", "R", "T",
)  # fmt: skip
#: dgesdd scales a matrix whose largest entry lies outside [sqrt(tiny) / eps, its inverse]
#: (~[6.7e-139, 1.5e138]); its own steps are taken only well inside, where it does not
SVD_STEPS_RANGE = (1e-130, 1e130)
#: one_row_two_inputs' answers (as mjcbf._exact_compiled numbers them)
INACTIVE, PROJECTED, GENERAL, NOT_HANDLED = 0, 1, 2, 3
#: arm_loop_step's answers: step i begun; not begun, the loop's Python step does it (a value
#: is not finite, or LAPACK failed); no step i (the run's end)
BEGUN, PYTHON_STEP, NO_STEP = 0, 1, 2
#: arm_loop_step's int header: what each leading entry of its ``ints`` holds: sizes; the
#: addresses of the arrays it reads and writes (the record, its buffers, the MuJoCo arrays);
#: positions of blocks in ``ints``, of buffers in the float buffer, of the signals' first
#: columns in a record row
LOOP_INTS = (
    "model", "n", "m", "d", "k", "waypoints", "done",
    "p_values", "rows", "width", "p_active", "p_status", "p_ws", "ws_size",
    "p_qpos", "nq", "p_qvel", "nv", "p_scratch_qpos", "p_jac", "p_site_xpos", "nsite",
    "site", "svd", "iwork", "iwork_len",
    "c_x", "c_qpos", "c_u", "c_u_ref", "c_z", "c_z_ref", "c_phi", "c_h", "c_time_us",
    "c_slack", "c_violation", "c_sigma",
    "w_x", "w_u_ref", "w_j", "w_z", "w_u", "w_s", "w_vt", "w_values", "w_kp", "w_targets",
    "w_ends", "w_zero", "w_scratch", "w_scratch_len", "w_work", "w_dt",
)  # fmt: skip
#: random matrices per shape in the check before a shape is used
CHECK_SAMPLES = 64

#: A run of fewer control steps, in a process that has not loaded these calls yet, keeps
#: numpy's wrappers (the same bits): loading numba costs ~0.8 s, the calls and the compiled
#: loop save ~15 us a step on the planar arm, so a short run would not win the load back.
#: See :func:`run_of`.
MIN_STEPS = 50_000

_deferred = False  # inside run_of() for a short run
_K: Any = None  # the compiled functions (a namespace), once made; False if they cannot be
_CHECKED: dict[tuple[int, int], bool] = {}


def _addresses() -> dict[str, int] | None:
    """The calls' addresses in the library numpy itself uses, or None where one is missing."""
    import importlib

    found = {}
    for module, symbol in SYMBOLS.values():
        try:
            lib = ctypes.CDLL(importlib.import_module(module).__file__)
            found[symbol] = ctypes.cast(getattr(lib, symbol), ctypes.c_void_p).value
        except (ImportError, OSError, AttributeError, TypeError):
            return None
    return found  # type: ignore[return-value]


def compiled() -> Any:
    """The compiled functions, or None where they cannot be used (no numba or kernels turned
    off, or numpy's library does not export the calls)."""
    global _K
    if _K is None:
        if not kernels.enabled():
            return None  # (not remembered: the kernels may be turned on again)
        addresses = _addresses()
        if addresses:
            import llvmlite.binding as llvm

            for symbol, address in addresses.items():  # the names the compiled code (and its
                llvm.add_symbol(symbol, address)  # cache) links against
            from mjcbf import _exact_compiled

            _K = _exact_compiled
        else:
            _K = False
    return _K or None


def available() -> bool:
    """Whether the compiled calls are used by objects built now: ``mjcbf.kernels.enabled()``,
    the calls found, and not a short run's objects (:func:`run_of`)."""
    return not _deferred and kernels.enabled() and compiled() is not None


def deferred() -> bool:
    """Whether objects built now are a short run's (:func:`run_of`): they keep numpy's path
    without loading numba."""
    return _deferred


@contextlib.contextmanager
def run_of(steps: int) -> Iterator[None]:
    """Objects built inside are for one run of ``steps`` control steps. A run shorter than
    MIN_STEPS keeps numpy's wrappers unless these calls are loaded in this process already
    (:func:`preload`: a sweep's workers and the bench do), so a single short ``mjcbf run`` does
    not spend ~0.8 s loading numba to save a few milliseconds."""
    global _deferred
    before = _deferred
    _deferred = steps < MIN_STEPS and not _K
    try:
        yield
    finally:
        _deferred = before


def preload() -> bool:
    """Load the compiled calls now, for a process that will make many runs (then short runs
    use them too); whether they are available."""
    return kernels.enabled() and compiled() is not None


def usable(d: int, m: int) -> bool:
    """Whether phi of shape (d, m) goes through these functions: min(d, m) == 2, the
    functions available, and this shape's check against numpy passed."""
    if min(d, m) != 2 or not available():
        return False
    if (d, m) not in _CHECKED:
        _CHECKED[(d, m)] = _agrees_with_numpy(d, m)
    return _CHECKED[(d, m)]


class ExactSvd:
    """Thin SVDs of (d, m) matrices of one shape, ``mjcbf.linalg.svd_thin`` bit for bit:
    (U (d, k), s (k,) descending, Vt (k, m)), fresh arrays each call. A non-finite matrix, or
    one LAPACK does not converge on, goes through numpy (which raises LinAlgError). For 2 x 2
    matrices dgesdd's own steps are made instead of the call (``svd_steps_into``: the same
    routines, without its workspace queries), which also give the values alone."""

    def __init__(self, d: int, m: int) -> None:
        k = min(d, m)
        self.d, self.m, self.k = d, m, k
        self._f = compiled().svd_steps_into
        # lwork -1 asks for numpy's workspace size; numpy takes the query's answer as it is.
        # dgesdd's own steps where it takes path 5 (d >= m, d < int(m * 11 / 6): a 2 x 2 phi)
        named = {"d": d, "m": m, "lda": d, "ldu": d, "ldvt": k, "lwork": -1, "info": 0,
                 "jobz": ord("S"), "lwork_rest": 0, "one": 1, "info2": 0,
                 "steps": int(m <= d < int(m * 11.0 / 6.0)),
                 **{c: ord(c) for c in "UINQLPRT"}}  # fmt: skip
        self._ints = np.array([named[name] for name in SVD_INTS], dtype=np.int64)
        self._iwork = np.zeros(8 * k, dtype=np.int64)
        self._scratch = np.zeros(d * m + d * k + k * m + 1)
        compiled().svd_into(np.eye(d, m), self._scratch, self._iwork, self._ints, *self._empty())
        lwork = int(self._scratch[-1])
        self._ints[5], self._ints[8] = lwork, lwork - 3 * k
        # a, u, vt (column-major), dgesdd's workspace, then the singular values alone
        self._scratch = np.zeros(d * m + d * k + k * m + lwork + 9 * k)
        #: the last matrix's singular values as dgesdd('N') gives them (numpy's svd without
        #: vectors), where dgesdd's own steps were taken; NaN otherwise
        self.values = np.full(k, np.nan)

    def _empty(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.empty((self.d, self.k)), np.empty(self.k), np.empty((self.k, self.m))

    def __call__(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        u, s, vt = self._empty()
        if self._f(a, self._scratch, self._iwork, self._ints, u, s, vt, self.values) != 0:
            return svd_thin(a)
        return u, s, vt


def pinv_times(u: np.ndarray, s: np.ndarray, vt: np.ndarray, v: np.ndarray) -> np.ndarray:
    """phi^+ v (m,) from ``svd_thin``'s factors, as ``pinv_from_svd(u, s, vt) @ v``."""
    return compiled().pinv_times(u, s, vt, v, PINV_RCOND)


def pinv_times_tracking(
    u: np.ndarray,
    s: np.ndarray,
    vt: np.ndarray,
    zdot_ref: np.ndarray,
    kp: np.ndarray,
    z_ref: np.ndarray,
    z: np.ndarray,
) -> np.ndarray:
    """phi^+ (zdot_ref + kp (z_ref - z)) (m,): the tracking controller's input where the task
    error is the plain difference, as ``pinv_from_svd(u, s, vt) @ (zdot_ref + kp * (z_ref -
    z))``."""
    return compiled().pinv_times_tracking(u, s, vt, zdot_ref, kp, z_ref, z, PINV_RCOND)


def _agrees_with_numpy(d: int, m: int) -> bool:
    """The compiled SVD, phi^+ v, the tracking input and the filter's products equal numpy's,
    bit for bit, on CHECK_SAMPLES seeded matrices of shape (d, m) over eight decades, every
    fourth with two nearly equal rows."""
    rng = np.random.default_rng(20261216)
    svd = ExactSvd(d, m)
    for i in range(CHECK_SAMPLES):
        a = rng.standard_normal((d, m)) * 10.0 ** rng.uniform(-4, 4)
        if i % 4 == 0:
            a[1] = a[0] * (1 + 1e-9 * rng.standard_normal(m))
        v, zdot_ref, kp, z_ref, z = rng.standard_normal((5, d))
        ours, theirs = svd(a), svd_thin(a)
        if not all(np.array_equal(x, y) for x, y in zip(ours, theirs, strict=True)):
            return False
        values = svd.values  # dgesdd('N')'s, where its own steps gave them
        if not np.isnan(values).any() and not np.array_equal(values, singular_values(a)):
            return False
        if not np.array_equal(pinv_times(*ours, v), pinv_from_svd(*theirs) @ v):
            return False
        tracking = pinv_from_svd(*theirs) @ (zdot_ref + kp * (z_ref - z))
        if not np.array_equal(pinv_times_tracking(*ours, zdot_ref, kp, z_ref, z), tracking):
            return False
        # the filter's products: a row times v, phi^T phi
        row, w = rng.standard_normal((1, m)), rng.standard_normal(m)
        if compiled().dot(row[0], w) != float((row @ w)[0]):
            return False
        gram = np.empty((m, m))
        compiled().gram(a, gram)
        if not np.array_equal(gram, a.T @ a):
            return False
    return True
