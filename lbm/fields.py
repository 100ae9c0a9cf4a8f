"""Macroscopic fields from shifted populations (Eqs. 11-12), lattice units."""

import numpy as np
from numba import njit, prange

from lbm.kernels import FASTMATH
from lbm.lattice import E, Q, W


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def moments(f, force):
    """Density and velocity of every cell.

    Parameters
    ----------
    f : (Q, nz, ny, nx) float64 or float32
        Shifted populations ``f_i - w_i``.
    force : (3,) float64
        Uniform body force density (lattice units); the velocity includes the half-step
        correction ``u = (sum f e + F/2) / rho``, which is zero without a body force.

    Returns
    -------
    rho : (nz, ny, nx) float64
    u : (nz, ny, nx, 3) float64
    """
    nz, ny, nx = f.shape[1], f.shape[2], f.shape[3]
    rho = np.empty((nz, ny, nx))
    u = np.empty((nz, ny, nx, 3))
    for z in prange(nz):
        for y in range(ny):
            for x in range(nx):
                d = 0.0
                jx = 0.5 * force[0]
                jy = 0.5 * force[1]
                jz = 0.5 * force[2]
                for q in range(Q):
                    v = np.float64(f[q, z, y, x])
                    d += v
                    jx += E[q, 0] * v
                    jy += E[q, 1] * v
                    jz += E[q, 2] * v
                r = 1.0 + d
                rho[z, y, x] = r
                u[z, y, x, 0] = jx / r
                u[z, y, x, 1] = jy / r
                u[z, y, x, 2] = jz / r
    return rho, u


@njit(parallel=True, cache=True)
def set_equilibrium(f, rho, u):
    """Set ``f`` to the shifted equilibrium (Eq. 15).

    ``rho`` (nz, ny, nx) lattice density, ``u`` (nz, ny, nx, 3) lattice velocity.

    Compiled without fast-math, so that the same fields give the same populations to the bit
    from every build: with it, the build for a rank's block (another array type) and the
    serial one loaded from numba's cache put an initial state 1 ulp apart, and the
    decomposed lattice stopped being bit-identical to the serial one (2026-12-22:
    ``tests/lbm/test_parallel.py`` on a cold cache, populations 3e-19 apart after 200 steps).
    """
    nz, ny, nx = f.shape[1], f.shape[2], f.shape[3]
    for z in prange(nz):
        for y in range(ny):
            for x in range(nx):
                r = rho[z, y, x]
                ux, uy, uz = u[z, y, x, 0], u[z, y, x, 1], u[z, y, x, 2]
                usq = ux * ux + uy * uy + uz * uz
                for q in range(Q):
                    eu = E[q, 0] * ux + E[q, 1] * uy + E[q, 2] * uz
                    f[q, z, y, x] = W[q] * (r - 1.0 + r * (3.0 * eu + 4.5 * eu * eu - 1.5 * usq))


def body_force_increments(force):
    """(Q,) per-population increments ``3 w_i e_i . F`` of a uniform body force density ``F``
    (3,) in lattice units: they add momentum ``F`` per cell and step, and no mass (first-order
    forcing, used for body-force-driven channel flows)."""
    return 3.0 * W * (E.astype(np.float64) @ np.asarray(force, dtype=np.float64))


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def add_body_force(f, increments):
    """``f_i += increments[i]`` in every cell (:func:`body_force_increments`), post-collision."""
    nz, ny, nx = f.shape[1], f.shape[2], f.shape[3]
    for z in prange(nz):
        for q in range(Q):
            dq = increments[q]
            if dq == 0.0:
                continue
            for y in range(ny):
                for x in range(nx):
                    f[q, z, y, x] += dq
