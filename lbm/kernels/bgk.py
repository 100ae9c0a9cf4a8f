"""Fused pull collide-and-stream, plain BGK (Eqs. 11-15), periodic on every axis."""

import numpy as np
from numba import njit, prange

from lbm.kernels import first_call_scheduled
from lbm.kernels.rows import (
    OPT,
    R_RHO,
    R_U2,
    S,
    box_range,
    collide_block,
    count_unstable,
    row_buffer,
    row_offsets,
    store_block,
)
from lbm.kernels.stores import LINE_BYTES, STREAM_MIN_BYTES, flush_rows, line_offset
from lbm.lattice import Q


@njit(parallel=True, cache=True, **OPT)
def bgk_kernel(f, g, omega, omega_m, box, u2_limit, stats):
    """One time step ``g = collide(stream(f))`` on the whole box; called as :data:`bgk_step`.

    Parameters
    ----------
    f : (Q, nz, ny, nx) float64 or float32, C-contiguous
        Shifted post-collision populations of the previous step (read only).
    g : same as ``f``
        Receives the shifted post-collision populations of this step.
    omega : float
        ``1 / tau``.
    omega_m : float
        Odd-moment rate; ``omega`` for BGK, see :func:`lbm.kernels.rows.collide_psm_row`.
    box : (4,) int64
        ``x0, x1, y0, y1``: the cells this kernel answers for, ``x0 <= x < x1``, ``y0 <= y <
        y1`` (all z), the only ones whose unstable cells it counts: the interior of the fluid
        rectangle with platens (the wall pass answers for its perimeter; the cells inside the
        platens are collided and streamed but decoupled), the owned cells of a block of
        :class:`lbm.parallel.ParallelFluid` (not its ghost layers), else the whole box.
    u2_limit : float
        Largest ``u.u`` the instability check allows, ``(Ma_max c_s)^2`` (lattice units).
    stats : (nz,) float64, out
        Per z plane, the number of cells of ``box`` whose pre-collision moments fail the
        instability check: density not positive, ``u.u`` above ``u2_limit``, or NaN
        (:func:`lbm.kernels.rows.unstable`).

    Each row is processed in blocks of at most ``rows.S`` cells: the 15 pulled populations
    are read straight from ``f``, the collided cells (computed in the type of ``f``) go to a
    flat L1 row buffer, then one copy loop per direction writes ``g``, with non-temporal line
    stores when ``g`` has at least ``stores.STREAM_MIN_BYTES`` (see the fast-path notes in
    :mod:`lbm.kernels.rows` and :mod:`lbm.kernels.stores`).
    """
    nz, ny, nx = f.shape[1], f.shape[2], f.shape[3]
    ff = f.reshape(-1)
    gg = g.reshape(-1)
    stream = g.nbytes >= STREAM_MIN_BYTES
    off = line_offset(gg)
    for z in prange(nz):
        ob = row_buffer(f)
        offs = np.empty(Q, np.int64)
        wrap = np.empty(Q, np.int64)
        base = np.empty(Q, np.int64)
        pend = np.empty(Q * LINE_BYTES // 4, f.dtype)
        pnext = np.full(Q, -1, np.int64)
        stats[z] = 0.0
        for y in range(ny):
            row_offsets(z, y, nz, ny, nx, wrap, base)
            for xb in range(0, nx, S):
                n = min(S, nx - xb)
                lo, hi = box_range(box, y, xb, n)
                collide_block(ff, wrap, offs, xb, n, nx, ob, omega, omega_m, False)
                stats[z] += count_unstable(ob, R_RHO * S + lo, R_U2 * S + lo, hi - lo, u2_limit)
                store_block(ob, gg, base, xb, n, stream, off, pend, pnext)
        if stream:
            flush_rows(gg, off, pend, pnext)


#: :func:`bgk_kernel`, compiled under the particle-free kernels' machine scheduler
#: (:data:`lbm.kernels.FLUID_SCHEDULER`; the scheduling changes no result)
bgk_step = first_call_scheduled(bgk_kernel)
