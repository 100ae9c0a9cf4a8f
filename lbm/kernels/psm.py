"""Fused pull collide-and-stream with partially saturated cells (Eqs. 20-24).

Row blocks that contain no solid take the plain BGK path of :mod:`lbm.kernels.rows`; the
others the two-solid PSM collision. Hydrodynamic forces and torques are accumulated in
the same pass, per chunk of z planes, from the pre-collision moments (see
:func:`lbm.kernels.rows.force_block`), and the unstable cells of the instability check are
counted, both over the cells of ``box`` only.
"""

import numpy as np
from numba import njit, prange

from lbm.kernels.rows import (
    OPT,
    R_RHO,
    R_U2,
    S,
    block_has_solid,
    block_scratch,
    box_range,
    collide_block,
    count_unstable,
    force_block,
    inverse_period,
    row_buffer,
    row_offsets,
    solid_block,
    store_block,
)
from lbm.kernels.stores import LINE_BYTES, STREAM_MIN_BYTES, flush_rows, line_offset
from lbm.lattice import Q


@njit(parallel=True, cache=True, **OPT)
def psm_step(f, g, tau, omega_m, eps, ids, centres, vels, omegas, period, box, acc, u2_limit,
             stats):
    """One PSM time step ``g = collide(stream(f))``, periodic on every axis.

    Parameters
    ----------
    f, g : (Q, nz, ny, nx) float64 or float32, C-contiguous
        Shifted populations, previous (read) and new (written).
    tau : float
        Relaxation time.
    omega_m : float
        Odd-moment rate (``1/tau`` for BGK; TRT otherwise).
    eps, ids : (2, nz, ny, nx) float32 / int32, C-contiguous
        Per-cell covering fractions and particle indices (:mod:`lbm.solids`).
    centres, vels, omegas : (N, 3) float64
        Particle state in lattice units (see :func:`lbm.kernels.rows.solid_row`).
    period : (3,) float64
        Periodic box length per axis (0 = not periodic) for the minimum image.
    box : (4,) int64
        ``x0, x1, y0, y1``: the cells this kernel answers for, ``x0 <= x < x1``, ``y0 <= y <
        y1`` (all z): forces and unstable cells come from them only (as in
        :func:`lbm.kernels.bgk.bgk_step`).
    acc : (nchunk, N, 6) float64, out
        Zeroed here; force (0:3) and torque (3:6) sums, lattice units, per chunk of z
        planes. The planes are split into ``nchunk`` fixed contiguous chunks, each summed
        in order, so the result does not depend on thread scheduling (bit-reproducible
        restarts, for any thread count); ``nchunk`` of at least the thread count
        balances the load.
    u2_limit, stats
        As in :func:`lbm.kernels.bgk.bgk_step`.
    """
    nz, ny, nx = f.shape[1], f.shape[2], f.shape[3]
    omega = 1.0 / tau
    tm = tau - 0.5
    iperiod = inverse_period(period)
    ff = f.reshape(-1)
    gg = g.reshape(-1)
    stream = g.nbytes >= STREAM_MIN_BYTES
    off = line_offset(gg)
    epsf = eps.reshape(-1)
    idsf = ids.reshape(-1)
    vol = nz * ny * nx
    acc[:] = 0.0
    nchunk = acc.shape[0]
    for c in prange(nchunk):
        ob = row_buffer(f)
        offs = np.empty(Q, np.int64)
        wrap = np.empty(Q, np.int64)
        base = np.empty(Q, np.int64)
        pend = np.empty(Q * LINE_BYTES // 4, f.dtype)
        pnext = np.full(Q, -1, np.int64)
        scratch = block_scratch()
        for z in range(c * nz // nchunk, (c + 1) * nz // nchunk):
            stats[z] = 0.0
            for y in range(ny):
                row_offsets(z, y, nz, ny, nx, wrap, base)
                for xb in range(0, nx, S):
                    n = min(S, nx - xb)
                    lo, hi = box_range(box, y, xb, n)
                    e0 = (z * ny + y) * nx + xb
                    if block_has_solid(epsf, e0, vol, n):
                        m1, m = solid_block(epsf, idsf, e0, vol, n, xb, y, z, tm, centres,
                                            vels, omegas, period, iperiod, ob, scratch)
                        collide_block(ff, wrap, offs, xb, n, nx, ob, omega, omega_m, True)
                        force_block(ob, idsf, e0, vol, lo, hi, xb, y, z, centres, period,
                                    iperiod, acc, c, scratch, m1, m)
                    else:
                        collide_block(ff, wrap, offs, xb, n, nx, ob, omega, omega_m, False)
                    stats[z] += count_unstable(ob, R_RHO * S + lo, R_U2 * S + lo, hi - lo,
                                               u2_limit)
                    store_block(ob, gg, base, xb, n, stream, off, pend, pnext)
        if stream:
            flush_rows(gg, off, pend, pnext)
