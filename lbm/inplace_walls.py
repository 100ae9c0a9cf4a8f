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
from lbm.walls import bounce_back_link, collide_gathered_row, pore_pressure_books

#: cells of the perimeter list ahead of the one being gathered whose lines are prefetched.
#: The cells next to an x platen lie a row apart (15 direction arrays, two lines each), so the
#: hardware prefetchers miss them: on the paper's 923x832x13 lattice after a bulk step, the
#: perimeter pass took 29.9 ms without, 17.5-18.8 ms with 2, 4 or 8 cells ahead.
PREFETCH_AHEAD = 8


@njit(cache=True)
def in_plane_offsets(cells, ny, nx):
    """``(n, Q)`` int64: ``y * nx + x`` of the cell ``+ e_q`` of each cell ``(y, x)`` of
    ``cells``, periodic in y and x; with the plane (periodic in z) it gives the index of every
    slot a perimeter cell reads or writes (:func:`_slot`)."""
    n = len(cells)
    offsets = np.empty((n, Q), np.int64)
    for k in range(n):
        for q in range(Q):
            y = cells[k, 0] + E[q, 1]
            x = cells[k, 1] + E[q, 0]
            y = ny - 1 if y < 0 else (0 if y == ny else y)
            x = nx - 1 if x < 0 else (0 if x == nx else x)
            offsets[k, q] = y * nx + x
    return offsets


@njit(inline="always")
def _slot(r, s, z, k, offsets, nz, ny, nx, stride):
    """Index in the buffer of direction ``r`` at the cell ``+ e_s`` of perimeter cell ``k`` in
    plane ``z``. A cell's own ``C_q`` sits in direction ``q`` at the cell ``+ e_q`` when the
    buffer is streamed, else in direction ``-q`` at the cell (:mod:`lbm.kernels.inplace`)."""
    zs = z + E[s, 2]
    zs = nz - 1 if zs < 0 else (0 if zs == nz else zs)
    return r * stride + zs * (ny * nx) + offsets[k, s]


@njit(inline="always")
def _own_slot(q, streamed, z, k, offsets, nz, ny, nx, stride):
    """Index of perimeter cell ``k``'s own ``C_q`` (see :func:`_slot`)."""
    if streamed:
        return _slot(q, q, z, k, offsets, nz, ny, nx, stride)
    return _slot(OPP[q], 0, z, k, offsets, nz, ny, nx, stride)


@njit(inline="always")
def _prefetch_cell(buf, stride, nz, ny, nx, z, k, offsets):
    """Prefetch every slot perimeter cell ``k`` reads or writes in a step (either layout):
    each direction ``q`` at the cell and at the cell ``+ e_q``."""
    for q in range(Q):
        prefetch(buf, _slot(q, 0, z, k, offsets, nz, ny, nx, stride))
        prefetch(buf, _slot(q, q, z, k, offsets, nz, ny, nx, stride))


@njit(cache=True, _nrt=False)
def _plane_densities(buf, stride, nz, ny, nx, streamed, z, cells, offsets, rho):
    """``rho[z, y, x]``: density of the own populations of each cell ``(y, x)`` of ``cells``
    in plane ``z``."""
    n = len(cells)
    for k in range(n):
        ka = min(k + PREFETCH_AHEAD, n - 1)
        d = 1.0
        for q in range(Q):
            prefetch(buf, _own_slot(q, streamed, z, ka, offsets, nz, ny, nx, stride))
            d += buf[_own_slot(q, streamed, z, k, offsets, nz, ny, nx, stride)]
        rho[z, cells[k, 0], cells[k, 1]] = d


@njit(parallel=True, cache=True)
def perimeter_densities(buf, stride, nz, ny, nx, streamed, cells, offsets, rho):
    """``rho[z, y, x]`` = density of every perimeter cell (``cells`` from
    :func:`lbm.walls.perimeter_cells`, ``offsets`` from :func:`in_plane_offsets`) before a
    step."""
    for c in prange(nz):
        # numba may type a prange index unsigned; z - 1 must stay an integer
        _plane_densities(buf, stride, nz, ny, nx, streamed, np.int64(c), cells, offsets, rho)


@njit(cache=True, fastmath=FASTMATH, _nrt=False)
def _update_plane(buf, stride, nz, ny, nx, odd, rho, z, cells, offsets, rect, xwall, vw, tau,
                  omega_m, eps, ids, centres, vels, omegas, period, pulled, mom, sol, out, acc,
                  chunk, wacc):
    """The perimeter cells ``cells`` of plane ``z``: gather with bounce-back, collide
    (:func:`lbm.walls.collide_gathered_row`, forces into ``acc[chunk]``), store for the next
    step. Each cell stores only into slots it read itself, so gathering the whole plane first
    is race-free. Compiled without reference counting, as :func:`lbm.walls.wall_step`'s
    plane function (see there).

    Slots (:func:`_slot`, ``-q`` the direction opposite ``q``): the incoming ``q`` is
    ``C_q`` of the neighbour ``x - e_q``, which in an odd step sits in direction ``-q`` at
    ``x - e_q = x + e_-q`` and in an even one in direction ``q`` at the cell; through a wall it
    is the cell's own outgoing ``-q``, in direction ``q`` at the cell (odd) or ``-q`` at
    ``x + e_-q`` (even). The collided ``q`` goes where the next step reads it: direction ``q``
    at ``x + e_q`` (odd) or ``-q`` at the cell (even)."""
    n = len(cells)
    for k in range(n):
        if k + PREFETCH_AHEAD < n:
            ka = k + PREFETCH_AHEAD
            _prefetch_cell(buf, stride, nz, ny, nx, z, ka, offsets)
            for s in range(2):   # the particle slots of the cell, read by solid_row
                e = ((s * eps.shape[1] + z) * eps.shape[2] + cells[ka, 0]) * eps.shape[3] \
                    + cells[ka, 1]
                prefetch(eps, e)
                prefetch(ids, e)
        y, x = cells[k, 0], cells[k, 1]
        for q in range(Q):
            o = OPP[q]
            at_cell = _slot(q, 0, z, k, offsets, nz, ny, nx, stride)
            across = _slot(o, o, z, k, offsets, nz, ny, nx, stride)
            src, own = (across, at_cell) if odd else (at_cell, across)
            pulled[q, k] = bounce_back_link(q, buf[src], buf[own], rho[z, y, x], y, x, rect,
                                            xwall, vw, wacc)
        pore_pressure_books(eps, z, y, x, rect, xwall, rho[z, y, x], wacc)
    collide_gathered_row(pulled, z, cells, n, tau, omega_m, eps, ids, centres, vels, omegas,
                         period, mom, sol, acc, chunk, out)
    for k in range(n):
        for q in range(Q):   # where the next step reads it: the layout flips
            buf[_own_slot(q, odd, z, k, offsets, nz, ny, nx, stride)] = out[q, k]


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def inplace_wall_step(buf, stride, nz, ny, nx, odd, rho, cells, offsets, rect, xwall, vw, tau,
                      omega_m, eps, ids, centres, vels, omegas, period, acc, wacc):
    """Update the perimeter cells ``cells`` of the fluid rectangle ``rect`` (with their
    ``offsets``, as for :func:`perimeter_densities`) in an odd or even in-place step (after
    :func:`lbm.kernels.inplace.inplace_step` on the interior, with the same ``acc`` chunks).
    ``rho`` from :func:`perimeter_densities` before the step; ``wacc`` (nz, 4, 6) out, and the
    other parameters, as in :func:`lbm.walls.wall_step`."""
    n = len(cells)
    wacc[:] = 0.0
    nchunk = acc.shape[0]
    for c in prange(nchunk):
        pulled = np.empty((Q, n))
        mom = np.empty((5, n))
        sol = np.empty((9, n))
        out = np.empty((Q, n), buf.dtype)
        for z in range(c * nz // nchunk, (c + 1) * nz // nchunk):
            _update_plane(buf, stride, nz, ny, nx, odd, rho, z, cells, offsets, rect, xwall, vw,
                          tau, omega_m, eps, ids, centres, vels, omegas, period, pulled, mom,
                          sol, out, acc, c, wacc[z])
