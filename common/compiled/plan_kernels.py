"""The numba-compiled pieces of :mod:`common.compiled.fastplan` (imported only when the
kernel is first needed; top-level functions so that numba's on-disk cache works)."""

import math

import numba
import numpy as np

from common.compiled import toy_chain

_njit = numba.njit(cache=True, fastmath=False, nogil=True)


@_njit
def kin(q, placements, axes, ee, idx, J, p, R):
    """World end-effector p, R and the 6 × n active Jacobian [linear; angular]."""
    nq = q.size
    T = np.eye(4)
    origins = np.zeros((nq, 3))
    w = np.zeros((nq, 3))
    for j in range(nq):
        T = T @ placements[j]
        ax = axes[j]
        # the joint axis in the world, then the rotation about it by q[j]
        for r in range(3):
            origins[j, r] = T[r, 3]
            w[j, r] = T[r, 0] * ax[0] + T[r, 1] * ax[1] + T[r, 2] * ax[2]
        c, s = math.cos(q[j]), math.sin(q[j])
        Rj = np.eye(4)
        if ax[2] == 1.0:
            Rj[0, 0], Rj[0, 1], Rj[1, 0], Rj[1, 1] = c, -s, s, c
        elif ax[1] == 1.0:
            Rj[0, 0], Rj[0, 2], Rj[2, 0], Rj[2, 2] = c, s, -s, c
        else:
            Rj[1, 1], Rj[1, 2], Rj[2, 1], Rj[2, 2] = c, -s, s, c
        T = T @ Rj
    T = T @ ee
    for r in range(3):
        p[r] = T[r, 3]
        for c2 in range(3):
            R[r, c2] = T[r, c2]
    for k in range(idx.size):
        j = idx[k]
        dx, dy, dz = p[0] - origins[j, 0], p[1] - origins[j, 1], p[2] - origins[j, 2]
        wx, wy, wz = w[j, 0], w[j, 1], w[j, 2]
        J[0, k] = wy * dz - wz * dy
        J[1, k] = wz * dx - wx * dz
        J[2, k] = wx * dy - wy * dx
        J[3, k] = wx
        J[4, k] = wy
        J[5, k] = wz


@_njit
def mu_grad(J, g):
    """μ = sqrt(det JᵀJ) and its exact gradient (the chain formula of
    objectives._manip_grad_chain); returns μ, or -1 when JᵀJ is not positive."""
    n = J.shape[1]
    G = J.T @ J
    L = np.zeros((n, n))
    for i in range(n):  # Cholesky
        for k in range(i + 1):
            s = G[i, k]
            for m in range(k):
                s -= L[i, m] * L[k, m]
            if i == k:
                if s <= 0.0:
                    return -1.0
                L[i, i] = math.sqrt(s)
            else:
                L[i, k] = s / L[k, k]
    mu = 1.0
    for i in range(n):
        mu *= L[i, i]
    # W = J G⁻¹ (6 × n): solve G Xᵀ = Jᵀ column by column
    W = np.zeros((6, n))
    y = np.zeros(n)
    x = np.zeros(n)
    for r in range(6):
        for i in range(n):
            s = J[r, i]
            for m in range(i):
                s -= L[i, m] * y[m]
            y[i] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = y[i]
            for m in range(i + 1, n):
                s -= L[m, i] * x[m]
            x[i] = s / L[i, i]
        for i in range(n):
            W[r, i] = x[i]
    c = np.zeros((3, n))
    d = np.zeros((3, n))
    for i in range(n):
        jv0, jv1, jv2 = J[0, i], J[1, i], J[2, i]
        w0, w1, w2 = J[3, i], J[4, i], J[5, i]
        a0, a1, a2 = W[0, i], W[1, i], W[2, i]
        b0, b1, b2 = W[3, i], W[4, i], W[5, i]
        c[0, i] = (jv1 * a2 - jv2 * a1) + (w1 * b2 - w2 * b1)
        c[1, i] = (jv2 * a0 - jv0 * a2) + (w2 * b0 - w0 * b2)
        c[2, i] = (jv0 * a1 - jv1 * a0) + (w0 * b1 - w1 * b0)
        d[0, i] = w1 * a2 - w2 * a1
        d[1, i] = w2 * a0 - w0 * a2
        d[2, i] = w0 * a1 - w1 * a0
    for k in range(n):
        tail0 = tail1 = tail2 = 0.0
        for i in range(k, n):
            tail0 += c[0, i]
            tail1 += c[1, i]
            tail2 += c[2, i]
        head0 = head1 = head2 = 0.0
        for i in range(k):
            head0 += d[0, i]
            head1 += d[1, i]
            head2 += d[2, i]
        g[k] = mu * (
            J[3, k] * tail0
            + J[4, k] * tail1
            + J[5, k] * tail2
            - J[0, k] * head0
            - J[1, k] * head1
            - J[2, k] * head2
        )
    return mu


@_njit
def task_rows(J, ax, ay, r):
    """The rows of ``J_zφ``: ``Jz`` and ``Jφ = (ay ωx − ax ωy) / r`` (zero at r = 0)."""
    n = J.shape[1]
    A0 = J[2].copy()
    A1 = np.zeros(n)
    if r > 0.0:
        for k in range(n):
            A1[k] = (ay / r) * J[3, k] - (ax / r) * J[4, k]
    return A0, A1


@_njit
def _gram_inverse(A0, A1, dls_threshold, dls_damping):
    """``(A Aᵀ + k² I)⁻¹`` of the 2 × n ``A`` (4.26) as ``(ok, i00, i01, i11)``."""
    a = b = c = 0.0
    for k in range(A0.size):
        a += A0[k] * A0[k]
        b += A0[k] * A1[k]
        c += A1[k] * A1[k]
    if dls_threshold > 0.0 and dls_damping > 0.0:
        smin2 = 0.5 * (a + c) - math.sqrt(0.25 * (a - c) ** 2 + b * b)
        t2 = dls_threshold * dls_threshold
        if smin2 < t2:
            k2 = (1.0 - max(smin2, 0.0) / t2) * dls_damping * dls_damping
            a += k2
            c += k2
    det = a * c - b * b
    if det == 0.0 or not math.isfinite(det):
        return False, 0.0, 0.0, 0.0
    return True, c / det, -b / det, a / det


@_njit
def plan_kernel(q0, chain, gains, flags, zref, out):
    """The iteration; returns (iterations, reason code, final q): reason 0 steps,
    1 tolerance, 2 diverged, 3 singular, 4 non-positive JᵀJ (fall back).

    ``chain = (placements, axes, ee, idx)``; ``gains = [z_f, φd, Kz, Kφ, k_H, α,
    tolerance, gradient_tolerance, dls_threshold, dls_damping]``; ``flags = [n_max,
    adaptive, use_ref]``; ``zref = (zd, żd)``; ``out = (Q, QD, Hs, EZ, EP)``, filled."""
    placements, axes, ee, idx = chain
    z_f, phi_d, Kz, Kphi, k_H, alpha = gains[0], gains[1], gains[2], gains[3], gains[4], gains[5]
    tolerance, gradient_tolerance, dls_threshold, dls_damping = (
        gains[6],
        gains[7],
        gains[8],
        gains[9],
    )
    n_max, adaptive, use_ref = flags[0], flags[1] != 0, flags[2] != 0
    zd_arr, zdd_arr = zref
    Q, QD, Hs, EZ, EP = out
    n = idx.size
    q = q0.copy()
    J = np.zeros((6, n))
    p = np.zeros(3)
    R = np.zeros((3, 3))
    g = np.zeros(n)
    for i in range(n_max):
        kin(q, placements, axes, ee, idx, J, p, R)
        H = mu_grad(J, g)
        if H < 0.0:
            return i, 4, q
        ax, ay, az = R[0, 2], R[1, 2], R[2, 2]
        r = math.hypot(ax, ay)
        z = p[2]
        phi = math.atan2(r, -az)
        if use_ref:
            ez, zdd = zd_arr[i] - z, zdd_arr[i]
        else:
            ez, zdd = z_f - z, 0.0
        ephi = phi_d - phi
        if not (math.isfinite(H) and math.isfinite(ez) and math.isfinite(ephi)):
            return i, 2, q
        Hs[i], EZ[i], EP[i] = H, ez, ephi
        Q[i] = q
        A0, A1 = task_rows(J, ax, ay, r)  # A = J_zφ (2 × n)
        ok, i00, i01, i11 = _gram_inverse(A0, A1, dls_threshold, dls_damping)
        if not ok:
            return i, 3, q
        # Ap = Aᵀ Ginv (n × 2); null_g = g − Ap (A g)
        Ag0 = Ag1 = 0.0
        for k in range(n):
            Ag0 += A0[k] * g[k]
            Ag1 += A1[k] * g[k]
        u0, u1 = Kz * ez + zdd, Kphi * ephi
        nrm2 = 0.0
        qd = np.zeros(n)
        for k in range(n):
            ap0 = A0[k] * i00 + A1[k] * i01
            ap1 = A0[k] * i01 + A1[k] * i11
            ng = g[k] - (ap0 * Ag0 + ap1 * Ag1)
            nrm2 += ng * ng
            qd[k] = ap0 * u0 + ap1 * u1 + k_H * ng
        if adaptive and (
            abs(ez) < tolerance and abs(ephi) < tolerance
            and k_H * math.sqrt(nrm2) < gradient_tolerance
        ):  # fmt: skip
            return i, 1, q
        for k in range(n):
            QD[i, idx[k]] = qd[k]
            q[idx[k]] += alpha * qd[k]
    return n_max, 0, q


def warm_up() -> None:
    """Compile (or load from the cache) every signature the planner uses."""
    q = np.zeros(2)
    z = np.zeros(1)
    Q, QD = np.zeros((2, 2)), np.zeros((1, 2))
    Hs, EZ, EP = np.zeros(1), np.zeros(1), np.zeros(1)
    gains = np.array([0.5, 0.5, 1.0, 1.0, 1.0, 0.01, 1e-6, 1e-4, 0.0, 0.0])
    plan_kernel(q + 0.3, toy_chain(), gains, np.array([1, 0, 0], dtype=np.int64), (z, z),
            (Q, QD, Hs, EZ, EP))  # fmt: skip
