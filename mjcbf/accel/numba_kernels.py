"""The numba backend's compiled functions (``pip install 'mjcbf[fast]'``).

Imported only when the numba backend is selected (:func:`mjcbf.accel.set_backend`). Each
function has a numpy reference with the same meaning in the module that uses it; the tests
compare the two with tolerances (``tests/test_kernels.py``). Compiled on first use and cached
on disk by numba: the first process pays a few seconds, later ones ~1 s to load them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mjcbf.accel import NOT_FINITE, UNREACHABLE

#: sweeps of Jacobi rotations before the SVD kernel gives up (the caller then asks LAPACK);
#: a 7x7 converges in 5-7
SVD_MAX_SWEEPS = 40
#: a column pair counts as orthogonal when |w_p . w_q| <= SVD_TOLERANCE |w_p| |w_q|
SVD_TOLERANCE = 1e-15

jit = njit(cache=True, nogil=True)


@jit
def svd_into(a, u, s, vt, w, v):  # pragma: no cover - compiled
    """Thin SVD of a (d, m), d >= m, by one-sided Jacobi: u (d, m), s (m,) descending,
    vt (m, m); w (d, m) and v (m, m) are scratch. False if it did not converge, a
    singular value is 0, or a is not finite (the caller then uses LAPACK)."""
    d, m = a.shape
    for i in range(d):
        for j in range(m):
            w[i, j] = a[i, j]
    for i in range(m):
        for j in range(m):
            v[i, j] = 1.0 if i == j else 0.0
    converged = False
    for _sweep in range(SVD_MAX_SWEEPS):
        rotated = False
        for p in range(m - 1):
            for q in range(p + 1, m):
                app = 0.0
                aqq = 0.0
                apq = 0.0
                for i in range(d):
                    app += w[i, p] * w[i, p]
                    aqq += w[i, q] * w[i, q]
                    apq += w[i, p] * w[i, q]
                if not abs(apq) > SVD_TOLERANCE * math.sqrt(app * aqq):
                    continue
                rotated = True
                zeta = (aqq - app) / (2.0 * apq)
                t = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                sn = c * t
                for i in range(d):
                    wp = w[i, p]
                    wq = w[i, q]
                    w[i, p] = c * wp - sn * wq
                    w[i, q] = sn * wp + c * wq
                for i in range(m):
                    vp = v[i, p]
                    vq = v[i, q]
                    v[i, p] = c * vp - sn * vq
                    v[i, q] = sn * vp + c * vq
        if not rotated:
            converged = True
            break
    if not converged:
        return False
    norms = np.empty(m)
    for j in range(m):
        acc = 0.0
        for i in range(d):
            acc += w[i, j] * w[i, j]
        norms[j] = math.sqrt(acc)
    order = np.argsort(-norms)
    for k in range(m):
        j = order[k]
        sj = norms[j]
        if not (sj > 0.0 and math.isfinite(sj)):
            return False
        s[k] = sj
        for i in range(d):
            u[i, k] = w[i, j] / sj
        for i in range(m):
            vt[k, i] = v[i, j]
    return True


@jit
def jacobian_derivatives(jac, cols, turns, rows, out):  # pragma: no cover - compiled
    """out[k, r, i] = d J[rows[r], i] / d q_k from the point's Jacobian jac (6, nv) (see
    mjcbf.systems.jacobian_derivatives.JacobianDerivatives): for k = i or an ancestor of i the
    twist of i turned by w_k, (w_k x v_i, w_k x w_i); otherwise (w_i x v_k, 0)."""
    n = cols.shape[0]
    d = rows.shape[0]
    full = np.empty(6)
    for k in range(n):
        ck = cols[k]
        vk0, vk1, vk2 = jac[0, ck], jac[1, ck], jac[2, ck]
        wk0, wk1, wk2 = jac[3, ck], jac[4, ck], jac[5, ck]
        for i in range(n):
            ci = cols[i]
            v0, v1, v2 = jac[0, ci], jac[1, ci], jac[2, ci]
            w0, w1, w2 = jac[3, ci], jac[4, ci], jac[5, ci]
            if turns[k, i]:
                full[0] = wk1 * v2 - wk2 * v1
                full[1] = wk2 * v0 - wk0 * v2
                full[2] = wk0 * v1 - wk1 * v0
                full[3] = wk1 * w2 - wk2 * w1
                full[4] = wk2 * w0 - wk0 * w2
                full[5] = wk0 * w1 - wk1 * w0
            else:
                full[0] = w1 * vk2 - w2 * vk1
                full[1] = w2 * vk0 - w0 * vk2
                full[2] = w0 * vk1 - w1 * vk0
                full[3] = 0.0
                full[4] = 0.0
                full[5] = 0.0
            for r in range(d):
                out[k, r, i] = full[rows[r]]


@jit
def eigenvalue_rows(u, s, vt, dphi, eps):  # pragma: no cover - compiled
    """(h, grad) of h_i = s_i^2 - eps, ascending: grad[i, j] = 2 s_i u_i^T dphi_j v_i."""
    d, kk = u.shape
    n = dphi.shape[0]
    m = vt.shape[1]
    h = np.empty(kk)
    grad = np.empty((kk, n))
    for a in range(kk):
        i = kk - 1 - a  # ascending order: the smallest singular value first
        si = s[i]
        h[a] = si * si - eps
        for j in range(n):
            acc = 0.0
            for r in range(d):
                ur = u[r, i]
                row = 0.0
                for c in range(m):
                    row += dphi[j, r, c] * vt[i, c]
                acc += ur * row
            grad[a, j] = 2.0 * si * acc
    return h, grad


@jit
def assemble_qp(a, b, phi, weight, gamma, reg, v, C, l, H, g, scale):  # pragma: no cover
    """The filter's normalized QP in place (see SafetyFilter._fill): scale_i = |a_i|
    (1 where below 1e-12), C[:, :m] = a / scale, l = b / scale (at least -1e20 where b is
    -inf), H[:m, :m] = Q / (trace Q / m) + reg I with Q = phi^T W phi + gamma (I when Q is
    0), g[:m] = -H v. Returns (flags, size): UNREACHABLE if a row has no input gradient,
    plus NOT_FINITE if C or H holds an inf or NaN (or l a NaN); size = max(|v|, l, 0)."""
    k, m = a.shape
    d = phi.shape[0]
    unreachable = False
    total = 0.0  # of C, l and H: finite only if every entry is
    for i in range(k):
        acc = 0.0
        for j in range(m):
            acc += a[i, j] * a[i, j]
        sc = math.sqrt(acc)
        if sc < 1e-12:  # NaN stays NaN: the filter's checks report it
            unreachable = True
            sc = 1.0
        scale[i] = sc
        for j in range(m):
            cij = a[i, j] / sc
            C[i, j] = cij
            total += cij
        li = b[i] / sc
        li = -1e20 if li < -1e20 else li  # NaN stays NaN
        l[i] = li
        if li != li:  # a NaN bound (an infinite one is allowed)
            total += li
    # W phi, then phi^T (W phi)
    wphi = np.empty((d, m))
    for r in range(d):
        for j in range(m):
            acc = 0.0
            for c in range(d):
                acc += weight[r, c] * phi[c, j]
            wphi[r, j] = acc
    trace = 0.0
    for i in range(m):
        for j in range(m):
            acc = gamma[i, j]
            for r in range(d):
                acc += phi[r, i] * wphi[r, j]
            H[i, j] = acc
        trace += H[i, i]
    q_scale = trace / m
    for i in range(m):
        for j in range(m):
            if q_scale > 0.0:
                H[i, j] = H[i, j] / q_scale
            else:
                H[i, j] = 1.0 if i == j else 0.0
        H[i, i] += reg
    for i in range(m):
        acc = 0.0
        for j in range(m):
            hij = H[i, j]
            total += hij
            acc += hij * v[j]
        g[i] = -acc
    # the size of the answer (see SafetyFilter.filter): |v| or a row's demand
    size = 0.0
    for j in range(m):
        size = max(size, abs(v[j]))
    for i in range(k):
        size = max(size, l[i])
    flags = (UNREACHABLE if unreachable else 0) | (0 if math.isfinite(total) else NOT_FINITE)
    return flags, size


@jit
def clipped_margins(x, lower, upper, bounded, C, l, u, margin):  # pragma: no cover
    """u = x[:m] clipped into [lower, upper] (when bounded) and margin = C[:, :m] u - l
    (see SafetyFilter._clipped_margins); returns the least margin (+inf without rows), NaN
    when x[:m] is not finite."""
    m = u.shape[0]
    for j in range(m):
        xj = x[j]
        if not math.isfinite(xj):
            return math.nan
        if bounded:
            xj = min(max(xj, lower[j]), upper[j])
        u[j] = xj
    worst = math.inf
    for i in range(C.shape[0]):
        acc = 0.0
        for j in range(m):
            acc += C[i, j] * u[j]
        mi = acc - l[i]
        margin[i] = mi
        worst = min(worst, mi)
    return worst


@jit
def pinv_times(u, s, vt, z, rcond):  # pragma: no cover - compiled
    """phi^+ z from phi's thin SVD: vt^T diag(1/s) u^T z, singular values at or below
    rcond * max(s) taken as 0 (numpy.linalg.pinv's cutoff)."""
    d, kk = u.shape
    m = vt.shape[1]
    smax = 0.0
    for i in range(kk):
        smax = max(smax, s[i])
    cutoff = rcond * smax
    out = np.zeros(m)
    for i in range(kk):
        if not s[i] > cutoff:
            continue
        acc = 0.0
        for r in range(d):
            acc += u[r, i] * z[r]
        y = acc / s[i]
        for j in range(m):
            out[j] += vt[i, j] * y
    return out


@jit
def least_margin(a, b, v):  # pragma: no cover - compiled
    """min_i (a_i . v - b_i), NaN if any row's margin is NaN."""
    least = np.inf
    for i in range(a.shape[0]):
        acc = 0.0
        for j in range(a.shape[1]):
            acc += a[i, j] * v[j]
        mi = acc - b[i]
        if mi != mi:
            return mi
        least = min(least, mi)
    return least


@jit
def quat_of(x, y, z):  # pragma: no cover - compiled
    # mjcbf.systems.orientation._quat_of
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-12:
        return 1.0, 0.5 * x, 0.5 * y, 0.5 * z
    k = math.sin(0.5 * angle) / angle
    return math.cos(0.5 * angle), k * x, k * y, k * z


@jit
def pose_error(z_ref, z, rot_index, rot_axes, err):  # pragma: no cover - compiled
    """err = z_ref - z, its rotation rows the rotation vector of R_ref R^T (see
    MujocoArm.task_error; the operations of orientation_error_of)."""
    for i in range(z.shape[0]):
        err[i] = z_ref[i] - z[i]
    rr = np.zeros(3)
    rc = np.zeros(3)
    for k in range(rot_index.shape[0]):
        rr[rot_axes[k]] = z_ref[rot_index[k]]
        rc[rot_axes[k]] = z[rot_index[k]]
    aw, ax, ay, az = quat_of(rr[0], rr[1], rr[2])
    bw, bx, by, bz = quat_of(rc[0], rc[1], rc[2])
    bx, by, bz = -bx, -by, -bz
    w = aw * bw - ax * bx - ay * by - az * bz
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    zz = aw * bz + ax * by - ay * bx + az * bw
    # mjcbf.systems.orientation._rotvec_of
    if w < 0.0:
        w, x, y, zz = -w, -x, -y, -zz
    sn = math.sqrt(x * x + y * y + zz * zz)
    if sn < 1e-12:
        e0, e1, e2 = 2.0 * x, 2.0 * y, 2.0 * zz
    else:
        kk = 2.0 * math.atan2(sn, w) / sn
        e0, e1, e2 = kk * x, kk * y, kk * zz
    for k in range(rot_index.shape[0]):
        a = rot_axes[k]
        err[rot_index[k]] = e0 if a == 0 else (e1 if a == 1 else e2)
