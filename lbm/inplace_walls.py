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
from lbm.lattice import OPP, E, Q
from lbm.walls import bounce_back_link, collide_gathered_row, pore_pressure_books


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


@njit(cache=True)
def _perimeter(y, rect, xwall, window):
    """``x0, x1, x2, x3``: the perimeter cells of row ``y`` inside ``window`` (``x0, x1, y0,
    y1``, as in :func:`lbm.walls.wall_step`) are ``x0 <= x < x1`` and ``x2 <= x < x3`` (a row
    next to a y platen is perimeter all along)."""
    i0, i1, j0, j1 = rect[0], rect[1], rect[2], rect[3]
    if y == j0 or y == j1:
        a, b, c, d = i0, i1 + 1, i1 + 1, i1 + 1
    elif xwall:
        a, b, c, d = i0, i0 + 1, i1, i1 + 1
    else:
        a, b, c, d = i0, i0, i0, i0
    lo, hi = window[0], window[1]
    return (max(a, lo), max(min(b, hi), max(a, lo)), max(c, lo), max(min(d, hi), max(c, lo)))


@njit(cache=True)
def _rows(rect, window):
    """Range of the rows of ``rect`` inside ``window``."""
    return max(rect[2], window[2]), min(rect[3] + 1, window[3])


@njit(cache=True)
def _row_densities(buf, stride, nz, ny, nx, streamed, z, y, lo, hi, rho):
    """``rho[z, y, x]`` for ``lo <= x < hi``: density of the cell's own populations."""
    for x in range(lo, hi):
        d = 1.0
        for q in range(Q):
            d += buf[_own_slot(q, z, y, x, nz, ny, nx, stride, streamed)]
        rho[z, y, x] = d


@njit(parallel=True, cache=True)
def perimeter_densities(buf, stride, nz, ny, nx, streamed, rect, xwall, window, rho):
    """``rho[z, y, x]`` = density of every perimeter cell of ``rect`` in ``window`` (before a
    step)."""
    y0, y1 = _rows(rect, window)
    for c in prange(nz):
        z = np.int64(c)   # numba may type a prange index unsigned; z - 1 must stay an integer
        for y in range(y0, y1):
            x0, x1, x2, x3 = _perimeter(y, rect, xwall, window)
            _row_densities(buf, stride, nz, ny, nx, streamed, z, y, x0, x1, rho)
            _row_densities(buf, stride, nz, ny, nx, streamed, z, y, x2, x3, rho)


@njit(cache=True, fastmath=FASTMATH)
def _update_cells(buf, stride, nz, ny, nx, odd, rho, z, y, x0, x1, rect, xwall, vw, tau,
                  omega_m, eps, ids, centres, vels, omegas, period, pulled, mom, sol, out, acc,
                  chunk, wacc):
    """Perimeter cells ``x0 <= x < x1`` of row ``(z, y)``: gather with bounce-back, collide
    (BGK/TRT or PSM, forces into ``acc[chunk]``), store for the next step."""
    streamed = not odd
    for x in range(x0, x1):
        for q in range(Q):
            # the incoming q: C_q of the neighbour x - e_q ...
            if odd:
                src = OPP[q] * stride + _index(z - E[q, 2], y - E[q, 1], x - E[q, 0], nz, ny,
                                               nx)
            else:
                src = q * stride + _index(z, y, x, nz, ny, nx)
            # ... or, through a wall, the cell's own outgoing -q
            own = _own_slot(OPP[q], z, y, x, nz, ny, nx, stride, streamed)
            pulled[q, x] = bounce_back_link(q, buf[src], buf[own], rho[z, y, x], y, x, rect,
                                            xwall, vw, wacc)
        pore_pressure_books(eps, z, y, x, rect, xwall, rho[z, y, x], wacc)
    collide_gathered_row(pulled, z, y, x0, x1, tau, omega_m, eps, ids, centres, vels, omegas,
                         period, mom, sol, acc, chunk, out, 0, 0)
    for x in range(x0, x1):
        for q in range(Q):   # stored where the next step reads it: the layout flips
            buf[_own_slot(q, z, y, x, nz, ny, nx, stride, odd)] = out[q, 0, 0, x]


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def inplace_wall_step(buf, stride, nz, ny, nx, odd, rho, rect, xwall, vw, tau, omega_m, eps,
                      ids, centres, vels, omegas, period, window, acc, wacc):
    """Update the perimeter cells of the fluid rectangle ``rect`` inside ``window`` in an odd
    or even in-place step (after :func:`lbm.kernels.inplace.inplace_step` on the interior,
    with the same ``acc`` chunks). ``rho`` from :func:`perimeter_densities` before the step;
    ``wacc`` (nz, 4, 6) out, and the other parameters, as in :func:`lbm.walls.wall_step`."""
    y0, y1 = _rows(rect, window)
    wacc[:] = 0.0
    nchunk = acc.shape[0]
    for c in prange(nchunk):
        pulled = np.empty((Q, nx))
        mom = np.empty((5, nx))
        sol = np.empty((9, nx))
        out = np.empty((Q, 1, 1, nx), buf.dtype)
        for z in range(c * nz // nchunk, (c + 1) * nz // nchunk):
            for y in range(y0, y1):
                x0, x1, x2, x3 = _perimeter(y, rect, xwall, window)
                if x0 < x1:
                    _update_cells(buf, stride, nz, ny, nx, odd, rho, z, y, x0, x1, rect, xwall,
                                  vw, tau, omega_m, eps, ids, centres, vels, omegas, period,
                                  pulled, mom, sol, out, acc, c, wacc[z])
                if x2 < x3:
                    _update_cells(buf, stride, nz, ny, nx, odd, rho, z, y, x2, x3, rect, xwall,
                                  vw, tau, omega_m, eps, ids, centres, vels, omegas, period,
                                  pulled, mom, sol, out, acc, c, wacc[z])
