"""Fused pull collide-and-stream with partially saturated cells (Eqs. 20-24).

Rows that contain no solid take the plain BGK path of :mod:`lbm.kernels.rows`; the
others the two-solid PSM collision. Hydrodynamic forces and torques are accumulated in
the same pass, per chunk of z planes, from the pre-collision moments (see :func:`solid_row`).
"""

import numpy as np
from numba import njit, prange

from lbm.kernels import FASTMATH
from lbm.kernels.rows import (
    collide_bgk_row,
    collide_psm_row,
    gather_row_periodic,
    moments_row,
    row_stats,
    solid_row,
)
from lbm.lattice import Q


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def psm_step(f, g, tau, omega_m, eps, ids, centres, vels, omegas, period, force_box, acc, stats):
    """One PSM time step ``g = collide(stream(f))``, periodic on every axis.

    Parameters
    ----------
    f, g : (Q, nz, ny, nx) float64 or float32
        Shifted populations, previous (read) and new (written).
    tau : float
        Relaxation time.
    omega_m : float
        Odd-moment rate (``1/tau`` for BGK; TRT otherwise).
    eps, ids : (2, nz, ny, nx) float32 / int32
        Per-cell covering fractions and particle indices (:mod:`lbm.solids`).
    centres, vels, omegas : (N, 3) float64
        Particle state in lattice units (see :func:`lbm.kernels.rows.solid_row`).
    period : (3,) float64
        Periodic box length per axis (0 = not periodic) for the minimum image.
    force_box : (4,) int64
        ``x0, x1, y0, y1``: forces are accumulated only from cells ``x0 <= x < x1``,
        ``y0 <= y < y1`` (all z); the wall pass accounts for the cells next to platens.
    acc : (nchunk, N, 6) float64, out
        Zeroed here; force (0:3) and torque (3:6) sums, lattice units, per chunk of z
        planes. The planes are split into ``nchunk`` fixed contiguous chunks, each summed
        in order, so the result does not depend on thread scheduling (bit-reproducible
        restarts, for any thread count); ``nchunk`` of at least the thread count
        balances the load.
    stats : (nz, 3) float64, out
        As in :func:`lbm.kernels.bgk.bgk_step`.
    """
    nz, nx = f.shape[1], f.shape[3]
    omega = 1.0 / tau
    acc[:] = 0.0
    nchunk = acc.shape[0]
    for c in prange(nchunk):
        buf = np.empty((Q, nx))
        mom = np.empty((5, nx))
        sol = np.empty((9, nx))
        for z in range(c * nz // nchunk, (c + 1) * nz // nchunk):
            _psm_plane(f, g, z, tau, omega, omega_m, eps, ids, centres, vels, omegas, period,
                       force_box, acc, c, stats[z], buf, mom, sol)


@njit(cache=True, fastmath=FASTMATH)
def _psm_plane(f, g, z, tau, omega, omega_m, eps, ids, centres, vels, omegas, period,
               force_box, acc, chunk, st, buf, mom, sol):
    """One z plane of :func:`psm_step`; forces go to ``acc[chunk]``."""
    ny, nx = f.shape[2], f.shape[3]
    st[0] = np.inf
    st[1] = 0.0
    st[2] = 0.0
    for y in range(ny):
        gather_row_periodic(f, z, y, buf)
        moments_row(buf, 0, nx, mom)
        row_stats(mom, 0, nx, st)
        fx1 = force_box[1] if force_box[2] <= y < force_box[3] else force_box[0]
        if solid_row(eps, ids, z, y, 0, nx, mom, tau, centres, vels, omegas, period,
                     sol, acc, chunk, force_box[0], fx1):
            collide_psm_row(buf, 0, nx, mom, sol, omega, omega_m, g, z, y)
        else:
            collide_bgk_row(buf, 0, nx, mom, omega, omega_m, g, z, y)
