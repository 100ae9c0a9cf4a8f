"""Moving platens for the in-place (AA pattern) storage: the method of :mod:`lbm.walls` on the
layouts of :mod:`lbm.kernels.inplace`.

With platens the bulk in-place kernel updates only the interior of the fluid rectangle; this
module updates its perimeter cells (moving-wall bounce-back, Ladd 1994, with the same links,
corners and books as :func:`lbm.walls.wall_step`); the cells inside the platens are not
updated at all. That is race-free in the AA pattern because every population slot is read
and written by one cell per step (the *owner*): a fluid cell reads the incoming population
of a wall link from its own outgoing ``-q`` of the previous step, which sits in a slot owned
by the cell inside the platen, and nobody updates that cell.

One thing a perimeter cell cannot read once the bulk has run is the density of its own
previous populations (``rho_w`` of the moving-wall term): most of those slots belong to
fluid neighbours. :func:`perimeter_densities` reads them before the bulk step.
"""

import numpy as np
from numba import njit, prange

from lbm.kernels import FASTMATH
from lbm.kernels.intrinsics import prefetch
from lbm.lattice import OPP, E, Q
from lbm.walls import (
    bounce_back_link,
    collide_gathered_row,
    perimeter_cells,
    pore_pressure_books,
)


@njit(cache=True)
def _index(z, y, x, nz, ny, nx):
    """Flat index of cell ``(z, y, x)``, periodic on every axis."""
    z = nz - 1 if z < 0 else (0 if z == nz else z)
    y = ny - 1 if y < 0 else (0 if y == ny else y)
    x = nx - 1 if x < 0 else (0 if x == nx else x)
    return (z * ny + y) * nx + x


@njit(cache=True)
def _own_slot(q, z, y, x, nz, ny, nx, stride, streamed):
    """Index in the buffer where ``C_q`` of cell ``(z, y, x)`` is stored."""
    if streamed:
        return q * stride + _index(z + E[q, 2], y + E[q, 1], x + E[q, 0], nz, ny, nx)
    return OPP[q] * stride + _index(z, y, x, nz, ny, nx)


#: cells of the perimeter list ahead of the one being gathered whose lines are prefetched.
#: The cells next to an x platen lie a row apart (15 direction arrays, two lines each), so the
#: hardware prefetchers miss them: on the paper's 923x832x13 lattice after a bulk step, the
#: perimeter pass took 29.9 ms without, 17.5-18.8 ms with 2, 4 or 8 cells ahead.
PREFETCH_AHEAD = 8


@njit(inline="always")
def _prefetch_cell(buf, stride, nz, ny, nx, z, y, x):
    """Prefetch every slot cell ``(z, y, x)`` reads or writes in a step (either layout): each
    direction ``q`` at the cell and at the cell ``+ e_q``."""
    for q in range(Q):
        prefetch(buf, q * stride + _index(z, y, x, nz, ny, nx))
        prefetch(buf, q * stride + _index(z + E[q, 2], y + E[q, 1], x + E[q, 0], nz, ny, nx))


@njit(cache=True, _nrt=False)
def _plane_densities(buf, stride, nz, ny, nx, streamed, z, cells, rho):
    """``rho[z, y, x]``: density of the own populations of each cell ``(y, x)`` of ``cells``
    in plane ``z``."""
    n = len(cells)
    for k in range(n):
        if k + PREFETCH_AHEAD < n:
            _prefetch_cell(buf, stride, nz, ny, nx, z, cells[k + PREFETCH_AHEAD, 0],
                           cells[k + PREFETCH_AHEAD, 1])
        y, x = cells[k, 0], cells[k, 1]
        d = 1.0
        for q in range(Q):
            d += buf[_own_slot(q, z, y, x, nz, ny, nx, stride, streamed)]
        rho[z, y, x] = d


@njit(parallel=True, cache=True)
def perimeter_densities(buf, stride, nz, ny, nx, streamed, rect, xwall, window, rho):
    """``rho[z, y, x]`` = density of every perimeter cell of ``rect`` in ``window`` (before a
    step)."""
    cells = perimeter_cells(rect, xwall, window)
    for c in prange(nz):
        # numba may type a prange index unsigned; z - 1 must stay an integer
        _plane_densities(buf, stride, nz, ny, nx, streamed, np.int64(c), cells, rho)


@njit(cache=True, fastmath=FASTMATH, _nrt=False)
def _update_plane(buf, stride, nz, ny, nx, odd, rho, z, cells, rect, xwall, vw, tau, omega_m,
                  eps, ids, centres, vels, omegas, period, pulled, mom, sol, out, acc, chunk,
                  wacc):
    """The perimeter cells ``cells`` of plane ``z``: gather with bounce-back, collide
    (:func:`lbm.walls.collide_gathered_row`, forces into ``acc[chunk]``), store for the next
    step. Each cell stores only into slots it read itself, so gathering the whole plane first
    is race-free. Compiled without reference counting, as :func:`lbm.walls.wall_step`'s
    plane function (see there)."""
    streamed = not odd
    n = len(cells)
    for k in range(n):
        if k + PREFETCH_AHEAD < n:
            ya, xa = cells[k + PREFETCH_AHEAD, 0], cells[k + PREFETCH_AHEAD, 1]
            _prefetch_cell(buf, stride, nz, ny, nx, z, ya, xa)
            for s in range(2):   # the particle slots of the cell, read by solid_row
                e = ((s * eps.shape[1] + z) * eps.shape[2] + ya) * eps.shape[3] + xa
                prefetch(eps, e)
                prefetch(ids, e)
        y, x = cells[k, 0], cells[k, 1]
        for q in range(Q):
            # the incoming q: C_q of the neighbour x - e_q ...
            if odd:
                src = OPP[q] * stride + _index(z - E[q, 2], y - E[q, 1], x - E[q, 0], nz, ny,
                                               nx)
            else:
                src = q * stride + _index(z, y, x, nz, ny, nx)
            # ... or, through a wall, the cell's own outgoing -q
            own = _own_slot(OPP[q], z, y, x, nz, ny, nx, stride, streamed)
            pulled[q, k] = bounce_back_link(q, buf[src], buf[own], rho[z, y, x], y, x, rect,
                                            xwall, vw, wacc)
        pore_pressure_books(eps, z, y, x, rect, xwall, rho[z, y, x], wacc)
    collide_gathered_row(pulled, z, cells, n, tau, omega_m, eps, ids, centres, vels, omegas,
                         period, mom, sol, acc, chunk, out)
    for k in range(n):
        y, x = cells[k, 0], cells[k, 1]
        for q in range(Q):   # stored where the next step reads it: the layout flips
            buf[_own_slot(q, z, y, x, nz, ny, nx, stride, odd)] = out[q, k]


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def inplace_wall_step(buf, stride, nz, ny, nx, odd, rho, rect, xwall, vw, tau, omega_m, eps,
                      ids, centres, vels, omegas, period, window, acc, wacc):
    """Update the perimeter cells of the fluid rectangle ``rect`` inside ``window`` in an odd
    or even in-place step (after :func:`lbm.kernels.inplace.inplace_step` on the interior,
    with the same ``acc`` chunks). ``rho`` from :func:`perimeter_densities` before the step;
    ``wacc`` (nz, 4, 6) out, and the other parameters, as in :func:`lbm.walls.wall_step`."""
    cells = perimeter_cells(rect, xwall, window)
    n = len(cells)
    wacc[:] = 0.0
    nchunk = acc.shape[0]
    for c in prange(nchunk):
        pulled = np.empty((Q, n))
        mom = np.empty((5, n))
        sol = np.empty((9, n))
        out = np.empty((Q, n), buf.dtype)
        for z in range(c * nz // nchunk, (c + 1) * nz // nchunk):
            _update_plane(buf, stride, nz, ny, nx, odd, rho, z, cells, rect, xwall, vw, tau,
                          omega_m, eps, ids, centres, vels, omegas, period, pulled, mom, sol,
                          out, acc, c, wacc[z])
