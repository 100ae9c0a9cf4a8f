"""Fused pull collide-and-stream, plain BGK (Eqs. 11-15), periodic on every axis."""

import numpy as np
from numba import njit, prange

from lbm.kernels import FASTMATH
from lbm.kernels.rows import collide_bgk_row, gather_row_periodic, moments_row, row_stats
from lbm.lattice import Q


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def bgk_step(f, g, omega, omega_m, stats):
    """One time step ``g = collide(stream(f))`` on the whole box.

    Parameters
    ----------
    f : (Q, nz, ny, nx) float64 or float32
        Shifted post-collision populations of the previous step (read only).
    g : same as ``f``
        Receives the shifted post-collision populations of this step.
    omega : float
        ``1 / tau``.
    omega_m : float
        Odd-moment rate; ``omega`` for BGK, see :func:`lbm.kernels.rows.collide_bgk_row`.
    stats : (nz, 3) float64, out
        Per z plane: min density, max ``u.u``, and a NaN-propagating sum.
    """
    nz, ny, nx = f.shape[1], f.shape[2], f.shape[3]
    for z in prange(nz):
        buf = np.empty((Q, nx))
        mom = np.empty((5, nx))
        st = stats[z]
        st[0] = np.inf
        st[1] = 0.0
        st[2] = 0.0
        for y in range(ny):
            gather_row_periodic(f, z, y, buf)
            moments_row(buf, 0, nx, mom)
            row_stats(mom, 0, nx, st)
            collide_bgk_row(buf, 0, nx, mom, omega, omega_m, g, z, y)
