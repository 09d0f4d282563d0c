"""The compiled functions of :mod:`mjcbf.exact_kernels` (imported by it, once the library
calls' symbols are registered with LLVM; numba caches them on disk by these names)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import carray, njit, types
from numba.extending import intrinsic

from mjcbf.exact_kernels import (
    BEGUN,
    GENERAL,
    INACTIVE,
    LOOP_INTS,
    NO_STEP,
    NOT_HANDLED,
    PROJECTED,
    PYTHON_STEP,
    SVD_INTS,
    SVD_STEPS_RANGE,
    SYMBOLS,
)
from mjcbf.linalg import PINV_RCOND

_p, _f8, _i4 = types.intp, types.float64, types.int32
#: Fortran's dgesdd: every argument by address (pointers as integers), the string length last
_dgesdd: Any = types.ExternalFunction(SYMBOLS["dgesdd"][1], types.void(*([_p] * 14), _p))
#: dgebrd(m, n, a, lda, d, e, tauq, taup, work, lwork, info)
_dgebrd: Any = types.ExternalFunction(SYMBOLS["dgebrd"][1], types.void(*([_p] * 11)))
#: dbdsdc(uplo, compq, n, d, e, u, ldu, vt, ldvt, q, iq, work, iwork, info), 2 string lengths
_dbdsdc: Any = types.ExternalFunction(SYMBOLS["dbdsdc"][1], types.void(*([_p] * 14), _p, _p))
#: dormbr(vect, side, trans, m, n, k, a, lda, tau, c, ldc, work, lwork, info), 3 lengths
_dormbr: Any = types.ExternalFunction(SYMBOLS["dormbr"][1], types.void(*([_p] * 14), _p, _p, _p))
#: cblas_dgemm(order, transa, transb, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc)
_dgemm: Any = types.ExternalFunction(
    SYMBOLS["dgemm"][1], types.void(_i4, _i4, _i4, _p, _p, _p, _f8, _p, _p, _p, _p, _f8, _p, _p)
)
#: cblas_dgemv(order, trans, m, n, alpha, a, lda, x, incx, beta, y, incy)
_dgemv: Any = types.ExternalFunction(
    SYMBOLS["dgemv"][1], types.void(_i4, _i4, _p, _p, _f8, _p, _p, _p, _p, _f8, _p, _p)
)
#: cblas_ddot(n, x, incx, y, incy)
_ddot: Any = types.ExternalFunction(SYMBOLS["ddot"][1], types.float64(_p, _p, _p, _p, _p))
#: cblas_dsyrk(order, uplo, trans, n, k, alpha, a, lda, beta, c, ldc)
_dsyrk: Any = types.ExternalFunction(
    SYMBOLS["dsyrk"][1], types.void(_i4, _i4, _i4, _p, _p, _f8, _p, _p, _f8, _p, _p)
)
#: mj_kinematics(m, d), mj_comPos(m, d), mj_jacSite(m, d, jacp, jacr, site)
_mj_kinematics: Any = types.ExternalFunction(SYMBOLS["mj_kinematics"][1], types.void(_p, _p))
_mj_com_pos: Any = types.ExternalFunction(SYMBOLS["mj_comPos"][1], types.void(_p, _p))
_mj_jac_site: Any = types.ExternalFunction(
    SYMBOLS["mj_jacSite"][1], types.void(_p, _p, _p, _p, _i4)
)
#: mj_integratePos(m, qpos, qvel, dt)
_mj_integrate_pos: Any = types.ExternalFunction(
    SYMBOLS["mj_integratePos"][1], types.void(_p, _p, _p, _f8)
)
#: CBLAS's enumerations
_ROW_MAJOR, _COL_MAJOR, _TRANS, _UPPER = 101, 102, 112, 121

_jit = njit(cache=True, nogil=True)

# SVD_INTS' positions (compile-time constants)
(
    _I_D, _I_M, _I_LDA, _I_LDU, _I_LDVT, _I_LWORK, _I_INFO, _I_JOBZ, _I_LWORK_REST, _I_ONE,
    _I_INFO2, _I_STEPS, _I_U, _I_I, _I_N, _I_Q, _I_L, _I_P, _I_R, _I_T,
) = range(len(SVD_INTS))  # fmt: skip
_STEPS_LOW, _STEPS_HIGH = SVD_STEPS_RANGE


@_jit
def svd_into(a, scratch, iwork, ints, u, s, vt):  # pragma: no cover - compiled
    """dgesdd('S') of a (d, m) into u (d, k), s (k,), vt (k, m). scratch holds a, u and vt in
    column-major order, then the workspace; ints: exact_kernels.SVD_INTS.
    Returns LAPACK's info, or -1000 if a is not finite (then nothing is called)."""
    d, m = a.shape
    k = s.size
    if d != ints[_I_D] or m != ints[_I_M]:
        return -1001  # not the shape the workspace was sized for: numpy's path
    total = 0.0
    for j in range(m):
        for i in range(d):
            total += a[i, j]
            scratch[i + d * j] = a[i, j]
    if not np.isfinite(total) and not np.isfinite(a).all():
        return -1000
    ip = ints.ctypes.data
    at = scratch.ctypes.data
    ua = at + 8 * d * m
    va = ua + 8 * d * k
    wa = va + 8 * k * m
    _dgesdd(
        ip + 8 * _I_JOBZ, ip + 8 * _I_D, ip + 8 * _I_M, at, ip + 8 * _I_LDA, s.ctypes.data,
        ua, ip + 8 * _I_LDU, va, ip + 8 * _I_LDVT, wa, ip + 8 * _I_LWORK, iwork.ctypes.data,
        ip + 8 * _I_INFO, 1,
    )  # fmt: skip
    if ints[_I_INFO] != 0:
        return ints[_I_INFO]
    _factors_from_columns(scratch, d, m, k, u, vt)
    return 0


@_jit
def _factors_from_columns(scratch, d, m, k, u, vt):  # pragma: no cover - compiled
    """u (d, k) and vt (k, m) from their column-major copies after a in scratch."""
    for i in range(d):
        for j in range(k):
            u[i, j] = scratch[d * m + i + d * j]
    for i in range(k):
        for j in range(m):
            vt[i, j] = scratch[d * m + d * k + i + k * j]


@_jit
def svd_steps_into(a, scratch, iwork, ints, u, s, vt, values):  # pragma: no cover - compiled
    """svd_into, and the singular values as dgesdd('N') gives them into values (k,) (NaN
    where not computed). Where dgesdd takes its path 5 (ints' "steps": d >= m, not much
    larger) and needs no scaling, its own steps are made instead of the call, with its
    arguments and workspace offsets: dgebrd; dlaset of u; dbdsdc('U', 'I'); dormbr('Q', 'L',
    'N') and dormbr('P', 'R', 'T'). dgesdd itself spends most of a 2 x 2 call on the
    workspace queries of routines this path never calls. dgesdd('N') takes the same path
    with the same dgebrd (unblocked below 128 columns, whatever the workspace), then
    dbdsdc('U', 'N'): the values come from a copy of the bidiagonal form."""
    values[:] = np.nan
    if ints[_I_STEPS] == 0:
        return svd_into(a, scratch, iwork, ints, u, s, vt)
    d, m = a.shape
    k = s.size
    if d != ints[_I_D] or m != ints[_I_M] or k != m:
        return -1001  # not the shape the workspace was sized for: numpy's path
    largest = 0.0
    for j in range(m):
        for i in range(d):
            scratch[i + d * j] = a[i, j]
            largest = max(largest, abs(a[i, j]))  # (NaN does not raise it: checked below)
    if not (_STEPS_LOW <= largest <= _STEPS_HIGH) or not np.isfinite(a).all():
        return svd_into(a, scratch, iwork, ints, u, s, vt)  # dgesdd itself, scaling and all
    ip = ints.ctypes.data
    at = scratch.ctypes.data
    ua = at + 8 * d * m
    va = ua + 8 * d * k
    wa = va + 8 * k * m  # dgesdd's WORK: e, tauq, taup, then the rest
    ea, tqa, tpa, rest = wa, wa + 8 * m, wa + 16 * m, wa + 24 * m
    sa = s.ctypes.data
    _dgebrd(ip + 8 * _I_D, ip + 8 * _I_M, at, ip + 8 * _I_LDA, sa, ea, tqa, tpa, rest,
            ip + 8 * _I_LWORK_REST, ip + 8 * _I_INFO2)  # fmt: skip
    # the values-only SVD of a copy of the bidiagonal form (d, e), after dgesdd's workspace
    e0 = d * m + d * k + k * m  # e's index in scratch
    v0 = e0 + ints[_I_LWORK]  # the copy's d, then e, then dbdsdc's workspace
    for i in range(k):
        scratch[v0 + i] = s[i]
        scratch[v0 + k + i] = scratch[e0 + i]
    vd, ve, vw = at + 8 * v0, at + 8 * (v0 + k), at + 8 * (v0 + 2 * k)
    _dbdsdc(ip + 8 * _I_U, ip + 8 * _I_N, ip + 8 * _I_M, vd, ve, vw, ip + 8 * _I_ONE, vw,
            ip + 8 * _I_ONE, vw, iwork.ctypes.data, vw, iwork.ctypes.data,
            ip + 8 * _I_INFO2, 1, 1)  # fmt: skip
    if ints[_I_INFO2] == 0:
        for i in range(k):
            values[i] = scratch[v0 + i]
    # path 5s
    for i in range(d * k):
        scratch[d * m + i] = 0.0  # dlaset('F', m, n, 0, 0, u, ldu)
    _dbdsdc(ip + 8 * _I_U, ip + 8 * _I_I, ip + 8 * _I_M, sa, ea, ua, ip + 8 * _I_LDU, va,
            ip + 8 * _I_LDVT, rest, iwork.ctypes.data, rest, iwork.ctypes.data,
            ip + 8 * _I_INFO, 1, 1)  # fmt: skip
    if ints[_I_INFO] != 0:
        return ints[_I_INFO]
    _dormbr(ip + 8 * _I_Q, ip + 8 * _I_L, ip + 8 * _I_N, ip + 8 * _I_D, ip + 8 * _I_M,
            ip + 8 * _I_M, at, ip + 8 * _I_LDA, tqa, ua, ip + 8 * _I_LDU, rest,
            ip + 8 * _I_LWORK_REST, ip + 8 * _I_INFO2, 1, 1, 1)  # fmt: skip
    _dormbr(ip + 8 * _I_P, ip + 8 * _I_R, ip + 8 * _I_T, ip + 8 * _I_M, ip + 8 * _I_M,
            ip + 8 * _I_M, at, ip + 8 * _I_LDA, tpa, va, ip + 8 * _I_LDVT, rest,
            ip + 8 * _I_LWORK_REST, ip + 8 * _I_INFO2, 1, 1, 1)  # fmt: skip
    _factors_from_columns(scratch, d, m, k, u, vt)
    return 0


@_jit
def pinv_times(u, s, vt, v, rcond):  # pragma: no cover - compiled
    """pinv_from_svd(u, s, vt) @ v bit for bit: u (d, k), s (k,), vt (k, m), v (d,)."""
    d, k = u.shape
    m = vt.shape[1]
    out = np.empty(m)
    pinv_times_into(u, s, vt, v, rcond, np.empty(k * d + k * m + m * d + d), out)
    return out


@_jit
def pinv_times_into(u, s, vt, v, rcond, work, out):  # pragma: no cover - compiled
    """pinv_times into out (m,), with work (k d + k m + m d + d,) for the copies numpy makes."""
    d, k = u.shape
    m = vt.shape[1]
    if v.size != d or s.size != k or vt.shape[0] != k:
        raise ValueError("phi^+ v: the SVD's factors and v do not match in size")
    largest = s[0]
    for i in range(k):
        largest = max(largest, s[i])
    cutoff = rcond * largest
    # numpy: inv[:, None] * u.T, column-major (k, d); a cut value is 0 times the entry
    b = work[: k * d]
    for j in range(d):
        for i in range(k):
            b[i + k * j] = (1.0 / s[i]) * u[j, i] if s[i] > cutoff else 0.0 * u[j, i]
    # numpy.matmul(vt.T, b): both operands transposed views, the (m, d) product row-major
    # (vt copied in row-major order, whatever its own layout)
    vtc = work[k * d : k * d + k * m]
    for i in range(k):
        for j in range(m):
            vtc[i * m + j] = vt[i, j]
    pm = work[k * d + k * m : k * d + k * m + m * d]
    _dgemm(
        _ROW_MAJOR, _TRANS, _TRANS, m, d, k, 1.0, vtc.ctypes.data, m, b.ctypes.data, k, 0.0,
        pm.ctypes.data, d,
    )  # fmt: skip
    # (m, d) @ v: numpy.matmul's matrix-vector call
    vc = work[k * d + k * m + m * d : k * d + k * m + m * d + d]
    for i in range(d):
        vc[i] = v[i]
    _dgemv(
        _COL_MAJOR, _TRANS, d, m, 1.0, pm.ctypes.data, d, vc.ctypes.data, 1, 0.0,
        out.ctypes.data, 1,
    )  # fmt: skip


@_jit
def pinv_times_tracking(u, s, vt, zdot_ref, kp, z_ref, z, rcond):  # pragma: no cover
    """phi^+ (zdot_ref + kp (z_ref - z)) as pinv_times, the task velocity in numpy's order of
    operations (a difference, a product, a sum: no fused multiply-add)."""
    d, k = u.shape
    m = vt.shape[1]
    out = np.empty(m)
    work = np.empty(d + k * d + k * m + m * d + d)
    tracking_into(u, s, vt, zdot_ref, kp, z_ref, z, rcond, work, out)
    return out


@_jit
def tracking_into(u, s, vt, zdot_ref, kp, z_ref, z, rcond, work, out):  # pragma: no cover
    """pinv_times_tracking into out (m,), with work (d more than pinv_times_into's)."""
    if not (zdot_ref.size == kp.size == z_ref.size == z.size):
        raise ValueError("the task velocity's terms do not match in size")
    d = z.size
    v = work[:d]
    for i in range(d):
        v[i] = zdot_ref[i] + kp[i] * (z_ref[i] - z[i])
    pinv_times_into(u, s, vt, v, rcond, work[d:], out)


@_jit
def dot(a, b):  # pragma: no cover - compiled
    """a @ b of two contiguous vectors as numpy computes it: 0.0 + cblas_ddot."""
    return 0.0 + _ddot(a.size, a.ctypes.data, 1, b.ctypes.data, 1)


@_jit
def gram(phi, out):  # pragma: no cover - compiled
    """phi.T @ phi (m, m) of a C-ordered phi (d, m) into out, as numpy.matmul computes it
    (a matrix times its own transpose: cblas_dsyrk, upper triangle, then mirrored)."""
    d, m = phi.shape
    _dsyrk(_ROW_MAJOR, _UPPER, _TRANS, m, d, 1.0, phi.ctypes.data, m, 0.0, out.ctypes.data, m)
    for i in range(m):
        for j in range(i + 1, m):
            out[j, i] = out[i, j]


@_jit
def one_row_two_inputs(a_rows, b, v, phi, gamma, has_gamma, reg, u):  # pragma: no cover
    """The safety filter's step for one row and two inputs (no bounds, no slack, unit task
    weight), with SafetyFilter's numpy arithmetic: (answer, least margin), u (2,) written.

    INACTIVE: v meets the row (u = v); PROJECTED: the exact projection onto the row in the
    normalized cost's metric (mjcbf.filter.active_set.project_2); GENERAL: the projection does
    not apply (the caller's general path, with this least margin); NOT_HANDLED: a layout this
    function does not reproduce numpy's arithmetic for (the caller's numpy path)."""
    if not (
        a_rows.shape[0] == 1 and a_rows.shape[1] == 2 and b.size == 1 and v.size == 2
        and phi.shape[1] == 2 and gamma.shape[0] == 2 and gamma.shape[1] == 2
        and a_rows.strides[1] == 8 and v.strides[0] == 8 and phi.strides[1] == 8
        and phi.strides[0] == 8 * phi.shape[1]
    ):  # fmt: skip
        return NOT_HANDLED, np.nan  # (the numpy path then, and its errors)
    a = a_rows[0]
    bb = b[0]
    least = dot(a, v) - bb  # margin = A @ v; margin -= b; margin.min()
    v0, v1 = v[0], v[1]
    if least >= 0.0:
        u[0], u[1] = v0, v1
        return INACTIVE, least
    # SafetyFilter._project_one_row
    aa = dot(a, a)
    if not (np.isfinite(bb) and np.isfinite(aa) and np.isfinite(v0 + v1)) or aa < 1e-24:
        return GENERAL, least
    q = np.empty((2, 2))
    gram(phi, q)
    if has_gamma:
        for i in range(2):
            for j in range(2):
                q[i, j] += gamma[i, j]
    q00, q01, q10, q11 = q[0, 0], q[0, 1], q[1, 0], q[1, 1]
    q_scale = (q00 + q11) / 2
    if q_scale > 0:
        q00, q01, q10, q11 = q00 / q_scale, q01 / q_scale, q10 / q_scale, q11 / q_scale
    h00, h01, h10, h11 = q00 + reg, q01 + 0.0, q10 + 0.0, q11 + reg
    # active_set.project_2
    a0, a1 = a[0], a[1]
    gap = bb - (a0 * v0 + a1 * v1)
    if not gap > 0.0:
        if gap <= 0.0:
            u[0], u[1] = v0, v1
            return PROJECTED, least
        return GENERAL, least
    det = h00 * h11 - h01 * h10
    if not (det > 0.0 and h00 > 0.0):
        return GENERAL, least
    w0, w1 = (h11 * a0 - h01 * a1) / det, (h00 * a1 - h10 * a0) / det
    aw = a0 * w0 + a1 * w1
    if not (aw > 0.0 and np.isfinite(aw)):
        return GENERAL, least
    k = gap / aw
    u0, u1 = v0 + k * w0, v1 + k * w1
    if not np.isfinite(u0 + u1):
        return GENERAL, least
    u[0], u[1] = u0, u1
    return PROJECTED, least


@_jit
def arm_site_state(x, qpos, jac, site_xpos, jacobian, z, ints):  # pragma: no cover - compiled
    """MujocoArm._prepare for a site's position rows, MuJoCo's same calls: x (n,) written into
    the scratch data's qpos, its kinematics, com positions and the site's Jacobian into jac
    (6, nv); then J (d, n) = jac[axes][:, dofs] and z (d,) = site_xpos[site][axes]. ints: model
    and data addresses, site, n, d, then the joints' qpos addresses, their dof addresses and the
    task rows' world axes."""
    model, data, site, n, d = ints[0], ints[1], ints[2], ints[3], ints[4]
    q_adr, dof_adr, axes = ints[5 : 5 + n], ints[5 + n : 5 + 2 * n], ints[5 + 2 * n : 5 + 2 * n + d]
    for i in range(n):
        qpos[q_adr[i]] = x[i]
    _mj_kinematics(model, data)
    _mj_com_pos(model, data)
    nv = jac.shape[1]
    _mj_jac_site(model, data, jac.ctypes.data, jac.ctypes.data + 8 * 3 * nv, site)
    for i in range(d):
        for j in range(n):
            jacobian[i, j] = jac[axes[i], dof_adr[j]]
        z[i] = site_xpos[site, axes[i]]


# arm_loop_step's header entries (compile-time constants)
(
    _MODEL, _N, _M, _D, _K, _WAYPOINTS, _DONE,
    _P_VALUES, _ROWS, _WIDTH, _P_ACTIVE, _P_STATUS, _P_WS, _WS_SIZE,
    _P_QPOS, _NQ, _P_QVEL, _NV, _P_SCRATCH_QPOS, _P_JAC, _P_SITE_XPOS, _NSITE,
    _SITE, _SVD, _IWORK, _IWORK_LEN,
    _C_X, _C_QPOS, _C_U, _C_U_REF, _C_Z, _C_Z_REF, _C_PHI, _C_H, _C_TIME_US,
    _C_SLACK, _C_VIOLATION, _C_SIGMA,
    _W_X, _W_U_REF, _W_J, _W_Z, _W_U, _W_S, _W_VT, _W_VALUES, _W_KP, _W_TARGETS, _W_ENDS,
    _W_ZERO, _W_SCRATCH, _W_SCRATCH_LEN, _W_WORK, _W_DT,
) = range(len(LOOP_INTS))  # fmt: skip


def _pointer_to(item: Any) -> Any:
    """An intrinsic making an address (an integer) a pointer to ``item``s, for numba.carray:
    arm_loop_step reaches its arrays by the addresses in its header, not as arguments (each
    array argument costs the call ~0.06 us of unboxing)."""

    @intrinsic
    def at(typingctx, address):  # pragma: no cover - compiled
        pointer = types.CPointer(item)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(pointer))

        return pointer(types.intp), codegen

    return at


_f8_at, _u1_at = _pointer_to(types.float64), _pointer_to(types.uint8)
_i1_at = _pointer_to(types.int8)


@_jit
def arm_loop_step(i, pending, u, h, active, status, time_us, slack, violation, ints):
    # pragma: no cover - compiled
    """simulate()'s work around the filter for a kinematic MujocoArm tracking a WaypointReference
    with TaskSpaceController, the same calls as their Python code: with ``pending``, step i - 1
    is finished (its applied input u, barrier values h and the filter's report recorded; the arm
    moved as MujocoArm.step: qvel = u on the chosen dofs, mj_integratePos; the plant data's
    kinematics, of which nothing but qpos is read until the run ends, left to the caller); then
    step i is begun: x_i read from the plant's qpos, J, z and the SVD at x_i (MujocoArm._prepare
    and phi_svd on the scratch data), z_ref (WaypointReference), u_ref (TaskSpaceController),
    and x, qpos, u_ref, z, z_ref, phi and sigma_min (as the record computes it, where
    svd_steps_into gives it) of row i recorded. x_i, u_ref, J, z and the SVD are left in
    the float buffer for the filter. ``ints`` holds the header LOOP_INTS (the arrays' addresses
    among it), then the blocks it points to; the caller keeps those arrays alive.

    Returns BEGUN, PYTHON_STEP (step i left to the Python loop: x_i, J, z_ref or u_ref not
    finite, or LAPACK failed) or NO_STEP (i is past the record's last row)."""
    n, m, d, k = ints[_N], ints[_M], ints[_D], ints[_K]
    rec = carray(_f8_at(ints[_P_VALUES]), (ints[_ROWS], ints[_WIDTH]))
    ws = carray(_f8_at(ints[_P_WS]), ints[_WS_SIZE])
    qpos = carray(_f8_at(ints[_P_QPOS]), ints[_NQ])
    site = ints[ints[_SITE] : ints[_SITE] + 5 + 2 * n + d]  # arm_site_state's block
    q_adr, dof_adr = site[5 : 5 + n], site[5 + n : 5 + 2 * n]
    if pending:
        r = i - 1
        rec_active = carray(_u1_at(ints[_P_ACTIVE]), (ints[_ROWS], k))
        rec_status = carray(_i1_at(ints[_P_STATUS]), ints[_ROWS])
        qvel = carray(_f8_at(ints[_P_QVEL]), ints[_NV])
        for j in range(m):
            rec[r, ints[_C_U] + j] = u[j]
        for j in range(k):
            rec[r, ints[_C_H] + j] = h[j]
            rec_active[r, j] = 1 if active[j] else 0
        rec_status[r] = status
        rec[r, ints[_C_TIME_US]] = time_us
        rec[r, ints[_C_SLACK]] = slack
        rec[r, ints[_C_VIOLATION]] = violation
        for j in range(qvel.size):
            qvel[j] = 0.0
        for j in range(m):
            qvel[dof_adr[j]] = u[j]
        _mj_integrate_pos(ints[_MODEL], qpos.ctypes.data, qvel.ctypes.data, ws[ints[_W_DT]])
        ints[_DONE] = i
    if i >= ints[_ROWS]:
        return NO_STEP
    wx, wj, wz = ints[_W_X], ints[_W_J], ints[_W_Z]
    x = ws[wx : wx + n]
    total = 0.0
    for j in range(n):
        x[j] = qpos[q_adr[j]]
        total += x[j]
    if not np.isfinite(total):
        return PYTHON_STEP
    jacobian = ws[wj : wj + d * m].reshape((d, m))
    z = ws[wz : wz + d]
    scratch_qpos = carray(_f8_at(ints[_P_SCRATCH_QPOS]), ints[_NQ])
    jac = carray(_f8_at(ints[_P_JAC]), (6, ints[_NV]))
    site_xpos = carray(_f8_at(ints[_P_SITE_XPOS]), (ints[_NSITE], 3))
    arm_site_state(x, scratch_qpos, jac, site_xpos, jacobian, z, site)
    kk = min(d, m)
    su = ws[ints[_W_U] : ints[_W_U] + d * kk].reshape((d, kk))
    ss = ws[ints[_W_S] : ints[_W_S] + kk]
    svt = ws[ints[_W_VT] : ints[_W_VT] + kk * m].reshape((kk, m))
    scratch = ws[ints[_W_SCRATCH] : ints[_W_SCRATCH] + ints[_W_SCRATCH_LEN]]
    iwork = ints[ints[_IWORK] : ints[_IWORK] + ints[_IWORK_LEN]]
    svd_ints = ints[ints[_SVD] : ints[_SVD] + len(SVD_INTS)]
    values = ws[ints[_W_VALUES] : ints[_W_VALUES] + kk]
    if svd_steps_into(jacobian, scratch, iwork, svd_ints, su, ss, svt, values) != 0:
        return PYTHON_STEP
    # WaypointReference: bisect.bisect_right(ends, t), capped at the last waypoint
    t = i * ws[ints[_W_DT]]
    ends = ws[ints[_W_ENDS] : ints[_W_ENDS] + ints[_WAYPOINTS]]
    lo, hi = 0, ends.size
    while lo < hi:
        mid = (lo + hi) // 2
        if t < ends[mid]:
            hi = mid
        else:
            lo = mid + 1
    seg = min(lo, ends.size - 1)
    z_ref = ws[ints[_W_TARGETS] + seg * d : ints[_W_TARGETS] + (seg + 1) * d]
    zero = ws[ints[_W_ZERO] : ints[_W_ZERO] + d]
    kp = ws[ints[_W_KP] : ints[_W_KP] + d]
    u_ref = ws[ints[_W_U_REF] : ints[_W_U_REF] + m]
    work = ws[ints[_W_WORK] : ints[_W_WORK] + 2 * d + kk * (d + m) + m * d]
    tracking_into(su, ss, svt, zero, kp, z_ref, z, PINV_RCOND, work, u_ref)
    # the loop's check: one sum of both
    total = 0.0
    for j in range(d):
        total += z_ref[j]
    for j in range(m):
        total += u_ref[j]
    if not np.isfinite(total):
        return PYTHON_STEP
    rec[i, ints[_C_SIGMA]] = values[kk - 1]  # (NaN if not computed: the record's own SVD)
    for j in range(n):
        rec[i, ints[_C_X] + j] = x[j]
    for j in range(qpos.size):
        rec[i, ints[_C_QPOS] + j] = qpos[j]
    for j in range(m):
        rec[i, ints[_C_U_REF] + j] = u_ref[j]
    for j in range(d):
        rec[i, ints[_C_Z] + j] = z[j]
        rec[i, ints[_C_Z_REF] + j] = z_ref[j]
        for c in range(m):
            rec[i, ints[_C_PHI] + j * m + c] = jacobian[j, c]
    return BEGUN
