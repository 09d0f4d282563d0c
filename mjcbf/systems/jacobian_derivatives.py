"""The exact derivatives dJ/dq_k of a task point's Jacobian, from the Jacobian's own columns
(``MujocoArm.compute_phi_derivatives``)."""

from __future__ import annotations

import mujoco
import numpy as np

from mjcbf import accel


class JacobianDerivatives:
    """dJ/dq_k of a point's Jacobian for hinge and slide joints, from the Jacobian itself.

    With J_i = (v_i, w_i) the point's linear and angular velocity per unit qdot_i (world
    frame), a joint k before joint i on the chain (or k = i) turns joint i's whole twist, and a
    joint after it moves only the point:

        dJ_i/dq_k = (w_k x v_i, w_k x w_i)   k ancestor of i, or k = i
        dJ_i/dq_k = (w_i x v_k, 0)           k descendant of i
        dJ_i/dq_k = 0                        otherwise (one of the two is off the chain: J = 0)

    Exact (what ``mj_jacDot`` computes with qvel = e_k), and two array products instead of a
    MuJoCo call per joint. Ancestry comes from the model's dof tree (``dof_parentid``).
    """

    def __init__(self, model: mujoco.MjModel, dofs: np.ndarray, rows: np.ndarray) -> None:
        n = len(dofs)
        self.dofs, self.rows, self.n = np.asarray(dofs, dtype=int), np.asarray(rows, dtype=int), n
        ancestors = []
        for dof in self.dofs:
            chain, p = set(), int(dof)
            while p >= 0:
                chain.add(p)
                p = int(model.dof_parentid[p])
            ancestors.append(chain)
        # turns[k, 0, i]: k is i or before it on the chain. For any other pair, k after i or one
        # of the two off the chain (its Jacobian column, and so every cross product, is 0).
        turns = np.array([[int(self.dofs[k]) in ancestors[i] for i in range(n)] for k in range(n)])
        self._turns = turns[:, None, :]  # (n, 1, n) bool
        self._cols = (
            slice(0, n) if np.array_equal(self.dofs, np.arange(n)) else self.dofs
        )  # the chosen dofs' Jacobian columns: a view when they are the first n
        self._blocks = _twist_blocks()
        self._all_rows = bool(np.array_equal(self.rows, np.arange(6)))
        fast = accel.wanted(len(self.rows), n)
        self._kernel = accel.compiled().jacobian_derivatives if fast else None
        self._turns_2d = np.ascontiguousarray(turns)
        self._dof_cols = np.ascontiguousarray(self.dofs, dtype=np.int64)
        self._rows_i64 = np.ascontiguousarray(self.rows, dtype=np.int64)

    def __call__(self, jac: np.ndarray) -> np.ndarray:
        """dJ/dq_k (n, d, n) of the task rows (a new array), from the point's full Jacobian
        ``jac`` (6, nv): linear rows first."""
        n = self.n
        if self._kernel is not None:
            out = np.empty((n, self.rows.size, n))
            self._kernel(jac, self._dof_cols, self._turns_2d, self._rows_i64, out)
            return out
        cols = jac[:, self._cols]  # (6, n): v_i over w_i
        # per joint k: X_k = diag([w_k]x, [w_k]x) and Y_k = [[0, [-v_k]x], [0, 0]], so that
        # X_k J_i = (w_k x v_i, w_k x w_i) and Y_k J_i = (w_i x v_k, 0)
        blocks = (cols.T @ self._blocks).reshape(12 * n, 6)
        products = (blocks @ cols).reshape(n, 2, 6, n)  # [k, 0] X_k J, [k, 1] Y_k J
        out = np.where(self._turns, products[:, 0], products[:, 1])
        return out if self._all_rows else out[:, self.rows, :]

    def pair(self, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        """The bilinear form behind dJ/dq_k, on any two sets of twist columns (numpy).

        ``pair(c, c)`` with c the chosen dofs' columns of the full Jacobian (6, n) is dJ/dq_k
        with all six rows; the time derivative of dJ/dq_k at fixed qdot is
        ``pair(cdot, c) + pair(c, cdot)`` (the rule above is bilinear in the columns, its
        pattern constant), which second-order barriers need (``mjcbf.systems.arm_dynamics``).

        Args:
            first: Columns (6, n) in the role of joint k (the one that turns or moves).
            second: Columns (6, n) in the role of joint i (the one turned or moved).

        Returns:
            B(first_k, second_i) stacked as (n, 6, n) over (k, row, i) (a new array).
        """
        n = self.n
        blocks = (first.T @ self._blocks).reshape(12 * n, 6)
        products = (blocks @ second).reshape(n, 2, 6, n)
        return np.where(self._turns, products[:, 0], products[:, 1])


def _twist_blocks() -> np.ndarray:
    """The linear map (6, 72) from a twist column (v, w) to its two (6, 6) blocks X, Y (see
    JacobianDerivatives), flattened row-major."""
    blocks = np.zeros((6, 2, 6, 6))
    for r in range(3):
        for c in range(3):
            for axis in range(3):
                k = _SKEW[3 * r + c, axis]
                blocks[3 + axis, 0, r, c] = blocks[3 + axis, 0, 3 + r, 3 + c] = k  # [w]x twice
                blocks[axis, 1, r, 3 + c] = -k  # [-v]x, top right
    return blocks.reshape(6, 72)


#: [a]x as a linear map of a: _SKEW (9, 3) @ a = the 9 entries of [a]x, row-major
_SKEW = np.zeros((9, 3))
for _row, _col, _axis, _sign in (
    (0, 1, 2, -1),
    (0, 2, 1, 1),
    (1, 0, 2, 1),
    (1, 2, 0, -1),
    (2, 0, 1, -1),
    (2, 1, 0, 1),
):
    _SKEW[3 * _row + _col, _axis] = _sign
