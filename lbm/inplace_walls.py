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
    link_platens,
    pore_pressure_books,
    wall_normal_velocities,
)

#: cells of the perimeter list ahead of the one being gathered whose lines are prefetched.
#: The cells next to an x platen lie a row apart (15 direction arrays, two lines each), so the
#: hardware prefetchers miss them: on the paper's 923x832x13 lattice after a bulk step, the
#: perimeter pass took 29.9 ms without, 17.5-18.8 ms with 2, 4 or 8 cells ahead.
PREFETCH_AHEAD = 8


@njit(cache=True)
def in_plane_offsets(cells, ny, nx):
    """``(n, Q)`` int64: ``y * nx + x`` of the cell ``+ e_q`` of each cell ``(y, x)`` of
    ``cells``, periodic in y and x (the in-plane part of :func:`perimeter_links`)."""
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


@njit(cache=True)
def perimeter_links(cells, ny, nx, stride, rect, xwall):
    """The link table of the perimeter cells ``cells`` for one step, the same in every z
    plane (so the planes' loops only add the plane, :func:`_plane_bases`):

    * ``slots`` (n, 2, Q) int64: the in-plane part of the two slots of link ``q`` of cell
      ``k``: ``[0]`` direction ``q`` at the cell, ``[1]`` direction ``-q`` at the cell
      ``+ e_-q`` (in the plane ``z - e_q,z``). Over all ``q`` they are every slot the cell
      reads or writes in either layout (:func:`_update_plane`, :func:`_own_slot`);
    * ``walled`` (n, Q) bool: whether the link comes through a platen
      (:func:`lbm.walls.link_platens`); the others pull from their fluid neighbour.

    Built once per step (the platens move). On 130x130x13 and 60x60x13 the pass takes 0.87-0.91
    of the time it took with the slots worked out per link and plane (bit-identical
    populations and books).
    """
    offsets = in_plane_offsets(cells, ny, nx)
    n = len(cells)
    slots = np.empty((n, 2, Q), np.int64)
    walled = np.empty((n, Q), np.bool_)
    for k in range(n):
        for q in range(Q):
            o = OPP[q]
            slots[k, 0, q] = q * stride + offsets[k, 0]
            slots[k, 1, q] = o * stride + offsets[k, o]
            wx, wy = link_platens(q, cells[k, 0], cells[k, 1], rect, xwall)
            walled[k, q] = wx >= 0 or wy >= 0
    return slots, walled


@njit(inline="always")
def _plane_bases(z, nz, ny, nx):
    """Index of the first cell of planes ``z - 1``, ``z``, ``z + 1`` (periodic in z): plane
    ``z + dz`` is ``[1 + dz]``."""
    plane = ny * nx
    below = nz - 1 if z == 0 else z - 1
    above = 0 if z == nz - 1 else z + 1
    return below * plane, z * plane, above * plane


@njit(inline="always")
def _link_slots(slots, k, q, bases):
    """Buffer indices of the two slots of link ``q`` of perimeter cell ``k`` in the plane of
    ``bases`` (:func:`perimeter_links`): direction ``q`` at the cell, and direction ``-q`` at
    the cell ``+ e_-q``."""
    return slots[k, 0, q] + bases[1], slots[k, 1, q] + bases[1 - E[q, 2]]


@njit(inline="always")
def _own_slot(slots, k, q, streamed, bases):
    """Index of perimeter cell ``k``'s own ``C_q``: direction ``q`` at the cell ``+ e_q`` when
    the buffer is streamed, else direction ``-q`` at the cell (:mod:`lbm.kernels.inplace`):
    the second or the first slot of link ``-q``."""
    at_cell, across = _link_slots(slots, k, OPP[q], bases)
    return across if streamed else at_cell


@njit(cache=True, _nrt=False)
def _plane_densities(buf, streamed, z, nz, ny, nx, cells, slots, rho):
    """``rho[z, y, x]``: density of the own populations of each cell ``(y, x)`` of ``cells``
    in plane ``z``."""
    n = len(cells)
    bases = _plane_bases(z, nz, ny, nx)
    for k in range(n):
        ka = min(k + PREFETCH_AHEAD, n - 1)
        d = 1.0
        for q in range(Q):
            prefetch(buf, _own_slot(slots, ka, q, streamed, bases))
            d += buf[_own_slot(slots, k, q, streamed, bases)]
        rho[z, cells[k, 0], cells[k, 1]] = d


@njit(parallel=True, cache=True)
def perimeter_densities(buf, nz, ny, nx, streamed, cells, slots, rho):
    """``rho[z, y, x]`` = density of every perimeter cell (``cells`` from
    :func:`lbm.walls.perimeter_cells`, ``slots`` from :func:`perimeter_links`) before a
    step."""
    for c in prange(nz):
        # numba may type a prange index unsigned; z - 1 must stay an integer
        _plane_densities(buf, streamed, np.int64(c), nz, ny, nx, cells, slots, rho)


@njit(cache=True, fastmath=FASTMATH, _nrt=False)
def _update_plane(buf, odd, rho, z, nz, ny, nx, cells, slots, walled, rect, xwall, vw, vn, tau,
                  omega_m, eps, ids, centres, vels, omegas, period, pulled, mom, sol, out, acc,
                  chunk, wacc, u2_limit, stats):
    """The perimeter cells ``cells`` of plane ``z``: gather with bounce-back, collide
    (:func:`lbm.walls.collide_gathered_row`, forces into ``acc[chunk]``, unstable cells
    counted into ``stats[z]``), store for the next step. Each cell stores only into slots
    it read itself, so gathering the whole plane first is race-free. Compiled without
    reference counting, as :func:`lbm.walls.wall_step`'s plane function (see there).

    Slots (``slots`` of :func:`perimeter_links`, ``-q`` the direction opposite ``q``): the
    incoming ``q`` is ``C_q`` of the neighbour ``x - e_q``, which in an odd step sits in
    direction ``-q`` at ``x - e_q = x + e_-q`` and in an even one in direction ``q`` at the
    cell; through a wall it is the cell's own outgoing ``-q``, in direction ``q`` at the cell
    (odd) or ``-q`` at ``x + e_-q`` (even). The collided ``q`` goes where the next step reads
    it (:func:`_own_slot` of the flipped layout)."""
    n = len(cells)
    bases = _plane_bases(z, nz, ny, nx)
    for k in range(n):
        if k + PREFETCH_AHEAD < n:
            ka = k + PREFETCH_AHEAD
            for q in range(Q):
                at_cell, across = _link_slots(slots, ka, q, bases)
                prefetch(buf, at_cell)
                prefetch(buf, across)
            for s in range(2):   # the particle slots of the cell, read by solid_row
                e = ((s * eps.shape[1] + z) * eps.shape[2] + cells[ka, 0]) * eps.shape[3] \
                    + cells[ka, 1]
                prefetch(eps, e)
                prefetch(ids, e)
        y, x = cells[k, 0], cells[k, 1]
        for q in range(Q):
            at_cell, across = _link_slots(slots, k, q, bases)
            src, own = (across, at_cell) if odd else (at_cell, across)
            if walled[k, q]:
                pulled[q, k] = bounce_back_link(q, buf[src], buf[own], rho[z, y, x], y, x,
                                                rect, xwall, vw, vn[z, k, 0], vn[z, k, 1], wacc)
            else:
                pulled[q, k] = buf[src]
        pore_pressure_books(eps, z, y, x, rect, xwall, rho[z, y, x], wacc)
    collide_gathered_row(pulled, z, cells, n, tau, omega_m, eps, ids, centres, vels, omegas,
                         period, mom, sol, acc, chunk, out, u2_limit, stats)
    for k in range(n):
        for q in range(Q):
            buf[_own_slot(slots, k, q, odd, bases)] = out[q, k]


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def inplace_wall_step(buf, nz, ny, nx, odd, rho, cells, slots, walled, rect, xwall, vw, tau,
                      omega_m, eps, ids, centres, vels, omegas, period, acc, wacc, u2_limit,
                      stats):
    """Update the perimeter cells ``cells`` of the fluid rectangle ``rect`` (with their link
    table ``slots``, ``walled`` of :func:`perimeter_links`) in an odd or even in-place step
    (after :func:`lbm.kernels.inplace.inplace_step` on the interior, with the same ``acc``
    chunks and ``stats``, to which the perimeter cells' count of unstable cells is added).
    ``rho`` from :func:`perimeter_densities` before the step; ``wacc`` (nz, 4, 6) out,
    ``stats`` (nz,) in/out, and the other parameters, as in :func:`lbm.walls.wall_step`."""
    n = len(cells)
    vn = wall_normal_velocities(cells, rect, xwall, vw, tau, eps, ids, centres, vels, omegas,
                                period)
    wacc[:] = 0.0
    nchunk = acc.shape[0]
    for c in prange(nchunk):
        pulled = np.empty((Q, n))
        mom = np.empty((6, n))
        sol = np.empty((9, n))
        out = np.empty((Q, n), buf.dtype)
        for z in range(c * nz // nchunk, (c + 1) * nz // nchunk):
            _update_plane(buf, odd, rho, z, nz, ny, nx, cells, slots, walled, rect, xwall, vw,
                          vn, tau, omega_m, eps, ids, centres, vels, omegas, period, pulled, mom,
                          sol, out, acc, c, wacc[z], u2_limit, stats)
