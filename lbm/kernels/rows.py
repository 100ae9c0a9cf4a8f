"""Row-level building blocks of the fused pull collide-and-stream (Eqs. 11-15, 20-22).

A *row* is one line of cells ``(z, y, x0:x1)``. Every stage is a short loop over x with
unit stride, so LLVM vectorises it; the per-row scratch arrays live in L1/L2:

* ``buf``  (Q, nx) float64: shifted populations ``f_i - w_i`` pulled into the row,
* ``mom``  (5, nx) float64: ``drho = rho - 1``, ``ux``, ``uy``, ``uz``, ``rho`` (Eqs. 11-12),
* ``sol``  (9, nx) float64: PSM weights and solid velocities, see :func:`solid_row`.

Shifted equilibrium (Eq. 15 minus ``w_i``)::

    ft_i^eq = w_i (drho + rho (3 e.u + 9/2 (e.u)^2 - 3/2 u.u))

Directions are processed in opposite pairs ``(q, OPP[q])`` so the odd part ``3 w rho e.u``
is computed once.
"""

import numpy as np
from numba import njit

from lbm.kernels import FASTMATH
from lbm.lattice import OPP, E, Q, W

PAIRS = np.array([q for q in range(1, Q) if q < OPP[q]], dtype=np.int64)
EF = E.astype(np.float64)


@njit(cache=True, fastmath=FASTMATH)
def gather_row_periodic(f, z, y, buf):
    """Pull (stream) the row ``(z, y, :)``: ``buf[q, x] = f[q, z-ez, y-ey, x-ex]``, periodic.

    No modulo in the x loop: the wrapped end cell is copied separately.
    """
    nz, ny, nx = f.shape[1], f.shape[2], f.shape[3]
    for q in range(Q):
        zs = z - E[q, 2]
        if zs < 0:
            zs += nz
        elif zs >= nz:
            zs -= nz
        ys = y - E[q, 1]
        if ys < 0:
            ys += ny
        elif ys >= ny:
            ys -= ny
        src = f[q, zs, ys]
        b = buf[q]
        ex = E[q, 0]
        if ex == 0:
            for x in range(nx):
                b[x] = src[x]
        elif ex == 1:
            b[0] = src[nx - 1]
            for x in range(1, nx):
                b[x] = src[x - 1]
        else:
            for x in range(nx - 1):
                b[x] = src[x + 1]
            b[nx - 1] = src[0]


@njit(cache=True, fastmath=FASTMATH)
def moments_row(buf, x0, x1, mom):
    """Density and velocity (Eqs. 11-12) of cells ``x0:x1`` from shifted populations."""
    drho, ux, uy, uz, rho = mom[0], mom[1], mom[2], mom[3], mom[4]
    for x in range(x0, x1):
        drho[x] = 0.0
        ux[x] = 0.0
        uy[x] = 0.0
        uz[x] = 0.0
    for q in range(Q):
        b = buf[q]
        ex, ey, ez = EF[q, 0], EF[q, 1], EF[q, 2]
        for x in range(x0, x1):
            v = b[x]
            drho[x] += v
            ux[x] += ex * v
            uy[x] += ey * v
            uz[x] += ez * v
    for x in range(x0, x1):
        r = 1.0 + drho[x]
        rho[x] = r
        inv = 1.0 / r
        ux[x] *= inv
        uy[x] *= inv
        uz[x] *= inv


@njit(cache=True, fastmath=FASTMATH)
def row_stats(mom, x0, x1, stats):
    """Fold ``min rho``, ``max u.u`` and ``sum rho`` (NaN-propagating) of the row into ``stats``."""
    drho, ux, uy, uz, rho = mom[0], mom[1], mom[2], mom[3], mom[4]
    rmin = stats[0]
    u2max = stats[1]
    rsum = 0.0
    for x in range(x0, x1):
        u2 = ux[x] * ux[x] + uy[x] * uy[x] + uz[x] * uz[x]
        rmin = min(rmin, rho[x])
        u2max = max(u2max, u2)
        rsum += drho[x] + u2
    stats[0] = rmin
    stats[1] = u2max
    stats[2] += rsum


@njit(cache=True, fastmath=FASTMATH)
def collide_bgk_row(buf, x0, x1, mom, omega, omega_m, out, z, y):
    """BGK collision (Eq. 13) of cells ``x0:x1``; writes ``out[q, z, y, x]`` (shifted).

    With ``omega_m != omega`` this is the two-relaxation-time (TRT) variant: the even
    part of each pair relaxes with ``omega = 1/tau`` (viscosity), the odd part with
    ``omega_m``; ``omega_m == omega`` is exactly BGK.
    """
    drho, ux, uy, uz, rho = mom[0], mom[1], mom[2], mom[3], mom[4]
    o0 = out[0, z, y]
    b0 = buf[0]
    w0 = W[0]
    for x in range(x0, x1):
        usq = ux[x] * ux[x] + uy[x] * uy[x] + uz[x] * uz[x]
        feq = w0 * (drho[x] - 1.5 * rho[x] * usq)
        o0[x] = b0[x] + omega * (feq - b0[x])
    for p in range(PAIRS.shape[0]):
        q = PAIRS[p]
        o = OPP[q]
        wq = W[q]
        ex, ey, ez = EF[q, 0], EF[q, 1], EF[q, 2]
        bq = buf[q]
        bo = buf[o]
        oq = out[q, z, y]
        oo = out[o, z, y]
        for x in range(x0, x1):
            r = rho[x]
            eu = ex * ux[x] + ey * uy[x] + ez * uz[x]
            usq = ux[x] * ux[x] + uy[x] * uy[x] + uz[x] * uz[x]
            even = wq * (drho[x] + r * (4.5 * eu * eu - 1.5 * usq))
            odd = wq * 3.0 * r * eu
            fq = bq[x]
            fo = bo[x]
            dp = omega * (even - 0.5 * (fq + fo))
            dm = omega_m * (odd - 0.5 * (fq - fo))
            oq[x] = fq + dp + dm
            oo[x] = fo + dp - dm


@njit(cache=True, fastmath=FASTMATH)
def solid_row(eps, ids, z, y, x0, x1, mom, tau, centres, vels, omegas, period, sol, acc, tid,
              fx0, fx1):
    """Prepare the partially saturated cells data of a row; accumulate Eqs. (23)-(24).

    Parameters
    ----------
    eps : (2, nz, ny, nx) float32
        Covering fraction of the (up to) two particles of each cell; ``eps[0]+eps[1] <= 1``.
    ids : (2, nz, ny, nx) int32
        Particle index of each slot (ignored where ``eps == 0``).
    mom : (5, nx) moments of the row (pre-collision).
    tau : float
        Relaxation time.
    centres, vels, omegas : (N, 3) float64
        Particle centre (cell-index coordinates: cell x has centre x), velocity (dx/dt)
        and angular velocity (1/dt), lattice units.
    period : (3,) float64
        Box length per axis for the minimum image, or 0 for a non-periodic axis.
    sol : (9, nx) float64, out
        ``sol[0]`` total weight ``B(eps_1+eps_2, tau)`` (Eq. 22); ``sol[1+4s]`` weight of
        slot s, ``B eps_s / (eps_1+eps_2)``; ``sol[2+4s:5+4s]`` solid velocity of slot s,
        ``U_s = v + omega x r`` with ``r`` from the particle centre to the cell centre.
    acc : (nchunk, N, 6) float64, in/out
        Per-chunk sums of the hydrodynamic force (0:3) and torque (3:6) on each particle.
        Per cell and slot, ``sum_i Omega_i^S e_i = rho (U_s - u)`` (Eq. 20 summed), so the
        force on the particle is ``B_s rho (u - U_s)`` (Eq. 23 with the sign of the
        reaction) and the torque ``r x F`` (Eq. 24).
    tid : int
        Chunk index into ``acc`` (see :func:`lbm.kernels.psm.psm_step`).
    fx0, fx1 : int
        Forces are accumulated only for cells ``fx0 <= x < fx1`` (cells whose update is
        redone by the wall pass, or that lie inside a platen, are excluded by the caller).

    Returns
    -------
    bool : whether any cell of the row is (partly) solid.
    """
    any_solid = False
    tm = tau - 0.5
    for x in range(x0, x1):
        e1 = np.float64(eps[0, z, y, x])
        e2 = np.float64(eps[1, z, y, x])
        et = e1 + e2
        for k in range(9):
            sol[k, x] = 0.0
        if et <= 0.0:
            continue
        any_solid = True
        bt = et * tm / ((1.0 - et) + tm)
        sol[0, x] = bt
        r_ = mom[4, x]
        for s in range(2):
            es = e1 if s == 0 else e2
            k = 1 + 4 * s
            if es <= 0.0:
                continue
            b = bt * es / et
            p = ids[s, z, y, x]
            rx = x - centres[p, 0]
            ry = y - centres[p, 1]
            rz = z - centres[p, 2]
            if period[0] > 0.0:
                rx -= period[0] * np.rint(rx / period[0])
            if period[1] > 0.0:
                ry -= period[1] * np.rint(ry / period[1])
            if period[2] > 0.0:
                rz -= period[2] * np.rint(rz / period[2])
            vx = vels[p, 0] + omegas[p, 1] * rz - omegas[p, 2] * ry
            vy = vels[p, 1] + omegas[p, 2] * rx - omegas[p, 0] * rz
            vz = vels[p, 2] + omegas[p, 0] * ry - omegas[p, 1] * rx
            sol[k, x] = b
            sol[k + 1, x] = vx
            sol[k + 2, x] = vy
            sol[k + 3, x] = vz
            if x < fx0 or x >= fx1:
                continue
            fx = b * r_ * (mom[1, x] - vx)
            fy = b * r_ * (mom[2, x] - vy)
            fz = b * r_ * (mom[3, x] - vz)
            acc[tid, p, 0] += fx
            acc[tid, p, 1] += fy
            acc[tid, p, 2] += fz
            acc[tid, p, 3] += ry * fz - rz * fy
            acc[tid, p, 4] += rz * fx - rx * fz
            acc[tid, p, 5] += rx * fy - ry * fx
    return any_solid


@njit(cache=True, fastmath=FASTMATH)
def collide_psm_row(buf, x0, x1, mom, sol, omega, omega_m, out, z, y):
    """Partially saturated cells collision (Eqs. 20-21, two solids superposed).

    ``f_i+ = f_i + (1 - B) (f_i^eq(u) - f_i)/tau
    + sum_s B_s [f_-i - f_i + f_i^eq(rho, U_s) - f_-i^eq(rho, u)]``
    with ``B = sum_s B_s`` from :func:`solid_row`. Writes ``out[q, z, y, x0:x1]``. The
    fluid part is TRT when ``omega_m != omega`` (see :func:`collide_bgk_row`).
    """
    drho, ux, uy, uz, rho = mom[0], mom[1], mom[2], mom[3], mom[4]
    bt, b1, b2 = sol[0], sol[1], sol[5]
    v1x, v1y, v1z, v2x, v2y, v2z = sol[2], sol[3], sol[4], sol[6], sol[7], sol[8]
    o0 = out[0, z, y]
    bf0 = buf[0]
    w0 = W[0]
    for x in range(x0, x1):
        r = rho[x]
        usq = ux[x] * ux[x] + uy[x] * uy[x] + uz[x] * uz[x]
        s1 = v1x[x] * v1x[x] + v1y[x] * v1y[x] + v1z[x] * v1z[x]
        s2 = v2x[x] * v2x[x] + v2y[x] * v2y[x] + v2z[x] * v2z[x]
        feq = w0 * (drho[x] - 1.5 * r * usq)
        fs = w0 * (bt[x] * drho[x] - 1.5 * r * (b1[x] * s1 + b2[x] * s2))
        # rest direction: f_-0 = f_0, so Omega^S_0 = f^eq_0(U_s) - f^eq_0(u)
        o0[x] = bf0[x] + (1.0 - bt[x]) * omega * (feq - bf0[x]) + fs - bt[x] * feq
    for p in range(PAIRS.shape[0]):
        q = PAIRS[p]
        o = OPP[q]
        wq = W[q]
        ex, ey, ez = EF[q, 0], EF[q, 1], EF[q, 2]
        bq = buf[q]
        bo = buf[o]
        oq = out[q, z, y]
        oo = out[o, z, y]
        for x in range(x0, x1):
            r = rho[x]
            eu = ex * ux[x] + ey * uy[x] + ez * uz[x]
            usq = ux[x] * ux[x] + uy[x] * uy[x] + uz[x] * uz[x]
            even = wq * (drho[x] + r * (4.5 * eu * eu - 1.5 * usq))
            odd = wq * 3.0 * r * eu
            e1 = ex * v1x[x] + ey * v1y[x] + ez * v1z[x]
            e2 = ex * v2x[x] + ey * v2y[x] + ez * v2z[x]
            s1 = v1x[x] * v1x[x] + v1y[x] * v1y[x] + v1z[x] * v1z[x]
            s2 = v2x[x] * v2x[x] + v2y[x] * v2y[x] + v2z[x] * v2z[x]
            # sum_s B_s f^eq(rho, U_s), even and odd parts
            seven = wq * (bt[x] * drho[x]
                          + r * (b1[x] * (4.5 * e1 * e1 - 1.5 * s1)
                                 + b2[x] * (4.5 * e2 * e2 - 1.5 * s2)))
            sodd = wq * 3.0 * r * (b1[x] * e1 + b2[x] * e2)
            fq = bq[x]
            fo = bo[x]
            sb = bt[x]
            dp = (1.0 - sb) * omega * (even - 0.5 * (fq + fo))
            dm = (1.0 - sb) * omega_m * (odd - 0.5 * (fq - fo))
            oq[x] = fq + dp + dm + sb * (fo - fq) + seven + sodd - sb * (even - odd)
            oo[x] = fo + dp - dm + sb * (fq - fo) + seven - sodd - sb * (even + odd)
