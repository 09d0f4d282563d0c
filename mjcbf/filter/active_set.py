"""Exact answers to the filter's small QPs from a certified guess of the active set.

Problem form (as in ``mjcbf.qp``):
``min 1/2 x^T H x + g^T x  s.t.  C x >= l,  lb <= x <= ub``, with H positive definite. Bounds
are rows too here: ``A = [C; I; -I]``, ``b = [l; lb; -ub]`` (finite bounds only). For a guess
W of the rows that hold with equality at the optimum, the candidate is
the solution of one linear KKT system::

    [ H    -A_W^T ] [ x   ]   [ -g  ]
    [ A_W   0     ] [ lam ] = [ b_W ]

and it is the optimum exactly when every row holds (A x >= b) and every multiplier is
non-negative (lam >= 0): the KKT conditions, necessary and sufficient for a strictly convex QP.
Both are checked on every candidate, so an answer is never a guess, only the way to it is.

The guesses: the previous answer's active set first (it rarely changes between control steps),
then up to ``max_guesses - 1`` primal-dual active-set updates (keep the rows with lam > 0, add
the rows the candidate violates). A QP none of them certifies goes to the fallback solver
(ProxSuite by default), whose answer seeds the next step's guess. On the shipped needle scenario
all 514 solver-calling steps are certified at the first guess; each costs one 8x8 LU solve
(LAPACK dgesv) and a few array operations (~13 us) instead of ProxSuite's iterations (~25 us).
One row without bounds (the 2-link arm) needs no guess: the filter projects in closed form
(``project_onto_row``) before it builds a QP at all.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.linalg import lapack

from mjcbf.qp import INF, QpSolution, QpSolver


def project_2_floats(
    h00: float,
    h01: float,
    h10: float,
    h11: float,
    v0: float,
    v1: float,
    a0: float,
    a1: float,
    gap: float,
) -> tuple[float, float] | None:
    """:func:`project_onto_row` for two inputs, in plain floats, for a violated row.

    Args:
        h00: ``H[0, 0]``.
        h01: ``H[0, 1]``.
        h10: ``H[1, 0]``.
        h11: ``H[1, 1]``.
        v0: ``v[0]``.
        v1: ``v[1]``.
        a0: ``a[0]``.
        a1: ``a[1]``.
        gap: ``b - a.v``, > 0 (the row is violated at v).

    Returns:
        ``(u0, u1)``, or None where H is not positive definite along a or the answer is not
        finite.
    """
    det = h00 * h11 - h01 * h10
    if not (det > 0.0 and h00 > 0.0):  # not positive definite (or NaN)
        return None
    w0, w1 = (h11 * a0 - h01 * a1) / det, (h00 * a1 - h10 * a0) / det  # H^-1 a
    aw = a0 * w0 + a1 * w1
    if not (aw > 0.0 and math.isfinite(aw)):
        return None
    k = gap / aw
    u0, u1 = v0 + k * w0, v1 + k * w1
    return (u0, u1) if math.isfinite(u0 + u1) else None


def _project_2(H: np.ndarray, v0: float, v1: float, a: np.ndarray, b: float) -> np.ndarray | None:
    """:func:`project_onto_row` for two inputs with ``v = (v0, v1)`` as floats: u (2,) (v
    itself where the row holds), or None where the row or the answer is not finite or H is
    not positive definite along a."""
    (h00, h01), (h10, h11) = H.tolist()
    a0, a1 = a.tolist()
    gap = b - (a0 * v0 + a1 * v1)
    if not gap > 0.0:
        return np.array((v0, v1)) if gap <= 0.0 else None  # NaN gap: None
    u = project_2_floats(h00, h01, h10, h11, v0, v1, a0, a1, gap)
    return None if u is None else np.array(u)


def project_onto_row(H: np.ndarray, v: np.ndarray, a: np.ndarray, b: float) -> np.ndarray | None:
    """The closest input to v in the metric H that meets one row::

        argmin_u (u - v)^T H (u - v)  s.t.  a.u >= b,  i.e.
        u = v + max(0, b - a.v) / (a.H^-1 a) H^-1 a

    Plain float arithmetic for two inputs (numpy's small-array calls cost about 1 us each),
    LAPACK otherwise.

    Args:
        H: The metric (m, m), symmetric positive definite.
        v: The point to project (m,).
        a: The row (m,).
        b: Its bound.

    Returns:
        u (m,) (a copy of v where the row holds), or None where H is not positive definite
        along a, or the row or the answer is not finite.
    """
    if v.shape[0] == 2:
        v0, v1 = v.tolist()
        return _project_2(H, v0, v1, a, b)
    gap = b - float(a @ v)
    if not gap > 0.0:
        return v.copy() if gap <= 0.0 else None
    w, info = lapack.dposv(H, a)[1:]
    aw = float(a @ w)
    if info != 0 or not (aw > 0.0 and math.isfinite(aw)):
        return None
    u = v + (gap / aw) * w
    return u if math.isfinite(float(u.sum())) else None


def minimize_one_row(H: np.ndarray, g: np.ndarray, c: np.ndarray, l: float) -> np.ndarray | None:
    """The QP form of :func:`project_onto_row`: ``argmin_x 1/2 x^T H x + g^T x  s.t.  c.x >= l``.

    Args:
        H: Cost matrix (n, n), symmetric positive definite.
        g: Linear cost (n,).
        c: The row (n,).
        l: Its bound.

    Returns:
        x (n,), or None where H is not positive definite or the answer is not finite.
    """
    if g.shape[0] == 2:
        (h00, h01), (h10, h11) = H.tolist()
        g0, g1 = g.tolist()
        det = h00 * h11 - h01 * h10
        if not (det > 0.0 and h00 > 0.0):  # not positive definite (or NaN)
            return None
        # v = -H^-1 g
        return _project_2(H, (h01 * g1 - h11 * g0) / det, (h10 * g0 - h00 * g1) / det, c, l)
    v, info = lapack.dposv(H, -g)[1:]
    if info != 0:
        return None
    return project_onto_row(H, v, c, l)


class ActiveSetGuess:
    """Certified active-set guesses for QPs of one fixed shape (n variables, n_rows rows).

    H must be positive definite (the filter's QPs are, by their regularization): only then are
    the KKT conditions sufficient.

    Layout, chosen so that a guess costs a handful of array operations (each ~1 us here):
    the constraints are kept as ``A_aug = [A, -b]``, so the margins of all of them are one
    product ``A_aug @ [x; 1]``; the KKT system carries that 1 as an extra unknown t (equation
    t = 1), which makes its right-hand side a constant::

        [ H     g   -A_W^T ] [ x   ]   [ 0 ]
        [ 0     1    0     ] [ t   ] = [ 1 ]
        [ A_W  -b_W  0     ] [ lam ]   [ 0 ]

    Args:
        n: Number of variables.
        n_rows: Number of inequality rows.
        max_guesses: Guesses per QP: the remembered active set, then primal-dual updates.
            Default 3.
        tolerance: Relative to ``max(1, max|g|, the largest row demand)`` (the normalized
            filter QPs are O(1)): a row holds if ``A x >= b - tol``, a multiplier counts as
            non-negative if ``lam >= -tol``. Default 1e-11.

    Attributes:
        H: The cost matrix where this solver keeps it (n, n): a caller that builds its problem
            in it (and passes it) saves a copy.
        C: The rows' variable part where this solver keeps it (n_rows, n), likewise.
        certified: QPs answered here.
    """

    def __init__(self, n: int, n_rows: int, max_guesses: int = 3, tolerance: float = 1e-11) -> None:
        self.n, self.n_rows = n, n_rows
        self.max_guesses = max_guesses
        self.tolerance = tolerance
        self._bounds_key: object = None  # the bounds the constraint rows were written for
        # The constraint rows [A | -b]: the n_rows rows of C, then one per finite bound (at most
        # 2 n); only the first _p are in use (see _set_bounds).
        self._store = np.zeros((n_rows + 2 * n, n + 1))
        self._p = n_rows
        self._A = self._store[:n_rows]
        self._rows: np.ndarray | None = None  # last certified active set (indices), or None
        # One KKT matrix for every guess size w: its leading (n + 1 + w) block, with the
        # constant right-hand side e_n.
        self._K = np.zeros((2 * n + 1, 2 * n + 1))
        self._K[n, n] = 1.0
        self._rhs = np.zeros(2 * n + 1)
        self._rhs[n] = 1.0
        # The cost matrix and the rows' variable part where this solver keeps them. A caller
        # that builds its problem in these arrays (and passes them) saves their copies.
        self.H = self._K[:n, :n]
        self.C = self._store[:n_rows, :n]
        self.certified = 0  # QPs answered here

    def _set_bounds(self, lb: np.ndarray | None, ub: np.ndarray | None) -> None:
        """Constraint rows [C; I_lb; -I_ub] with their bounds, rewritten when the bounds change."""
        key: object = "none" if lb is None or ub is None else (lb.tobytes(), ub.tobytes())
        if key == self._bounds_key:
            return
        n, k = self.n, self.n_rows
        lo = np.zeros(n, dtype=bool) if lb is None else lb > -INF
        hi = np.zeros(n, dtype=bool) if ub is None else ub < INF
        ilo, ihi = np.flatnonzero(lo), np.flatnonzero(hi)
        p = k + ilo.size + ihi.size
        bounds = self._store[k:]
        bounds[:] = 0.0
        bounds[np.arange(ilo.size), ilo] = 1.0
        bounds[ilo.size + np.arange(ihi.size), ihi] = -1.0
        if lb is not None and ub is not None:
            bounds[: ilo.size, n] = -lb[ilo]
            bounds[ilo.size : ilo.size + ihi.size, n] = ub[ihi]
        if self._bounds_key is None or p != self._p:
            self._rows = None  # constraint numbering changed
        self._p = p
        self._A = self._store[:p]
        self._bounds_key = key

    def _load(self, C, l, lb, ub) -> None:
        self._set_bounds(lb, ub)
        if C is not self.C:
            self.C[...] = C
        np.negative(l, out=self._store[: self.n_rows, self.n])

    def forget(self) -> None:
        """Drop the remembered active set (the next QP starts its guesses from scratch)."""
        self._rows = None

    def remember(self, x: np.ndarray, C, l, lb, ub) -> None:
        """Seed the next guess with the constraints tight at x (another solver's answer).

        Args:
            x: The answer (n,).
            C: Its QP's rows (n_rows, n).
            l: Their bounds (n_rows,).
            lb: Its lower bounds on x (n,), or None.
            ub: Its upper bounds on x (n,), or None.
        """
        self._load(C, l, lb, ub)
        margin = self._A @ np.append(x[: self.n], 1.0)
        rows = np.flatnonzero(margin <= 1e-7 * max(1.0, float(l.max(initial=0.0))))
        self._rows = rows if rows.size <= self.n else None

    def solve(
        self,
        H: np.ndarray,
        g: np.ndarray,
        C: np.ndarray,
        l: np.ndarray,
        lb: np.ndarray | None = None,
        ub: np.ndarray | None = None,
        count: bool = True,
    ) -> np.ndarray | None:
        """The exact minimizer, where a guess is certified by the KKT conditions.

        Args:
            H: Cost matrix (n, n), positive definite.
            g: Linear cost (n,).
            C: Rows (n_rows, n).
            l: Row bounds (n_rows,).
            lb: Lower bounds on x (n,), or None. Default None.
            ub: Upper bounds on x (n,), or None. Default None.
            count: Whether a certified answer adds one to ``certified``. Default True.

        Returns:
            x (n,), or None where no guess was certified.
        """
        self._load(C, l, lb, ub)
        A, n, K = self._A, self.n, self._K
        if H is not self.H:
            self.H[...] = H
        K[:n, n] = g
        # Scale: the gradient and the largest row demand (unused rows carry l = -INF).
        gl = g.tolist()
        tol = self.tolerance * max(1.0, max(gl), -min(gl), float(l.max(initial=0.0)))
        rows = self._rows
        if rows is None:
            # No history: start from the constraints the unconstrained minimizer violates.
            x0, info = lapack.dposv(self.H, -g)[1:]
            if info != 0:  # H not positive definite: the KKT conditions would not certify
                return None
            rows = np.flatnonzero(A @ np.append(x0, 1.0) < -tol)
        for _ in range(self.max_guesses):
            w = rows.size
            if w > n:  # more tight constraints than variables: not a regular guess
                break
            size = n + 1 + w
            AW = K[n + 1 : size, : n + 1]
            np.take(A, rows, axis=0, out=AW)
            np.negative(AW[:, :n].T, out=K[:n, n + 1 : size])
            sol, info = lapack.dgesv(K[:size, :size], self._rhs[:size])[2:]
            if info != 0:  # singular: dependent constraints in the guess
                break
            margin = A @ sol[: n + 1]
            lam = sol[n + 1 :]
            # NaN fails both comparisons, so a non-finite candidate is never certified.
            if margin.min() >= -tol and (w == 0 or lam.min() >= -tol):
                self._rows = rows
                self.certified += count
                return sol[:n]
            # Primal-dual active-set update: keep rows with positive multipliers, add violated.
            active = margin < -tol
            active[rows[lam > tol]] = True
            rows = np.flatnonzero(active)
        return None


class GuessThenSolve(QpSolver):
    """An exact active-set answer first; the wrapped solver for the QPs it leaves.

    The first answer is DAQP's (native, ~5 us on these QPs: a dual active-set method whose
    answer is the exact solution of its final working set, accepted when DAQP reports its KKT
    conditions met), or, where DAQP is not installed (``first=None``), the certified active-set
    guess of :class:`ActiveSetGuess`. A QP neither answers goes to ``fallback``, whose answer
    is then polished: the KKT solution of its active set, certified, is the exact optimum (the
    solver's own last bits depend on its buffers' memory alignment, so this also makes a run
    reproducible bit for bit).

    Args:
        fallback: The solver for the QPs the first stage leaves; its size is this solver's.
        max_guesses: Guesses of :class:`ActiveSetGuess` per QP. Default 3.
        first: ``"daqp"`` (default: native DAQP where installed, else the certified guess), a
            solver of the same size, or None (the certified guess).

    Attributes:
        fallback: The wrapped solver.
        first: The first stage's solver, or None (the certified guess).
        guess: The :class:`ActiveSetGuess` (first stage without DAQP; polishes the fallback's
            answers).
        first_solves: QPs the first stage answered.
        fallback_solves: QPs that went to the fallback.
    """

    def __init__(
        self, fallback: QpSolver, max_guesses: int = 3, first: QpSolver | None | str = "daqp"
    ) -> None:
        super().__init__(fallback.n, fallback.n_rows, fallback.box)
        self.fallback = fallback
        self.name = fallback.name
        self.guess = ActiveSetGuess(fallback.n, fallback.n_rows, max_guesses)
        self.first: QpSolver | None = _daqp_or_none(fallback) if isinstance(first, str) else first
        self.first_solves = 0  # QPs the first stage answered
        self.fallback_solves = 0

    def solve(self, H, g, C, l, lb=None, ub=None) -> QpSolution:
        """See :meth:`mjcbf.qp.QpSolver.solve`: the first stage, else the fallback, polished."""
        t0 = time.perf_counter()
        if self.first is not None:
            sol = self.first.solve(H, g, C, l, lb, ub)
            if sol.solved:
                self.first_solves += 1
                return sol
        else:
            x = self.guess.solve(H, g, C, l, lb, ub)
            if x is not None:
                self.first_solves += 1
                return QpSolution(x, True, "solved", 0, time.perf_counter() - t0)
        self.fallback_solves += 1
        sol = self.fallback.solve(H, g, C, l, lb, ub)
        if sol.solved and np.isfinite(sol.x).all():
            self.guess.remember(sol.x, C, l, lb, ub)
            exact = self.guess.solve(H, g, C, l, lb, ub, count=False)
            if exact is not None:
                sol.x = exact
        else:
            self.guess.forget()
        sol.solve_time_s = time.perf_counter() - t0
        return sol

    def like(self, n: int, n_rows: int, box: bool) -> GuessThenSolve:
        """The same two stages for another size (the fallback's ``like``)."""
        first = self.first if self.first is None else "daqp"
        return GuessThenSolve(self.fallback.like(n, n_rows, box), self.guess.max_guesses, first)

    def settings_summary(self) -> dict:
        """The fallback's settings, with the first stage's and its counts."""
        first = self.first.settings_summary() if self.first is not None else "certified guess"
        return {
            **self.fallback.settings_summary(),
            "active_set_guess": {
                "first": first,
                "max_guesses": self.guess.max_guesses,
                "tolerance": self.guess.tolerance,
                "certified_solves": self.first_solves,
                "fallback_solves": self.fallback_solves,
            },
        }


def _daqp_or_none(like: QpSolver) -> QpSolver | None:
    """Native DAQP for problems of ``like``'s shape, or None where DAQP is not installed."""
    try:
        from mjcbf.qp.daqp_backend import DaqpSolver

        return DaqpSolver(like.n, like.n_rows, like.box)
    except ImportError:
        return None
