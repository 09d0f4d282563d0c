"""Barriers of relative degree two (and one) for torque-driven arms: rows affine in qddot.

With x = (q, qdot) and the input reaching the state only through qddot, a barrier h(q) has
``L_g h = 0``: the first-order condition cannot constrain u. The exponential (high-order) CBF
enforces instead, with alpha_1, alpha_2 > 0 [1/s]::

    psi = hdot + alpha_1 h >= 0    through    psidot + alpha_2 psi >= 0,
    i.e.  grad h . qddot >= -hddot_0 - (alpha_1 + alpha_2) hdot - alpha_1 alpha_2 h,

where ``hddot = grad h . qddot + hddot_0`` (``hddot_0`` its part at qddot = 0). Each barrier
here returns these rows as :class:`AccelerationRows` ``a qddot >= b``; the torque filter
substitutes ``qddot = a0 + A u`` (:class:`~mjcbf.systems.arm_dynamics.ArmDynamics`). If
``h(x0) >= 0`` and ``psi(x0) >= 0``, then ``psi >= 0`` for all time (comparison lemma), and then
``hdot >= -alpha_1 h`` keeps ``h >= 0``: the set {h >= 0, psi >= 0} is forward invariant
(docs: concepts, "Torque-level barriers").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mjcbf.exceptions import ModelError
from mjcbf.systems.arguments import checked_number
from mjcbf.systems.arm_dynamics import ArmDynamics
from mjcbf.systems.singularity import gram_side


@dataclass(slots=True)
class AccelerationRows:
    """A barrier's rows at one state, in the joint acceleration: ``a @ qddot >= b``.

    Attributes:
        h: The barrier values (k,) [the barrier's units].
        psi: ``hdot + alpha_1 h`` (relative degree two) or h itself (relative degree one)
            (k,) [the barrier's units per second, or its units].
        a: The rows' coefficients on qddot (k, n).
        b: Their bounds (k,).
    """

    h: np.ndarray
    psi: np.ndarray
    a: np.ndarray
    b: np.ndarray


def _gains(alpha1: float, alpha2: float) -> tuple[float, float]:
    return (
        checked_number("alpha1", alpha1, min=0, strict_min=True),
        checked_number("alpha2", alpha2, min=0, strict_min=True),
    )


def eigenvalue_derivatives(
    J: np.ndarray,
    Jdot: np.ndarray,
    Jddot0: np.ndarray,
    dJ: np.ndarray,
    gap_floor: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The eigenvalues of M = J J^T (d < n) or J^T J and their first two time derivatives.

    With J = U S V^T, E the eigenvectors of M (U or V: complete for min(d, n) eigenvalues),
    ``G = E^T Mdot E``::

        lambda_i = s_i^2,   lambdadot_i = G_ii,
        lambdaddot_i = grad_i . qddot + (E^T Mddot_0 E)_ii
                       + 2 sum_{j != i} G_ij^2 / (lambda_i - lambda_j),
        grad_i,k = 2 s_i u_i^T (dJ/dq_k) v_i,

    (second-order perturbation of a simple eigenvalue), ``Mdot = Jdot J^T + J Jdot^T`` and
    ``Mddot_0 = Jddot_0 J^T + 2 Jdot Jdot^T + J Jddot_0^T`` (transposed for J^T J).

    Args:
        J: The task Jacobian (d, n).
        Jdot: Its time derivative (d, n).
        Jddot0: Its second time derivative at qddot = 0 (d, n).
        dJ: dJ/dq_k (n, d, n).
        gap_floor: The least eigenvalue gap used in the coupling term [lambda's units]: where
            two eigenvalues are closer, the gap counts as ``gap_floor`` (it diverges at a
            crossing, where lambda_i is not twice differentiable). Default 0.0.

    Returns:
        (lambda (k,), lambdadot (k,), lambdaddot_0 (k,), grad (k, n)), ascending in lambda.
    """
    d, n = J.shape
    u, s, vt = np.linalg.svd(J, full_matrices=False)
    if gram_side(d, n) == "left":
        E = u
        Md = Jdot @ J.T
        Mdd = Jddot0 @ J.T + Jdot @ Jdot.T
    else:
        E = vt.T
        Md = Jdot.T @ J
        Mdd = Jddot0.T @ J + Jdot.T @ Jdot
    Md += Md.T
    Mdd += Mdd.T  # (the 2 Jdot Jdot^T is the symmetric part of both halves)
    G = E.T @ Md @ E
    lam = s * s
    lamdot = G.diagonal().copy()
    lamddot = np.einsum("ji,ji->i", E, Mdd @ E)
    gap = lam[:, None] - lam[None, :]
    np.fill_diagonal(gap, np.inf)
    if gap_floor > 0.0:
        gap = np.where(np.abs(gap) < gap_floor, np.copysign(gap_floor, gap), gap)
    G *= G
    G /= gap
    lamddot += 2.0 * G.sum(axis=1)
    # grad_i,k = 2 s_i u_i^T dJ_k v_i
    grad = np.einsum("kim,im->ik", (u * s).T @ dJ, vt)
    grad *= 2.0
    order = slice(None, None, -1)
    return lam[order], lamdot[order], lamddot[order], grad[order]


class SecondOrderEigenvalueBarrier:
    """The singularity barrier h_i = lambda_i(M) - eps at relative degree two.

    M = J J^T or J^T J of the arm's task Jacobian, as :class:`~mjcbf.EigenvalueBarrier`: one
    row per eigenvalue, ascending, ``sigma_i >= sqrt(eps)`` where ``h_i >= 0``.

    Args:
        eps: The least eigenvalue kept, > 0 [task units^2 per joint unit^2]. Required.
        alpha1: psi's gain on h [1/s], > 0 (keyword only); default 5.0.
        alpha2: The gain on psi [1/s], > 0 (keyword only); default 5.0.
        gap_floor: The least eigenvalue gap in the second derivative (see
            :func:`eigenvalue_derivatives`) [lambda's units]; default None: ``eps``.

    Raises:
        ModelError: A gain or eps not a finite number > 0.

    Attributes:
        eps, alpha1, alpha2, gap_floor (float): As given.
    """

    def __init__(
        self,
        eps: float,
        *,
        alpha1: float = 5.0,
        alpha2: float = 5.0,
        gap_floor: float | None = None,
    ) -> None:
        self.eps = checked_number("eps", eps, min=0, strict_min=True)
        self.alpha1, self.alpha2 = _gains(alpha1, alpha2)
        self.gap_floor = self.eps if gap_floor is None else float(gap_floor)
        self.n_rows = 0  # set by bind()

    def bind(self, dynamics: ArmDynamics) -> None:
        """Size the rows for an arm: min(d, n) eigenvalues."""
        self.n_rows = min(dynamics.n_task, dynamics.n_joint)
        self.labels = [f"lambda_{i + 1}" for i in range(self.n_rows)]

    def evaluate(self, dynamics: ArmDynamics) -> AccelerationRows:
        """The rows at the state of ``dynamics``' last update.

        Returns:
            h = lambda - eps, psi, and ``grad . qddot >= -lambdaddot_0 - (a1 + a2) lambdadot
            - a1 a2 h`` (k rows).
        """
        lam, lamdot, lamddot0, grad = eigenvalue_derivatives(
            dynamics.J, dynamics.Jdot, dynamics.Jddot0, dynamics.dJ, self.gap_floor
        )
        a1, a2 = self.alpha1, self.alpha2
        h = lam - self.eps
        b = -lamddot0 - (a1 + a2) * lamdot - a1 * a2 * h
        return AccelerationRows(h=h, psi=lamdot + a1 * h, a=grad, b=b)


class JointRangeBarrier:
    """Joint ranges at relative degree two: h = q - (lo + margin) and (hi - margin) - q.

    Args:
        lower: Lower bounds (n,) [rad or m]; -inf where none.
        upper: Upper bounds (n,) [rad or m]; +inf where none.
        margin: How far inside [rad or m], >= 0 (keyword only); default 0.0.
        alpha1: As for :class:`SecondOrderEigenvalueBarrier` [1/s] (keyword only); default 5.0.
        alpha2: As ``alpha1`` (keyword only); default 5.0.

    Raises:
        ModelError: Bounds of different lengths, a negative margin, a range narrower than
            twice the margin.
    """

    def __init__(
        self,
        lower: Sequence[float] | np.ndarray,
        upper: Sequence[float] | np.ndarray,
        *,
        margin: float = 0.0,
        alpha1: float = 5.0,
        alpha2: float = 5.0,
    ) -> None:
        lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        if lo.ndim != 1 or lo.shape != hi.shape:
            raise ModelError(
                f"lower and upper must be vectors of one length: {lo.shape}, {hi.shape}"
            )
        margin = checked_number("margin", margin, min=0)
        if (np.isfinite(hi - lo) & (hi - lo <= 2 * margin)).any():
            raise ModelError(f"a joint range leaves no room inside a margin of {margin:g}")
        self.alpha1, self.alpha2 = _gains(alpha1, alpha2)
        rows: list[tuple[int, float, float]] = []  # (joint, sign, offset), lower side first
        for i in range(lo.size):
            if np.isfinite(lo[i]):
                rows.append((i, 1.0, -(lo[i] + margin)))
            if np.isfinite(hi[i]):
                rows.append((i, -1.0, hi[i] - margin))
        index = [r[0] for r in rows]
        sign = [r[1] for r in rows]
        offset = [r[2] for r in rows]
        self._index = np.array(index, dtype=int)
        self._sign = np.array(sign)
        self._offset = np.array(offset)
        self.n_rows = len(index)
        self._a = np.zeros((self.n_rows, lo.size))
        self._a[np.arange(self.n_rows), self._index] = self._sign
        self.labels = [
            f"q{i + 1}_{'lower' if s > 0 else 'upper'}" for i, s in zip(index, sign, strict=True)
        ]

    @classmethod
    def for_arm(cls, dynamics: ArmDynamics, **kwargs: float) -> JointRangeBarrier | None:
        """The rows of the arm's own joint ranges, or None when no joint is limited."""
        lo, hi = dynamics.arm.joint_limits()
        if not (np.isfinite(lo).any() or np.isfinite(hi).any()):
            return None
        return cls(lo, hi, **kwargs)

    def bind(self, dynamics: ArmDynamics) -> None:
        """The ranges must be one per joint of the arm."""
        if self._a.shape[1] != dynamics.n_joint:
            raise ModelError(
                f"JointRangeBarrier has {self._a.shape[1]} ranges; the arm has "
                f"{dynamics.n_joint} joints"
            )

    def evaluate(self, dynamics: ArmDynamics) -> AccelerationRows:
        """``+-qddot_i >= -(a1 + a2) hdot - a1 a2 h`` per finite bound."""
        a1, a2 = self.alpha1, self.alpha2
        h = self._sign * dynamics.q[self._index] + self._offset
        hdot = self._sign * dynamics.qdot[self._index]
        return AccelerationRows(
            h=h, psi=hdot + a1 * h, a=self._a, b=-(a1 + a2) * hdot - a1 * a2 * h
        )


class JointSpeedBarrier:
    """Joint speeds at relative degree one: h = v_max - qdot_i and v_max + qdot_i, with
    ``hdot >= -alpha h``.

    Args:
        limit: The speed limit per joint (n,) or one for all [rad/s or m/s], > 0.
        n: The number of joints (when ``limit`` is one number).
        alpha: The gain [1/s], > 0 (keyword only); default 20.0.
    """

    def __init__(
        self, limit: float | Sequence[float] | np.ndarray, n: int, *, alpha: float = 20.0
    ) -> None:
        v = np.broadcast_to(np.asarray(limit, dtype=float), (n,)).copy()
        if not (np.isfinite(v) & (v > 0)).all():
            raise ModelError(f"joint speed limits must be finite and > 0, got {v.tolist()}")
        self.limit = v
        self.alpha = checked_number("alpha", alpha, min=0, strict_min=True)
        self.n_rows = 2 * n
        self._a = np.vstack([-np.eye(n), np.eye(n)])
        self.labels = [f"qdot{i + 1}_{s}" for s in ("upper", "lower") for i in range(n)]

    def bind(self, dynamics: ArmDynamics) -> None:
        """The limits must be one per joint of the arm."""
        if self.limit.size != dynamics.n_joint:
            raise ModelError(
                f"JointSpeedBarrier has {self.limit.size} limits; the arm has "
                f"{dynamics.n_joint} joints"
            )

    def evaluate(self, dynamics: ArmDynamics) -> AccelerationRows:
        """``-qddot >= -alpha (v - qdot)`` and ``qddot >= -alpha (v + qdot)``."""
        qd = dynamics.qdot
        h = np.concatenate([self.limit - qd, self.limit + qd])
        return AccelerationRows(h=h, psi=h, a=self._a, b=-self.alpha * h)
