"""Row-level building blocks of the fused pull collide-and-stream (Eqs. 11-15, 20-22).

A *row* is one line of cells ``(z, y, x0:x1)``. Two sets of building blocks live here:

* The **fast path** of the bulk kernels :func:`lbm.kernels.bgk.bgk_step` and
  :func:`lbm.kernels.psm.psm_step` (second half of this module): each cell is computed fully
  unrolled from the 15 populations read straight from ``f``, in the storage type (float32 or
  float64), into one flat row buffer ``ob`` of that type with the compile-time row stride
  :data:`S` (rows: populations, moments, PSM solid data; see ``R_*``), which one copy loop per
  direction then writes to ``g`` (with non-temporal line stores on large grids,
  :mod:`lbm.kernels.stores`).
* The **general row functions** used by the platen pass (:mod:`lbm.walls`) on a list of ``n``
  cells of one z plane (the perimeter cells of the fluid rectangle), on scratch arrays indexed
  by the cell's place ``k`` in the list: ``buf`` (Q, n) pulled shifted populations, ``mom``
  (6, n) ``drho, ux, uy, uz, rho, u.u`` (Eqs. 11-12), ``sol`` (9, n) PSM weights and solid
  velocities (:func:`solid_row`), ``out`` (Q, n) the collided populations.

Both count the cells that fail the instability check (:func:`unstable`,
:func:`count_unstable`) from the pre-collision moments of the cells they are responsible for.

Both compute the same collisions; tests/lbm/test_collision.py checks the fast path against a
numpy transcription of the equations.

Shifted equilibrium (Eq. 15 minus ``w_i``)::

    ft_i^eq = w_i (drho + rho (3 e.u + 9/2 (e.u)^2 - 3/2 u.u))

Directions are processed in opposite pairs ``(q, OPP[q])`` so the odd part ``3 w rho e.u``
is computed once.
"""

import numpy as np
from numba import njit, types, uint64
from numba.extending import overload

from lbm.kernels import FASTMATH, OPT, ROW
from lbm.kernels.intrinsics import LINE_BYTES, stream_line, typed
from lbm.kernels.stores import empty_on_line
from lbm.lattice import OPP, W_FP32, E, Q, W

PAIRS = np.array([q for q in range(1, Q) if q < OPP[q]], dtype=np.int64)
EF = E.astype(np.float64)


#: rows of the perimeter moments ``mom`` (:func:`moments_row`) that the instability check reads
M_RHO, M_U2 = 4, 5


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", _nrt=False)
def moments_row(buf, n, mom):
    """Density, velocity (Eqs. 11-12) and ``u.u`` of the first ``n`` cells from shifted
    populations into ``mom`` (6, >= n): ``drho, ux, uy, uz, rho, u.u``."""
    drho, ux, uy, uz, rho, u2 = mom[0], mom[1], mom[2], mom[3], mom[4], mom[5]
    for x in range(n):
        drho[x] = 0.0
        ux[x] = 0.0
        uy[x] = 0.0
        uz[x] = 0.0
    for q in range(Q):
        b = buf[q]
        ex, ey, ez = EF[q, 0], EF[q, 1], EF[q, 2]
        for x in range(n):
            v = b[x]
            drho[x] += v
            ux[x] += ex * v
            uy[x] += ey * v
            uz[x] += ez * v
    for x in range(n):
        r = 1.0 + drho[x]
        rho[x] = r
        inv = 1.0 / r
        ux[x] *= inv
        uy[x] *= inv
        uz[x] *= inv
        u2[x] = ux[x] * ux[x] + uy[x] * uy[x] + uz[x] * uz[x]


@njit(cache=True, fastmath=FASTMATH, _nrt=False)
def solid_row(eps, ids, z, cells, n, mom, tau, centres, vels, omegas, period, sol, acc, tid):
    """Prepare the partially saturated cells data of the cells ``cells[:n]`` (``y, x``) of
    plane ``z``; accumulate Eqs. (23)-(24).

    Parameters
    ----------
    eps : (2, nz, ny, nx) float32
        Covering fraction of the (up to) two particles of each cell; ``eps[0]+eps[1] <= 1``.
    ids : (2, nz, ny, nx) int32
        Particle index of each slot (ignored where ``eps == 0``).
    mom : (6, n) moments of the cells (pre-collision, :func:`moments_row`).
    tau : float
        Relaxation time.
    centres, vels, omegas : (N, 3) float64
        Particle centre (cell-index coordinates: cell x has centre x), velocity (dx/dt)
        and angular velocity (1/dt), lattice units.
    period : (3,) float64
        Box length per axis for the minimum image, or 0 for a non-periodic axis.
    sol : (9, n) float64, out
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
    """
    tm = tau - 0.5
    for k in range(n):
        y, x = cells[k, 0], cells[k, 1]
        e1 = np.float64(eps[0, z, y, x])
        e2 = np.float64(eps[1, z, y, x])
        et = e1 + e2
        for j in range(9):
            sol[j, k] = 0.0
        if et <= 0.0:
            continue
        bt = solid_weight(et, tm)
        sol[0, k] = bt
        r_ = mom[4, k]
        for s in range(2):
            es = e1 if s == 0 else e2
            j = 1 + 4 * s
            if es <= 0.0:
                continue
            b = bt * es / et
            p = ids[s, z, y, x]
            rx, ry, rz = lever_arm(centres, p, z, y, x, period)
            vx, vy, vz = rigid_velocity(vels, omegas, p, rx, ry, rz)
            sol[j, k] = b
            sol[j + 1, k] = vx
            sol[j + 2, k] = vy
            sol[j + 3, k] = vz
            _add_cell_force(acc, tid, p, b * r_, mom[1, k], mom[2, k], mom[3, k], vx, vy, vz,
                            rx, ry, rz)


@njit(inline="always")
def solid_weight(et, tm):
    """``B(eps, tau)`` of Eq. (22) for a cell covered ``et`` in all, ``tm = tau - 1/2``."""
    return et * tm / ((1.0 - et) + tm)


@njit(inline="always")
def lever_arm(centres, p, z, y, x, period):
    """``r`` from the centre of particle ``p`` to cell ``(z, y, x)``, the minimum image on the
    periodic axes (``period`` > 0)."""
    rx = x - centres[p, 0]
    ry = y - centres[p, 1]
    rz = z - centres[p, 2]
    if period[0] > 0.0:
        rx -= period[0] * np.rint(rx / period[0])
    if period[1] > 0.0:
        ry -= period[1] * np.rint(ry / period[1])
    if period[2] > 0.0:
        rz -= period[2] * np.rint(rz / period[2])
    return rx, ry, rz


@njit(cache=True, fastmath=FASTMATH, _nrt=False)
def collide_psm_row(buf, n, mom, sol, omega, omega_m, out):
    """Partially saturated cells collision (Eqs. 20-21, two solids superposed).

    ``f_i+ = f_i + (1 - B) (f_i^eq(u) - f_i)/tau
    + sum_s B_s [f_-i - f_i + f_i^eq(rho, U_s) - f_-i^eq(rho, u)]``
    with ``B = sum_s B_s`` from :func:`solid_row` (``B = 0``: the BGK collision, Eq. 13, up to
    rounding), of the first ``n`` cells into ``out[q, :n]``. ``u.u`` is recomputed here, not
    read from ``mom``: read from there, the decomposed runs of ``tests/lbm/mpi_walls_check.py``
    were no longer bit-identical to serial (8e-17 apart; why, not found). The fluid part is the
    two-relaxation-time (TRT) variant when ``omega_m != omega``: the even part of each pair
    relaxes with ``omega = 1/tau`` (viscosity), the odd part with ``omega_m``; ``omega_m ==
    omega`` is exactly BGK.
    """
    drho, ux, uy, uz, rho = mom[0], mom[1], mom[2], mom[3], mom[4]
    bt, b1, b2 = sol[0], sol[1], sol[5]
    v1x, v1y, v1z, v2x, v2y, v2z = sol[2], sol[3], sol[4], sol[6], sol[7], sol[8]
    o0 = out[0]
    bf0 = buf[0]
    w0 = W[0]
    for x in range(n):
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
        oq = out[q]
        oo = out[o]
        for x in range(n):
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


# ---- fast path of the bulk kernels (bgk_step, psm_step) ---------------------------------------
# Why it looks like this (each item measured to block LLVM's loop vectoriser):
# * ``error_model="numpy"``: the default "python" model puts a ZeroDivisionError branch on
#   ``1.0 / rho`` ("early exit loop").
# * Stores go to ONE flat row buffer at the compile-time row stride ``S`` (rows of a 2-D array
#   sit at a run-time stride: "unsafe dependent memory operations"); then one plain copy loop
#   per direction writes ``g``. ``S`` is not a multiple of 512 doubles (4 KiB): 15 rows 8 KiB
#   apart alias in the L1 sets (1024 -> 1032: 9.9 -> 4.2 ns/cell for the collision). It is a
#   multiple of 16, so that every row of the buffer starts on a 64-byte line in fp32 as well as
#   fp64 (:func:`row_buffer`; 1032 -> 1040: in-place fp32 BGK / PSM at 160^3 +5% / +4%).
# * Indices are cast to ``uint64``: numba wraps negative signed indices, which turns the loads
#   into gathers.
# * The 15 pulled populations are read straight from ``f`` at per-row offsets (no gather
#   copy); the two end cells of a row, whose x neighbour wraps, take a second one-cell pass.
# * Each cell is computed fully unrolled over the 15 directions.

S = 1040
#: rows of the flat row buffer: populations 0..14, then the cell moments, then PSM solid data
R_RHO, R_UX, R_UY, R_UZ, R_U2 = 15, 16, 17, 18, 19
R_BT, R_B1, R_V1, R_B2, R_V2 = 20, 21, 22, 25, 26  # R_V1/R_V2: x, y, z in three rows each
NROW = 29
W0, W1, W7 = float(W[0]), float(W[1]), float(W[7])
W0_FP32, W1_FP32, W7_FP32 = float(W_FP32[0]), float(W_FP32[1]), float(W_FP32[7])
EX = E[:, 0].copy()
EY = E[:, 1].copy()
EZ = E[:, 2].copy()
# the unrolled cell functions hard-code this ordering of lattice.py
assert E.tolist() == [[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1],
                      [0, 0, -1], [1, 1, 1], [1, 1, -1], [1, -1, 1], [1, -1, -1], [-1, 1, 1],
                      [-1, 1, -1], [-1, -1, 1], [-1, -1, -1]]


@njit(inline="always", **OPT)
def row_buffer(like):
    """A flat ``NROW * S`` row buffer of the type of array ``like``, starting on a 64-byte line
    (:func:`lbm.kernels.stores.empty_on_line`)."""
    return empty_on_line(NROW * S, like.dtype)


def cell_weights(like):
    """The rest, axis and diagonal weights in the type of ``like``: :data:`lbm.lattice.W`
    in float64, :data:`lbm.lattice.W_FP32` (summing to exactly 1, so that the collision
    keeps the mass) in float32."""
    if np.asarray(like).dtype == np.float32:
        return np.float32(W0_FP32), np.float32(W1_FP32), np.float32(W7_FP32)
    return W0, W1, W7


@overload(cell_weights, inline="always")
def _cell_weights(like):
    if like == types.float32:
        return lambda like: (np.float32(W0_FP32), np.float32(W1_FP32), np.float32(W7_FP32))
    if like == types.float64:
        return lambda like: (W0, W1, W7)
    return None


@njit(inline="always", **OPT)
def _moments15(f0, f1, f2, f3, f4, f5, f6, f7, f8, f9, f10, f11, f12, f13, f14):
    """``drho, rho, ux, uy, uz, u.u`` of one cell (Eqs. 11-12) from shifted populations."""
    drho = ((f0 + f1 + f2 + f3 + f4 + f5 + f6)
            + (f7 + f8 + f9 + f10 + f11 + f12 + f13 + f14))
    jx = (f1 - f2) + ((f7 + f8 + f9 + f10) - (f11 + f12 + f13 + f14))
    jy = (f3 - f4) + ((f7 + f8 + f11 + f12) - (f9 + f10 + f13 + f14))
    jz = (f5 - f6) + ((f7 + f9 + f11 + f13) - (f8 + f10 + f12 + f14))
    one = typed(1.0, f0)
    rho = one + drho
    inv = one / rho
    ux, uy, uz = jx * inv, jy * inv, jz * inv
    return drho, rho, ux, uy, uz, ux * ux + uy * uy + uz * uz


@njit(inline="always", **OPT)
def _pair(fq, fo, w, eu, a, k, c, h, hm):
    """BGK/TRT collision of the pair ``(q, -q)``, ``eu = e_q . u`` (TRT: see collide_psm_row).

    Split into the parts even and odd in ``e_q`` (``a = omega base``, ``k = 9/2 omega rho``,
    ``c = 3 omega_m rho``, ``h = omega / 2``, ``hm = omega_m / 2``)::

        even: omega (feq+ - (fq + fo)/2) = w (a + k eu^2) - h (fq + fo)
        odd:  omega_m (feq- - (fq - fo)/2) = w c eu - hm (fq - fo)
    """
    sym = w * (a + k * eu * eu) - h * (fq + fo)
    anti = w * c * eu - hm * (fq - fo)
    return fq + sym + anti, fo + sym - anti


@njit(inline="always", **OPT)
def _bgk15(f0, f1, f2, f3, f4, f5, f6, f7, f8, f9, f10, f11, f12, f13, f14, omega, omega_m):
    """BGK/TRT collision of one cell (Eq. 13); returns the 15 populations, rho, u and u.u.

    Computes in the type of the populations (float32 or float64), as do all cell functions.
    """
    drho, rho, ux, uy, uz, u2 = _moments15(f0, f1, f2, f3, f4, f5, f6, f7, f8, f9, f10, f11,
                                           f12, f13, f14)
    w0, w1, w7 = cell_weights(f0)
    h = typed(0.5, f0)
    base = drho - typed(1.5, f0) * rho * u2
    a = omega * base
    k = typed(4.5, f0) * omega * rho
    c = typed(3.0, f0) * omega_m * rho
    hp, hm = h * omega, h * omega_m
    g0 = f0 + (w0 * a - omega * f0)
    g1, g2 = _pair(f1, f2, w1, ux, a, k, c, hp, hm)
    g3, g4 = _pair(f3, f4, w1, uy, a, k, c, hp, hm)
    g5, g6 = _pair(f5, f6, w1, uz, a, k, c, hp, hm)
    g7, g14 = _pair(f7, f14, w7, ux + uy + uz, a, k, c, hp, hm)
    g8, g13 = _pair(f8, f13, w7, ux + uy - uz, a, k, c, hp, hm)
    g9, g12 = _pair(f9, f12, w7, ux - uy + uz, a, k, c, hp, hm)
    g10, g11 = _pair(f10, f11, w7, ux - uy - uz, a, k, c, hp, hm)
    return (g0, g1, g2, g3, g4, g5, g6, g7, g8, g9, g10, g11, g12, g13, g14,
            rho, ux, uy, uz, u2)


@njit(inline="always", **OPT)
def _psm_pair(fq, fo, w, eu, e1, e2, cb, k, r3, ke, ko, b1, b2, h, hm):
    """PSM collision of the pair ``(q, -q)`` (see collide_psm_row); ``e_s = e_q . U_s``.

    The fluid part, ``(1 - B)`` times the BGK/TRT pair of :func:`_pair`, plus
    ``sum_s B_s Omega^S`` (Eq. 20), regrouped into the parts even and odd in ``e_q``::

        even: w (cb + k (ke eu^2 + b1 e1^2 + b2 e2^2)) - h (fq + fo)
        odd:  w r3 (ko eu + b1 e1 + b2 e2) - hm (fq - fo)

    with ``oe = (1 - B) omega``, ``om = (1 - B) omega_m``, ``cb = (oe - B) base + bases``,
    ``k = 9/2 rho``, ``r3 = 3 rho``, ``ke = oe - B``, ``ko = om + B``, ``h = oe / 2``,
    ``hm = om / 2 + B`` (``base``, ``bases``: see :func:`_psm15`).
    """
    sym = w * (cb + k * (ke * eu * eu + b1 * e1 * e1 + b2 * e2 * e2)) - h * (fq + fo)
    anti = w * r3 * (ko * eu + b1 * e1 + b2 * e2) - hm * (fq - fo)
    return fq + sym + anti, fo + sym - anti


@njit(inline="always", **OPT)
def _psm15(f0, f1, f2, f3, f4, f5, f6, f7, f8, f9, f10, f11, f12, f13, f14, omega, omega_m,
           bt, b1, b2, v1x, v1y, v1z, v2x, v2y, v2z):
    """Two-solid PSM collision of one cell (Eqs. 20-22); returns as :func:`_bgk15`.

    ``base = drho - 3/2 rho u.u`` and ``bases = B drho - 3/2 rho sum_s B_s U_s.U_s`` are the
    velocity-independent parts of the equilibria, ``w (base + 9/2 rho (e.u)^2 + 3 rho e.u)``.
    """
    drho, rho, ux, uy, uz, u2 = _moments15(f0, f1, f2, f3, f4, f5, f6, f7, f8, f9, f10, f11,
                                           f12, f13, f14)
    w0, w1, w7 = cell_weights(f0)
    c15 = typed(1.5, f0)
    h = typed(0.5, f0)
    base = drho - c15 * rho * u2
    bases = bt * drho - c15 * rho * (b1 * (v1x * v1x + v1y * v1y + v1z * v1z)
                                     + b2 * (v2x * v2x + v2y * v2y + v2z * v2z))
    oe = (typed(1.0, f0) - bt) * omega
    om = (typed(1.0, f0) - bt) * omega_m
    ke, ko = oe - bt, om + bt
    cb = ke * base + bases
    k, r3 = typed(4.5, f0) * rho, typed(3.0, f0) * rho
    hp, hm = h * oe, h * om + bt
    # rest direction: f_-0 = f_0, so Omega^S_0 = f^eq_0(U_s) - f^eq_0(u)
    g0 = f0 + (w0 * cb - oe * f0)
    g1, g2 = _psm_pair(f1, f2, w1, ux, v1x, v2x, cb, k, r3, ke, ko, b1, b2, hp, hm)
    g3, g4 = _psm_pair(f3, f4, w1, uy, v1y, v2y, cb, k, r3, ke, ko, b1, b2, hp, hm)
    g5, g6 = _psm_pair(f5, f6, w1, uz, v1z, v2z, cb, k, r3, ke, ko, b1, b2, hp, hm)
    g7, g14 = _psm_pair(f7, f14, w7, ux + uy + uz, v1x + v1y + v1z, v2x + v2y + v2z,
                        cb, k, r3, ke, ko, b1, b2, hp, hm)
    g8, g13 = _psm_pair(f8, f13, w7, ux + uy - uz, v1x + v1y - v1z, v2x + v2y - v2z,
                        cb, k, r3, ke, ko, b1, b2, hp, hm)
    g9, g12 = _psm_pair(f9, f12, w7, ux - uy + uz, v1x - v1y + v1z, v2x - v2y + v2z,
                        cb, k, r3, ke, ko, b1, b2, hp, hm)
    g10, g11 = _psm_pair(f10, f11, w7, ux - uy - uz, v1x - v1y - v1z, v2x - v2y - v2z,
                         cb, k, r3, ke, ko, b1, b2, hp, hm)
    return (g0, g1, g2, g3, g4, g5, g6, g7, g8, g9, g10, g11, g12, g13, g14,
            rho, ux, uy, uz, u2)


@njit(inline="always", **OPT)
def _store_cell(ob, x, r):
    """Write the result tuple of a cell function to column ``x`` of the row buffer."""
    ob[uint64(x)] = r[0]
    ob[uint64(S + x)] = r[1]
    ob[uint64(2 * S + x)] = r[2]
    ob[uint64(3 * S + x)] = r[3]
    ob[uint64(4 * S + x)] = r[4]
    ob[uint64(5 * S + x)] = r[5]
    ob[uint64(6 * S + x)] = r[6]
    ob[uint64(7 * S + x)] = r[7]
    ob[uint64(8 * S + x)] = r[8]
    ob[uint64(9 * S + x)] = r[9]
    ob[uint64(10 * S + x)] = r[10]
    ob[uint64(11 * S + x)] = r[11]
    ob[uint64(12 * S + x)] = r[12]
    ob[uint64(13 * S + x)] = r[13]
    ob[uint64(14 * S + x)] = r[14]
    ob[uint64(R_RHO * S + x)] = r[15]
    ob[uint64(R_UX * S + x)] = r[16]
    ob[uint64(R_UY * S + x)] = r[17]
    ob[uint64(R_UZ * S + x)] = r[18]
    ob[uint64(R_U2 * S + x)] = r[19]


@njit(**ROW)
def bgk_cells(ff, offs, x0, x1, ob, omega, omega_m):
    """BGK/TRT of local cells ``x0 <= x < x1`` of a row block; pulled ``f_q = ff[offs[q] + x]``.

    ``ff`` is the flattened population array, ``offs`` (15,) int64 the per-direction offsets,
    ``ob`` the flat (NROW * S) row buffer of the same type as ``ff``; writes rows 0..14 and
    R_RHO..R_U2. The arithmetic is in that type.
    """
    o0, o1, o2, o3, o4 = offs[0], offs[1], offs[2], offs[3], offs[4]
    o5, o6, o7, o8, o9 = offs[5], offs[6], offs[7], offs[8], offs[9]
    o10, o11, o12, o13, o14 = offs[10], offs[11], offs[12], offs[13], offs[14]
    om, omm = typed(omega, ff), typed(omega_m, ff)
    for x in range(x0, x1):
        r = _bgk15(ff[uint64(o0 + x)], ff[uint64(o1 + x)], ff[uint64(o2 + x)],
                   ff[uint64(o3 + x)], ff[uint64(o4 + x)], ff[uint64(o5 + x)],
                   ff[uint64(o6 + x)], ff[uint64(o7 + x)], ff[uint64(o8 + x)],
                   ff[uint64(o9 + x)], ff[uint64(o10 + x)], ff[uint64(o11 + x)],
                   ff[uint64(o12 + x)], ff[uint64(o13 + x)], ff[uint64(o14 + x)], om, omm)
        _store_cell(ob, x, r)


@njit(**ROW)
def psm_cells(ff, offs, x0, x1, ob, omega, omega_m):
    """As :func:`bgk_cells` with the PSM collision; reads the solid rows R_BT.. of ``ob``."""
    o0, o1, o2, o3, o4 = offs[0], offs[1], offs[2], offs[3], offs[4]
    o5, o6, o7, o8, o9 = offs[5], offs[6], offs[7], offs[8], offs[9]
    o10, o11, o12, o13, o14 = offs[10], offs[11], offs[12], offs[13], offs[14]
    om, omm = typed(omega, ff), typed(omega_m, ff)
    for x in range(x0, x1):
        r = _psm15(ff[uint64(o0 + x)], ff[uint64(o1 + x)], ff[uint64(o2 + x)],
                   ff[uint64(o3 + x)], ff[uint64(o4 + x)], ff[uint64(o5 + x)],
                   ff[uint64(o6 + x)], ff[uint64(o7 + x)], ff[uint64(o8 + x)],
                   ff[uint64(o9 + x)], ff[uint64(o10 + x)], ff[uint64(o11 + x)],
                   ff[uint64(o12 + x)], ff[uint64(o13 + x)], ff[uint64(o14 + x)], om, omm,
                   ob[uint64(R_BT * S + x)], ob[uint64(R_B1 * S + x)], ob[uint64(R_B2 * S + x)],
                   ob[uint64(R_V1 * S + x)], ob[uint64((R_V1 + 1) * S + x)],
                   ob[uint64((R_V1 + 2) * S + x)], ob[uint64(R_V2 * S + x)],
                   ob[uint64((R_V2 + 1) * S + x)], ob[uint64((R_V2 + 2) * S + x)])
        _store_cell(ob, x, r)


@njit(**ROW)
def row_offsets(z, y, nz, ny, nx, wrap, base):
    """Per direction: ``wrap[q]`` flat index of the pulled source row ``(q, z-ez, y-ey, 0)``
    (periodic) and ``base[q]`` of the destination row ``(q, z, y, 0)``."""
    plane = ny * nx
    vol = nz * plane
    for q in range(Q):
        zs = z - EZ[q]
        if zs < 0:
            zs += nz
        elif zs >= nz:
            zs -= nz
        ys = y - EY[q]
        if ys < 0:
            ys += ny
        elif ys >= ny:
            ys -= ny
        wrap[q] = q * vol + zs * plane + ys * nx
        base[q] = q * vol + z * plane + y * nx


@njit(**ROW)
def collide_block(ff, wrap, offs, xb, n, nx, ob, omega, omega_m, psm):
    """Collide the cells ``xb <= x < xb + n`` (n <= S) of a row into ``ob`` (local index x - xb).

    The interior takes one vectorised pass; the end cells ``x = 0`` and ``x = nx - 1``, whose
    pulled x index wraps, one pass each.
    """
    lo = 1 if xb == 0 else 0
    hi = n - 1 if xb + n == nx else n
    for q in range(Q):
        offs[q] = wrap[q] + xb - EX[q]
    if psm:
        psm_cells(ff, offs, lo, hi, ob, omega, omega_m)
    else:
        bgk_cells(ff, offs, lo, hi, ob, omega, omega_m)
    for x in (0, nx - 1):
        if xb <= x < xb + n and not lo <= x - xb < hi:
            loc = x - xb
            for q in range(Q):
                offs[q] = wrap[q] + (x - EX[q] + nx) % nx - loc
            if psm:
                psm_cells(ff, offs, loc, loc + 1, ob, omega, omega_m)
            else:
                bgk_cells(ff, offs, loc, loc + 1, ob, omega, omega_m)


@njit(**ROW)
def store_block(ob, gg, base, xb, n, stream, off, pend, pnext):
    """``g[q, z, y, xb + x] = ob[q * S + x]``, one direction at a time.

    Without ``stream``: plain copy loops. With ``stream``: non-temporal stores of whole lines
    only (:mod:`lbm.kernels.stores`; mixing ordinary stores into streamed lines halves the
    store bandwidth, measured with 15 streams). A row rarely starts or ends on a line
    boundary, so the partial line at its end waits in ``pend`` (``pnext[q]``: the index
    after it) until the next call completes it: consecutive calls of one thread must write
    consecutive cells of each direction, as the rows of a range of z planes are, and the
    thread ends with :func:`lbm.kernels.stores.flush_rows`. Only the head of the thread's
    first row, whose line is shared with another thread's cells, takes ordinary stores.
    ``off`` is the position of ``gg[0]`` in its line (:func:`lbm.kernels.stores.line_offset`).
    This function calls no helper that takes an array: numba's reference counting of such
    calls is atomic, and an atomic instruction waits for the pending non-temporal stores.
    """
    line = LINE_BYTES // gg.itemsize
    for q in range(Q):
        d0 = base[q] + xb
        s0 = q * S
        if not stream:
            for x in range(n):
                gg[uint64(d0 + x)] = ob[uint64(s0 + x)]
            continue
        pos = (off + d0) % line
        x = 0
        if pos != 0:
            x = min(line - pos, n)
            if pnext[q] == d0:
                for i in range(x):
                    pend[uint64(q * line + pos + i)] = ob[uint64(s0 + i)]
                if pos + x < line:
                    pnext[q] = d0 + x
                    continue
                stream_line(gg, uint64(d0 + x - line), pend, uint64(q * line))
                pnext[q] = -1
            else:
                for i in range(x):
                    gg[uint64(d0 + i)] = ob[uint64(s0 + i)]
        while x + line <= n:
            stream_line(gg, uint64(d0 + x), ob, uint64(s0 + x))
            x += line
        for i in range(n - x):
            pend[uint64(q * line + i)] = ob[uint64(s0 + x + i)]
        if x < n:
            pnext[q] = d0 + n


@njit(inline="always", **OPT)
def unstable(rho, u2, u2_limit):
    """1 (in the type of ``rho``) if a cell's pre-collision moments fail the instability
    check, else 0: a density that is not positive and finite, ``u.u`` above ``u2_limit``
    (``(Ma c_s)^2``, lattice units), or either NaN (every comparison with NaN is false).
    Summed over the cells in the loops of the bulk kernels, in the storage type (exact below
    2^24 cells per sum): unlike a min/max fold from stored moments, this sum stays in
    registers and vectorises (:mod:`lbm.kernels.inplace`)."""
    zero = typed(0.0, rho)
    stable = (rho > zero) & (rho < typed(np.inf, rho)) & (u2 <= u2_limit)
    return zero if stable else typed(1.0, rho)


@njit(**ROW)
def count_unstable(a, rho_at, u2_at, n, u2_limit):
    """The number of cells ``0 <= k < n`` (none if ``n <= 0``) with ``rho = a[rho_at + k]``,
    ``u.u = a[u2_at + k]`` that are :func:`unstable`, as a float64.

    ``a`` is flat: the row buffer of the pull kernels (``rho_at = R_RHO * S + lo``, ``u2_at =
    R_U2 * S + lo``) or the moments of the perimeter cells
    (:func:`lbm.walls.collide_gathered_row`). What the instability check reads
    (:func:`lbm.diagnostics.check_stats`).
    """
    limit = typed(u2_limit, a)
    count = typed(0.0, a)
    for k in range(n):
        count += unstable(a[uint64(rho_at + k)], a[uint64(u2_at + k)], limit)
    return np.float64(count)


@njit(inline="always", **OPT)
def box_range(box, y, xb, n):
    """``(lo, hi)``: the cells ``xb + lo <= x < xb + hi`` of the row block ``xb <= x < xb + n``
    of row ``y`` that lie in ``box`` (``x0, x1, y0, y1``); ``lo >= hi`` if none."""
    if box[2] <= y < box[3]:
        return max(box[0] - xb, 0), min(box[1] - xb, n)
    return 0, 0


@njit(**ROW)
def block_has_solid(epsf, e0, vol, n):
    """Whether any cell ``epsf[e0 + x]`` or ``epsf[vol + e0 + x]``, ``0 <= x < n``, is covered."""
    s = np.float32(0.0)
    for x in range(n):
        s += epsf[uint64(e0 + x)] + epsf[uint64(vol + e0 + x)]
    return s > 0.0


#: layout of the int64 scratch of a row block (:func:`block_scratch`): the list of
#: second-slot cells at 0 (:func:`second_slot_cells`), the starts of the slot-1 runs at
#: ``RUN_START`` (one more entry: the block's end) and their particles at ``RUN_KEY``
#: (:func:`slot1_runs`)
RUN_START, RUN_KEY = S, 2 * S + 1
SCRATCH = 3 * S + 1


@njit(inline="always", **OPT)
def block_scratch():
    """The int64 scratch of a row block (layout: ``RUN_START``, ``RUN_KEY``)."""
    return np.empty(SCRATCH, np.int64)


@njit(**ROW)
def slot1_runs(epsf, idsf, e0, n, scratch):
    """Cut cells ``e0 + x`` (``0 <= x < n``) into runs of one slot-1 particle, or of empty cells
    (``epsf <= 0``, particle -1); returns the number of runs ``m1``. Run ``r`` covers
    ``scratch[RUN_START + r] <= x < scratch[RUN_START + r + 1]`` with particle
    ``scratch[RUN_KEY + r]``. Branch-free: each cell writes the slot of the run it would
    start, and the count moves on only where the particle changes. :func:`solid_block` and
    :func:`force_block` both walk this list, so the runs are found once per block, not once
    per pass (and without the mispredicted exit of a search loop at the end of each run)."""
    prev = np.int64(-2)
    m1 = 0
    for x in range(n):
        key = np.int64(idsf[uint64(e0 + x)]) if epsf[uint64(e0 + x)] > 0.0 else np.int64(-1)
        scratch[uint64(RUN_START + m1)] = x
        scratch[uint64(RUN_KEY + m1)] = key
        m1 += key != prev
        prev = key
    scratch[uint64(RUN_START + m1)] = n
    return m1


@njit(inline="always", **OPT)
def _lever_x(rx0, k):
    """``r_x`` of the cell ``k`` cells after the first of a run, ``rx0 + k``, in the type of
    ``rx0`` (the first cell's minimum image; past the half period see :func:`_wrap_start`).
    ``k`` is converted from int32: AVX2 has no vector conversion of int64 to float, and the
    scalar conversions per lane had cost more than the rest of the run loops (fp32 force sums
    over one 160-cell run: 1.9 -> 1.4 ns per cell)."""
    return rx0 + typed(np.int32(k), rx0)


@njit(inline="always", **OPT)
def _wrap_start(rx0, x, end, period_x):
    """The first cell of the run ``x <= i < end`` whose lever arm ``rx0 + (i - x)`` (``rx0``
    the first cell's minimum image, float64) is past half the periodic length ``period_x``
    along x, where the minimum image is ``period_x`` less; ``end`` if none, or if x is not
    periodic (``period_x`` 0).

    Such a run is rare: :func:`lbm.solids.check_periodic_reach` keeps a sphere's reach below
    half the period, but a sphere more than ``nx - 1`` cells across covers whole rows (the
    ``drag`` case at 6 cells per diameter and solid fraction 0.216: 8-cell box), and a row's
    run then goes round the box. The run loops take ``rx0 + (i - x)`` throughout, for speed;
    their callers correct the cells from here on (a review found the torque on a spinning
    sphere 8x too large, and a spurious force, on a 10-cell periodic row it covered)."""
    if period_x <= 0.0:
        return end
    return min(end, x + int(np.floor(0.5 * period_x - rx0)) + 1)


@njit(**ROW)
def second_slot_cells(epsf, i1, n, cells):
    """Local indices ``x`` of the cells whose second slot is covered (``epsf[i1 + x] > 0``,
    ``0 <= x < n``) into ``cells[:m]`` (the start of the block scratch), in order; returns
    ``m``. Branch-free: the slot-2 runs are short (the bed of ``demlbm bench lbm``: 39 runs
    per row of 160 cells, 18% of the cells covered), so a branch on each cell would change
    direction every fourth cell."""
    m = 0
    for x in range(n):
        cells[uint64(m)] = x
        m += epsf[uint64(i1 + x)] > 0.0
    return m


@njit(**ROW)
def solid_block(epsf, idsf, e0, vol, n, xb, y, z, tm, centres, vels, omegas, period, iperiod,
                ob, scratch):
    """PSM weights and solid velocities of cells ``xb + x`` (``0 <= x < n``) into ``ob``.

    Same quantities as :func:`solid_row`; an empty slot (``eps = 0``) gets weight and velocity
    0. ``iperiod`` is ``1/period`` (0 where not periodic). The weights take one vectorised
    loop, ``B_s = eps_s tm / (1 - eps_1 - eps_2 + tm)`` (Eq. 22 times ``eps_s / (eps_1 +
    eps_2)``). The velocities ``U_s = v + omega x r`` (``r`` from the particle centre):

    * slot 1 (most cells, long runs): one branch-free loop per run of cells of one particle
      (or of empty cells, ``U_s = 0``; the runs of :func:`slot1_runs`), along which ``U_x`` is
      constant and ``U_y``, ``U_z`` depend on ``r_x`` only; computed in the type of ``ob``
      (the particle data per run in float64);
    * slot 2 (a few cells around each contact, in short runs): cell by cell in float64 over
      the list :func:`second_slot_cells` leaves in ``scratch``.

    Returns ``(m1, m)``, the number of slot-1 runs and of second-slot cells; with
    ``scratch`` they are what :func:`force_block` takes.
    """
    one, t = typed(1.0, ob), typed(tm, ob)
    zero = typed(0.0, ob)
    for x in range(n):
        e1 = typed(epsf[uint64(e0 + x)], ob)
        e2 = typed(epsf[uint64(vol + e0 + x)], ob)
        sc = t / ((one - (e1 + e2)) + t)
        ob[uint64(R_BT * S + x)] = (e1 + e2) * sc
        ob[uint64(R_B1 * S + x)] = e1 * sc
        ob[uint64(R_B2 * S + x)] = e2 * sc
        ob[uint64(R_V2 * S + x)] = zero
        ob[uint64((R_V2 + 1) * S + x)] = zero
        ob[uint64((R_V2 + 2) * S + x)] = zero
    m1 = slot1_runs(epsf, idsf, e0, n, scratch)
    for r in range(m1):
        p = scratch[uint64(RUN_KEY + r)]
        x, end = scratch[uint64(RUN_START + r)], scratch[uint64(RUN_START + r + 1)]
        rx0 = ux = uy = uz = ky = kz = 0.0  # U = (ux, uy + ky r_x, uz + kz r_x)
        wrap = end
        if p >= 0:
            rx0, ry, rz = _min_image(xb + x - centres[p, 0], y - centres[p, 1],
                                     z - centres[p, 2], period, iperiod)
            ux, uy, uz = rigid_velocity(vels, omegas, p, 0.0, ry, rz)  # U at r_x = 0
            ky, kz = omegas[p, 2], -omegas[p, 1]
            wrap = _wrap_start(rx0, x, end, period[0])
        rx0, ux, uy, uz, ky, kz = (typed(rx0, ob), typed(ux, ob), typed(uy, ob),
                                   typed(uz, ob), typed(ky, ob), typed(kz, ob))
        for i in range(x, end):
            rx = _lever_x(rx0, i - x)
            ob[uint64(R_V1 * S + i)] = ux
            ob[uint64((R_V1 + 1) * S + i)] = uy + ky * rx
            ob[uint64((R_V1 + 2) * S + i)] = uz + kz * rx
        for i in range(wrap, end):  # past the half period: r_x is a period less
            ob[uint64((R_V1 + 1) * S + i)] -= ky * typed(period[0], ob)
            ob[uint64((R_V1 + 2) * S + i)] -= kz * typed(period[0], ob)
    m = second_slot_cells(epsf, vol + e0, n, scratch)
    for k in range(m):
        i = scratch[uint64(k)]
        p = idsf[uint64(vol + e0 + i)]
        rx, ry, rz = _min_image(xb + i - centres[p, 0], y - centres[p, 1], z - centres[p, 2],
                                period, iperiod)
        vx, vy, vz = rigid_velocity(vels, omegas, p, rx, ry, rz)
        ob[uint64(R_V2 * S + i)] = typed(vx, ob)
        ob[uint64((R_V2 + 1) * S + i)] = typed(vy, ob)
        ob[uint64((R_V2 + 2) * S + i)] = typed(vz, ob)
    return m1, m


@njit(**OPT)
def inverse_period(period):
    """(3,) ``1 / period`` on the periodic axes, 0 where ``period`` is 0 (not periodic)."""
    iperiod = np.zeros(3)
    for a in range(3):
        if period[a] > 0.0:
            iperiod[a] = 1.0 / period[a]
    return iperiod


@njit(inline="always", **OPT)
def rigid_velocity(vels, omegas, p, rx, ry, rz):
    """``U = v + omega x r`` of particle ``p`` at ``r`` from its centre."""
    return (vels[p, 0] + omegas[p, 1] * rz - omegas[p, 2] * ry,
            vels[p, 1] + omegas[p, 2] * rx - omegas[p, 0] * rz,
            vels[p, 2] + omegas[p, 0] * ry - omegas[p, 1] * rx)


@njit(inline="always", **OPT)
def _min_image(rx, ry, rz, period, iperiod):
    """Minimum image of ``r`` on the periodic axes (``iperiod = 1/period``, 0 if not periodic)."""
    return (rx - period[0] * np.rint(rx * iperiod[0]), ry - period[1] * np.rint(ry * iperiod[1]),
            rz - period[2] * np.rint(rz * iperiod[2]))


@njit(**ROW)
def force_block(ob, idsf, e0, vol, x0, x1, xb, y, z, centres, period, iperiod, acc, chunk,
                scratch, m1, m):
    """Eqs. (23)-(24) of local cells ``x0 <= x < x1`` into ``acc[chunk]`` (as :func:`solid_row`).

    Reads the pre-collision moments, the slot weights and the solid velocities of ``ob``. Slot
    1: the cells of one run of a particle (the ``m1`` runs :func:`solid_block` left in
    ``scratch``, cut to ``x0:x1``) are summed in one vectorised reduction in the type of
    ``ob``, then added to ``acc`` (float64) once. Along a run ``r_y`` and ``r_z`` are
    constant, so the torque ``sum r x F`` needs only ``sum F`` and ``sum r_x F_y``, ``sum r_x
    F_z`` (five sums instead of six, fewer products per cell). Slot 2: cell by cell in
    float64, over the ``m`` cells of the list in ``scratch``.
    """
    for r in range(m1):
        p = scratch[uint64(RUN_KEY + r)]
        x = max(scratch[uint64(RUN_START + r)], x0)
        end = min(scratch[uint64(RUN_START + r + 1)], x1)
        if p >= 0 and x < end:
            rx0, ry, rz = _min_image(xb + x - centres[p, 0], y - centres[p, 1],
                                     z - centres[p, 2], period, iperiod)
            wrap = _wrap_start(rx0, x, end, period[0])
            rx0, ry, rz = typed(rx0, ob), typed(ry, ob), typed(rz, ob)
            zero = typed(0.0, ob)
            sx = sy = sz = qy = qz = zero
            for i in range(x, end):
                rx = _lever_x(rx0, i - x)
                fx, fy, fz = _slot1_force(ob, i)
                sx += fx
                sy += fy
                sz += fz
                qy += rx * fy
                qz += rx * fz
            for i in range(wrap, end):  # past the half period: r_x is a period less
                fx, fy, fz = _slot1_force(ob, i)
                qy -= typed(period[0], ob) * fy
                qz -= typed(period[0], ob) * fz
            tx, ty, tz = ry * sz - rz * sy, rz * sx - qz, qy - ry * sx
            _add6(acc, chunk, p, sx, sy, sz, tx, ty, tz)
    for k in range(m):
        i = scratch[uint64(k)]
        if i < x0 or i >= x1:
            continue
        p = idsf[uint64(vol + e0 + i)]
        rx, ry, rz = _min_image(xb + i - centres[p, 0], y - centres[p, 1], z - centres[p, 2],
                                period, iperiod)
        _add_cell_force(acc, chunk, p, np.float64(ob[uint64(R_B2 * S + i)])
                        * np.float64(ob[uint64(R_RHO * S + i)]),
                        np.float64(ob[uint64(R_UX * S + i)]), np.float64(ob[uint64(R_UY * S + i)]),
                        np.float64(ob[uint64(R_UZ * S + i)]), np.float64(ob[uint64(R_V2 * S + i)]),
                        np.float64(ob[uint64((R_V2 + 1) * S + i)]),
                        np.float64(ob[uint64((R_V2 + 2) * S + i)]), rx, ry, rz)


@njit(inline="always", **OPT)
def _slot1_force(ob, i):
    """Eq. (23) of the first slot of column ``i`` of the row buffer: ``B_1 rho (u - U_1)``."""
    br = ob[uint64(R_B1 * S + i)] * ob[uint64(R_RHO * S + i)]
    return (br * (ob[uint64(R_UX * S + i)] - ob[uint64(R_V1 * S + i)]),
            br * (ob[uint64(R_UY * S + i)] - ob[uint64((R_V1 + 1) * S + i)]),
            br * (ob[uint64(R_UZ * S + i)] - ob[uint64((R_V1 + 2) * S + i)]))


@njit(inline="always", **OPT)
def _add_cell_force(acc, chunk, p, b_rho, ux, uy, uz, vx, vy, vz, rx, ry, rz):
    """Add one cell's Eqs. (23)-(24) to particle ``p``: ``F = B_s rho (u - U_s)`` and
    ``r x F`` (see :func:`solid_row`)."""
    fx = b_rho * (ux - vx)
    fy = b_rho * (uy - vy)
    fz = b_rho * (uz - vz)
    _add6(acc, chunk, p, fx, fy, fz, ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx)


@njit(inline="always", **OPT)
def _add6(acc, chunk, p, sx, sy, sz, tx, ty, tz):
    a = acc[chunk, p]
    a[0] += sx
    a[1] += sy
    a[2] += sz
    a[3] += tx
    a[4] += ty
    a[5] += tz
