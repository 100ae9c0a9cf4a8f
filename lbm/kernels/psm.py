"""Fused pull collide-and-stream with partially saturated cells (Eqs. 20-24).

Rows that contain no solid take the plain BGK path of :mod:`lbm.kernels.rows`; the
others the two-solid PSM collision. Hydrodynamic forces and torques are accumulated in
the same pass, per thread, from the pre-collision moments (see :func:`solid_row`).
"""

import numba
import numpy as np
from numba import njit, prange

from lbm.kernels import FASTMATH
from lbm.kernels.rows import (collide_bgk_row, collide_psm_row, gather_row_periodic,
                              moments_row, row_stats, solid_row)
from lbm.lattice import Q


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def psm_step(f, g, tau, eps, ids, centres, vels, omegas, period, force_box, acc, stats):
    """One PSM time step ``g = collide(stream(f))``, periodic on every axis.

    Parameters
    ----------
    f, g : (Q, nz, ny, nx) float64 or float32
        Shifted populations, previous (read) and new (written).
    tau : float
        Relaxation time.
    eps, ids : (2, nz, ny, nx) float32 / int32
        Per-cell covering fractions and particle indices (:mod:`lbm.solids`).
    centres, vels, omegas : (N, 3) float64
        Particle state in lattice units (see :func:`lbm.kernels.rows.solid_row`).
    period : (3,) float64
        Periodic box length per axis (0 = not periodic) for the minimum image.
    force_box : (4,) int64
        ``x0, x1, y0, y1``: forces are accumulated only from cells ``x0 <= x < x1``,
        ``y0 <= y < y1`` (all z); the wall pass accounts for the cells next to platens.
    acc : (nthreads, N, 6) float64, out
        Zeroed here; per-thread force (0:3) and torque (3:6) sums, lattice units.
    stats : (nz, 3) float64, out
        As in :func:`lbm.kernels.bgk.bgk_step`.
    """
    nz, ny, nx = f.shape[1], f.shape[2], f.shape[3]
    omega = 1.0 / tau
    acc[:] = 0.0
    for z in prange(nz):
        tid = numba.get_thread_id()
        buf = np.empty((Q, nx))
        mom = np.empty((5, nx))
        sol = np.empty((9, nx))
        st = stats[z]
        st[0] = np.inf
        st[1] = 0.0
        st[2] = 0.0
        for y in range(ny):
            gather_row_periodic(f, z, y, buf)
            moments_row(buf, 0, nx, mom)
            row_stats(mom, 0, nx, st)
            fx1 = force_box[1] if force_box[2] <= y < force_box[3] else force_box[0]
            if solid_row(eps, ids, z, y, 0, nx, mom, tau, centres, vels, omegas, period,
                         sol, acc, tid, force_box[0], fx1):
                collide_psm_row(buf, 0, nx, mom, sol, omega, g, z, y)
            else:
                collide_bgk_row(buf, 0, nx, mom, omega, g, z, y)
