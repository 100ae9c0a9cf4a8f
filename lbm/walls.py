"""Moving rigid platens: moving halfway bounce-back with mass-conserving node covering.

Four platens normal to x and y (x-min, x-max, y-min, y-max) bound a rectangle of fluid
cells, periodic in z. A cell is fluid iff its centre lies strictly between the platens
on both axes; the fluid cells form ``i0..i1 x j0..j1 x all z`` (inclusive). Cells outside
the rectangle ("inside the platens") are decoupled: every link from a fluid cell to them
is replaced by moving-wall halfway bounce-back (Ladd 1994)::

    f_q(x, t+1) = f*_-q(x, t) + 6 w_q rho_w (e_q . u_w),     rho_w = rho(x, t)

with ``u_w = (v_x [link leaves through an x-platen], v_y [... a y-platen], 0)`` plus the
platens' sliding velocities; so a diagonal link leaving through a corner sees both platens'
velocities, and a fluid cell next to an x-platen receives ``rho_w v_x`` of mass per step
from it (the volume the platen sweeps), next to a y-platen ``rho_w v_y``: corners are
consistent by construction. Where particles cover the cells next to a platen, the normal
part ``v_x`` (``v_y``) is the cell's own (:func:`wall_normal_velocities`): the fluid part
of the cell moves with the platen, the solid part with the particle, and the volume opened
or closed between them is taken from (given to) the pore fluid of the same z line, whose
sum stays ``nz v_x``. Momentum given to the platen per link: ``(f*_-q + f_q) e_-q``; with
shifted populations this is directly the force relative to the reference pressure.

Mass inside the platens (the undrained constraint). The lattice mass of the fluid
rectangle changes only through (a) the moving-wall term and (b) cells that a platen
covers (removed) or uncovers (refilled with the equilibrium at the platen velocity and
the neighbour's density, blended towards the pore density next to the platen where a
particle covers the neighbour, :func:`refill_cell`). Both are recorded per platen in
``strip[w]``: the mass the lattice holds in the strip between the lattice face of the
rectangle and the true platen position. ``fluid mass = lattice mass of the rectangle -
sum(strip)`` is then conserved up to round-off *by construction*; what the compression
validation really checks is that nothing else leaks (corners, periodic wrap, PSM) and
that the pressure rise matches ``(V0/V - 1)/beta``.

Why this method (measured/estimated, see docs/lbm.md): platens as PSM solids leak, since
the fluid held inside a PSM solid is only forced to the solid velocity, not stopped, so
the pore pressure pushes fluid into the platen (order c_s^2 d rho per step); that is far
from a 1e-6 mass budget. Halfway bounce-back conserves mass exactly, and the
moving-wall term supplies the swept volume continuously between node crossings.

Layout notes: the bulk kernels stream periodically everywhere; :func:`wall_step` then
redoes the update of the rectangle's perimeter cells with bounce-back. The rectangle
must leave at least one cell inside each platen (``1 <= i0``, ``i1 <= nx - 2``).
"""

import math

import numpy as np
from numba import njit, prange

from lbm.kernels import FASTMATH
from lbm.kernels.rows import (
    M_RHO,
    M_U2,
    collide_psm_row,
    count_unstable,
    lever_arm,
    moments_row,
    rigid_velocity,
    solid_row,
    solid_weight,
)
from lbm.lattice import OPP, E, Q, W


def fluid_rectangle(platens_lu, shape, xwall=True):
    """Inclusive fluid index range ``(i0, i1, j0, j1)`` from platen positions.

    Parameters
    ----------
    platens_lu : (4,) float
        x-min, x-max, y-min, y-max platen positions in cell-index coordinates (cell i has
        its centre at i).
    shape : (nx, ny, nz)
    xwall : bool
        If False, x is periodic and the x entries of ``platens_lu`` are ignored.
    """
    xmin, xmax, ymin, ymax = (float(v) for v in platens_lu)
    nx, ny = shape[0], shape[1]
    i0, i1 = math.floor(xmin) + 1, math.ceil(xmax) - 1
    j0, j1 = math.floor(ymin) + 1, math.ceil(ymax) - 1
    if not xwall:
        i0, i1 = 0, nx - 1
    else:
        _check_fluid_range("x", xmin, xmax, i0, i1, nx)
    _check_fluid_range("y", ymin, ymax, j0, j1, ny)
    return np.array([i0, i1, j0, j1], dtype=np.int64)


def _check_fluid_range(axis, lo, hi, first, last, n):
    """ValueError unless the fluid cells ``first..last`` between the platens at ``lo``,
    ``hi`` (cells) of one axis are at least two and leave a cell behind each platen in the
    box of ``n`` cells."""
    if first >= last:
        raise ValueError(f"{axis} platens at cells {lo:.3f}, {hi:.3f} leave fewer than two "
                         "fluid cells between them; stop the test before they close")
    if not (1 <= first and last <= n - 2):
        raise ValueError(f"{axis} platens at cells {lo:.3f}, {hi:.3f} must keep at least "
                         f"one cell behind each platen inside the box of n{axis}={n} cells; "
                         "enlarge the box or move the platens inwards")


def strip_offsets(platens_lu, rect):
    """Signed width (cells) of the strip between each lattice face and its platen.

    Positive when the platen lies inside the first fluid cell. Shape (4,).
    """
    i0, i1, j0, j1 = rect
    xmin, xmax, ymin, ymax = platens_lu
    return np.array([xmin - (i0 - 0.5), (i1 + 0.5) - xmax, ymin - (j0 - 0.5), (j1 + 0.5) - ymax])


@njit(cache=True)
def perimeter_cells(rect, xwall, window):
    """``(n, 2)`` int64 ``(y, x)`` of the perimeter cells of the fluid rectangle ``rect``
    inside ``window`` (as in :func:`wall_step`), row by row, x ascending: the rows next to a
    y platen all along, in the other rows the cells next to the x platens (if ``xwall``).
    The same for every z plane."""
    i0, i1, j0, j1 = rect[0], rect[1], rect[2], rect[3]
    xlo, xhi = max(i0, window[0]), min(i1 + 1, window[1])
    ylo, yhi = max(j0, window[2]), min(j1 + 1, window[3])
    left, right = window[0] <= i0 < window[1], window[0] <= i1 < window[1]
    cells = np.empty((2 * max(xhi - xlo, 0) + 2 * max(yhi - ylo, 0), 2), np.int64)
    n = 0
    for y in range(ylo, yhi):
        if y == j0 or y == j1:
            for x in range(xlo, xhi):
                cells[n, 0], cells[n, 1] = y, x
                n += 1
        elif xwall:
            if left:
                cells[n, 0], cells[n, 1] = y, i0
                n += 1
            if right:
                cells[n, 0], cells[n, 1] = y, i1
                n += 1
    return cells[:n]


@njit(cache=True, fastmath=FASTMATH, _nrt=False)
def _gather_cell_walls(f, z, y, x, k, rect, xwall, vw, vn, eps, buf, wacc):
    """Pull one fluid cell next to platens into ``buf[:, k]`` with moving bounce-back.

    ``vw`` (4, 3) are the platen velocities (lattice units; normal and sliding parts), ``vn``
    the cell's normal velocities of :func:`wall_normal_velocities` (``vn[z, k]``);
    ``xwall`` says whether x is bounded by platens (else periodic). ``wacc[w]`` (6,)
    accumulates, per platen, the injected mass, the force (x, y, z) on the platen, and
    the cell's density deviation and weight for the pore pressure on the platen, both
    weighted by the cell's fluid fraction ``1 - eps`` (:func:`wall_step`).
    """
    nz, nx = f.shape[1], f.shape[3]
    rho_w = 1.0
    for q in range(Q):
        rho_w += f[q, z, y, x]
    for q in range(Q):
        xs = x - E[q, 0]
        if not xwall:
            xs = nx - 1 if xs < 0 else (0 if xs == nx else xs)
        zs = z - E[q, 2]
        zs = nz - 1 if zs < 0 else (0 if zs == nz else zs)
        # a wall link's source (inside the platen) is never read: any valid index will do
        pulled = f[q, zs, y - E[q, 1], xs]
        buf[q, k] = bounce_back_link(q, pulled, f[OPP[q], z, y, x], rho_w, y, x, rect, xwall,
                                     vw, vn[z, k, 0], vn[z, k, 1], wacc)
    pore_pressure_books(eps, z, y, x, rect, xwall, rho_w, wacc)


@njit(inline="always")
def link_platens(q, y, x, rect, xwall):
    """``(wx, wy)``: the x platen (0, 1) and the y platen (2, 3) that link ``q`` of fluid
    cell ``(y, x)`` comes through, -1 where none; its source ``x - e_q`` lies beyond them."""
    i0, i1, j0, j1 = rect[0], rect[1], rect[2], rect[3]
    xs = x - E[q, 0]
    ys = y - E[q, 1]
    wx = -1
    if xwall:
        wx = 0 if xs < i0 else (1 if xs > i1 else -1)
    wy = 2 if ys < j0 else (3 if ys > j1 else -1)
    return wx, wy


@njit(inline="always")
def _cell_weight(eps, z, y, x, tm):
    """PSM weight ``B`` (Eq. 22) of cell ``(z, y, x)``, 0 where no particle covers it."""
    et = np.float64(eps[0, z, y, x]) + np.float64(eps[1, z, y, x])
    return solid_weight(et, tm) if et > 0.0 else 0.0


@njit(inline="always")
def _solid_normal_velocity(eps, ids, z, y, x, axis, centres, vels, omegas, period):
    """Component ``axis`` of the solid velocity ``U_s = v + omega x r`` at cell ``(z, y, x)``,
    its particles' mean weighted by their covering (as the PSM weights them, Eq. 22)."""
    e1 = np.float64(eps[0, z, y, x])
    e2 = np.float64(eps[1, z, y, x])
    u = 0.0
    for s in range(2):
        es = e1 if s == 0 else e2
        if es > 0.0:
            p = ids[s, z, y, x]
            rx, ry, rz = lever_arm(centres, p, z, y, x, period)
            us = rigid_velocity(vels, omegas, p, rx, ry, rz)
            u += es / (e1 + e2) * us[axis]
    return u


@njit(inline="always")
def _line_normal_velocities(out, axis, v_platen, y, x, tm, eps, ids, centres, vels, omegas,
                            period):
    """``out[z]`` (nz,): the normal velocities of the moving-wall term along the z line of
    cells ``(:, y, x)`` next to a platen of normal velocity ``v_platen`` (component ``axis``)
    (:func:`wall_normal_velocities`)."""
    nz = len(out)
    deficit, wet = 0.0, 0.0
    for z in range(nz):
        b = _cell_weight(eps, z, y, x, tm)
        us = _solid_normal_velocity(eps, ids, z, y, x, axis, centres, vels, omegas, period) \
            if b > 0.0 else 0.0
        out[z] = (1.0 - b) * v_platen + b * us
        deficit += b * (v_platen - us)
        wet += 1.0 - b
    pad = max(0.0, 1.0 - wet) / nz
    share = deficit / (wet + nz * pad)
    for z in range(nz):
        out[z] += (1.0 - _cell_weight(eps, z, y, x, tm) + pad) * share


@njit(parallel=True, cache=True)
def wall_normal_velocities(cells, rect, xwall, vw, tau, eps, ids, centres, vels, omegas, period):
    """``(nz, n, 2)``: the normal velocity of the moving-wall term of each perimeter cell
    ``cells[k]`` (``y, x``) in each plane, for its links through an x platen (``[..., 0]``)
    and through a y platen (``[..., 1]``); 0 where it has none.

    A platen moving at ``v_w`` sweeps, next to a cell, the volume ``v_w`` per step; halfway
    bounce-back with the moving-wall term takes ``rho v_w`` of lattice mass from the cell.
    Where a particle covers the cell, most of that mass is the lattice fluid inside the
    particle, which the PSM drives at the solid velocity and hardly exchanges with the pores
    (Eq. 20 with ``B`` near 1 reflects its populations). A platen drawing away from the
    particles next to it (they follow at the speed of their centres, not of the platen)
    emptied that fluid (-130 Pa against a pore pressure of +15 Pa next to a side platen of
    the demo specimen after 1400 LBM steps, and +360 Pa next to the axial platens), while the
    pores, whose volume the motion changes, lost nothing; when the platen then crossed a
    node, the emptied cells drew the pore fluid next to it (docs/status.md).

    So a cell's share is split as the PSM splits its fluid: the fluid part ``1 - B`` moves
    with the platen, the solid part ``B`` with the particle, ``(1 - B) v_w + B U_s,n``
    (``U_s = v + omega x r``, weighted as in Eq. 22), and the rest, ``B (v_w - U_s,n)``, the
    volume the platen opens or closes between itself and the particle, is handed to the
    pore fluid of the same z line of cells (z is never decomposed, so this is the same on
    MPI ranks), each cell in proportion to its fluid part ``1 - B``. If the line holds less
    than one cell of fluid in all, the shortfall is spread evenly over its cells. The line's
    sum is ``nz v_w``, as before: the mass taken from the lattice per step is unchanged to
    first order, and booked exactly (``wacc``). Without particles ``v_w`` exactly.
    """
    nz = eps.shape[1]
    n = len(cells)
    vn = np.zeros((nz, n, 2))
    tm = tau - 0.5
    i0, i1, j0, j1 = rect[0], rect[1], rect[2], rect[3]
    for k in prange(n):
        y, x = cells[k, 0], cells[k, 1]
        wx = -1
        if xwall:
            wx = 0 if x == i0 else (1 if x == i1 else -1)
        wy = 2 if y == j0 else (3 if y == j1 else -1)
        if wx >= 0:
            _line_normal_velocities(vn[:, k, 0], 0, vw[wx, 0], y, x, tm, eps, ids, centres,
                                    vels, omegas, period)
        if wy >= 0:
            _line_normal_velocities(vn[:, k, 1], 1, vw[wy, 1], y, x, tm, eps, ids, centres,
                                    vels, omegas, period)
    return vn


@njit(inline="always", fastmath=FASTMATH)
def bounce_back_link(q, pulled, reflected, rho_w, y, x, rect, xwall, vw, vnx, vny, wacc):
    """Incoming population ``q`` of fluid cell ``(y, x)``: ``pulled`` (``f*_q`` of the
    neighbour ``x - e_q``) if that neighbour is fluid, else moving-wall bounce-back from
    ``reflected`` (``f*_-q`` of the cell itself), booking the mass and momentum given to the
    platen(s) in ``wacc`` (see :func:`_gather_cell_walls`). The wall velocity of the link is
    the platen's sliding velocity ``vw`` with the cell's normal velocity ``vnx`` through an x
    platen, ``vny`` through a y platen (:func:`wall_normal_velocities`)."""
    wx, wy = link_platens(q, y, x, rect, xwall)
    if wx < 0 and wy < 0:
        return pulled
    if wx >= 0 and wy >= 0:     # corner link: each platen supplies its own axis
        ux, uy = vnx, vny
        uz = 0.5 * (vw[wx, 2] + vw[wy, 2])
    elif wx >= 0:
        ux, uy, uz = vnx, vw[wx, 1], vw[wx, 2]
    else:
        ux, uy, uz = vw[wy, 0], vny, vw[wy, 2]
    c = 6.0 * W[q] * rho_w
    mx, my, mz = c * E[q, 0] * ux, c * E[q, 1] * uy, c * E[q, 2] * uz
    fin = reflected + mx + my + mz
    # momentum given to the platen by this link, relative to the reference pressure
    p = reflected + fin
    px, py, pz = -p * E[q, 0], -p * E[q, 1], -p * E[q, 2]
    if wx >= 0 and wy >= 0:
        wacc[wx, 0] += mx + 0.5 * mz
        wacc[wy, 0] += my + 0.5 * mz
        wacc[wx, 1] += px
        wacc[wy, 2] += py
        wacc[wx, 3] += 0.5 * pz
        wacc[wy, 3] += 0.5 * pz
    else:
        w = wx if wx >= 0 else wy
        wacc[w, 0] += mx + my + mz
        wacc[w, 1] += px
        wacc[w, 2] += py
        wacc[w, 3] += pz
    return fin


@njit(inline="always", fastmath=FASTMATH)
def pore_pressure_books(eps, z, y, x, rect, xwall, rho_w, wacc):
    """Add the fluid cell ``(z, y, x)``'s fluid fraction ``1 - eps`` and density deviation to
    the pore-pressure sums of the platens it touches."""
    i0, i1, j0, j1 = rect[0], rect[1], rect[2], rect[3]
    wet = 1.0 - (eps[0, z, y, x] + eps[1, z, y, x])
    dens = wet * (rho_w - 1.0)
    if xwall and x == i0:
        wacc[0, 4] += dens
        wacc[0, 5] += wet
    if xwall and x == i1:
        wacc[1, 4] += dens
        wacc[1, 5] += wet
    if y == j0:
        wacc[2, 4] += dens
        wacc[2, 5] += wet
    if y == j1:
        wacc[3, 4] += dens
        wacc[3, 5] += wet


@njit(cache=True, fastmath=FASTMATH, _nrt=False)
def collide_gathered_row(buf, z, cells, n, tau, omega_m, eps, ids, centres, vels, omegas,
                         period, mom, sol, acc, chunk, out, u2_limit, stats):
    """Collide the gathered incoming populations ``buf[:, :n]`` of the perimeter cells
    ``cells[:n]`` (``y, x``) of plane ``z`` into ``out[:, :n]``, with the forces of the
    particles that cover them into ``acc[chunk]``, and add the number of them that fail the
    instability check to ``stats[z]`` (:func:`lbm.kernels.rows.count_unstable`, after the
    bulk kernel's count; from the pre-collision moments ``mom`` (6, n), as the bulk's).

    One call per plane, so that the row functions' loops run over all its perimeter cells,
    not over the one or two cells of a row next to the x platens. Every cell takes the PSM
    collision, which is BGK up to rounding where no particle covers it: a cell's arithmetic
    must not depend on the other cells of its list, which differ between a serial lattice and
    its blocks on MPI ranks (``tests/lbm/mpi_walls_check.py``: bit-identical along y)."""
    moments_row(buf, n, mom)
    m = mom.shape[1]
    stats[z] += count_unstable(mom.reshape(-1), M_RHO * m, M_U2 * m, n, u2_limit)
    solid_row(eps, ids, z, cells, n, mom, tau, centres, vels, omegas, period, sol, acc, chunk)
    collide_psm_row(buf, n, mom, sol, 1.0 / tau, omega_m, out)


@njit(cache=True, fastmath=FASTMATH, _nrt=False)
def _update_plane(f, g, z, cells, rect, xwall, vw, vn, tau, omega_m, eps, ids, centres, vels,
                  omegas, period, buf, mom, sol, out, acc, chunk, wacc, u2_limit, stats):
    """The perimeter cells ``cells`` of plane ``z``: gather from ``f`` with bounce-back,
    collide, write to ``g``. Compiled without reference counting: its atomic increments,
    at every call of a helper that takes arrays, each waited for the loads before it, which
    made the scattered loads of the cells next to the x platens one at a time."""
    n = len(cells)
    for k in range(n):
        _gather_cell_walls(f, z, cells[k, 0], cells[k, 1], k, rect, xwall, vw, vn, eps, buf,
                           wacc)
    collide_gathered_row(buf, z, cells, n, tau, omega_m, eps, ids, centres, vels, omegas,
                         period, mom, sol, acc, chunk, out, u2_limit, stats)
    for k in range(n):
        for q in range(Q):
            g[q, z, cells[k, 0], cells[k, 1]] = out[q, k]


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def wall_step(f, g, rect, xwall, vw, tau, omega_m, eps, ids, centres, vels, omegas, period, acc,
              wacc, window, u2_limit, stats):
    """Redo the update of the perimeter cells of the fluid rectangle with the platens.

    Call after the bulk kernel of the same step (same ``f``, ``g``, ``acc``, ``stats``; forces
    of the perimeter cells are added to ``acc[chunk]`` with the chunks of
    :func:`lbm.kernels.psm.psm_step`, their unstable cells to ``stats[z]``, which the bulk
    kernel has set from the interior: the two together cover the fluid rectangle).

    Parameters
    ----------
    rect : (4,) int64
        ``i0, i1, j0, j1`` from :func:`fluid_rectangle` (``0, nx-1`` if x is periodic), in
        the indices of ``f``; it may reach beyond ``f`` (a block of a decomposed lattice).
    xwall : bool
        True if x is bounded by the x platens, False if x is periodic (y platens only).
    vw : (4, 3) float64
        Velocity of each platen (x-min, x-max, y-min, y-max), lattice units.
    wacc : (nz, 4, 6) float64, out
        Per z plane and platen: injected mass, force x, y, z on the platen (lattice units,
        relative to the reference pressure), and over the cells next to the platen the sums
        of ``(1 - eps) (rho - 1)`` and of ``1 - eps`` (``eps`` the cell's particle covering
        fraction): the pore pressure on the platen is their ratio times c_s^2.
    window : (4,) int64
        ``x0, x1, y0, y1``: only perimeter cells with ``x0 <= x < x1``, ``y0 <= y < y1`` are
        updated (the whole array on one process, the owned cells of a block otherwise).
    u2_limit : float
        As in :func:`lbm.kernels.bgk.bgk_step`.
    stats : (nz,) float64, in/out
        The bulk kernel's count of unstable cells of this step
        (:func:`lbm.kernels.bgk.bgk_step`); the perimeter cells' are added.
    Other parameters as in :func:`lbm.kernels.psm.psm_step`.
    """
    nz = f.shape[1]
    cells = perimeter_cells(rect, xwall, window)
    n = len(cells)
    vn = wall_normal_velocities(cells, rect, xwall, vw, tau, eps, ids, centres, vels, omegas,
                                period)
    wacc[:] = 0.0
    nchunk = acc.shape[0]
    for c in prange(nchunk):
        buf = np.empty((Q, n))
        mom = np.empty((6, n))
        sol = np.empty((9, n))
        out = np.empty((Q, n), g.dtype)
        for z in range(c * nz // nchunk, (c + 1) * nz // nchunk):
            _update_plane(f, g, z, cells, rect, xwall, vw, vn, tau, omega_m, eps, ids, centres,
                          vels, omegas, period, buf, mom, sol, out, acc, c, wacc[z], u2_limit,
                          stats)


@njit(cache=True)
def column_mass(f, x, y0, y1):
    """Lattice mass of cells ``(:, y0..y1, x)`` (shifted populations)."""
    m = 0.0
    for z in range(f.shape[1]):
        for y in range(y0, y1 + 1):
            m += 1.0
            for q in range(Q):
                m += f[q, z, y, x]
    return m


@njit(cache=True)
def row_mass(f, y, x0, x1):
    """Lattice mass of cells ``(:, y, x0..x1)``."""
    m = 0.0
    for z in range(f.shape[1]):
        for x in range(x0, x1 + 1):
            m += 1.0
            for q in range(Q):
                m += f[q, z, y, x]
    return m


@njit(cache=True)
def cell_density(f, z, y, x):
    """Lattice density of cell (z, y, x) (shifted populations), summed in direction order."""
    rho = 1.0
    for q in range(Q):
        rho += f[q, z, y, x]
    return rho


@njit(cache=True)
def refill_cell(f, eps, z, y, x, ys, xs, ux, uy, rho_pore):
    """Fill cell (z, y, x) with the equilibrium at velocity (ux, uy, 0) and the density of
    its neighbour (z, ys, xs) blended towards the pore density ``rho_pore`` by the
    neighbour's particle covering: ``rho = rho_pore + (1 - eps_n) (rho_n - rho_pore)``
    (``rho_n`` alone when ``rho_pore`` is NaN: no pore fluid next to the platen).

    The lattice fluid inside a particle is not pore fluid (the PSM drives it at the solid
    velocity, and next to a platen it is stretched or squeezed by hundreds of Pa); copied
    into a refilled cell, which the particle covers only in part, it became pore fluid: on
    the demo specimen the pore pressure read next to a side platen jumped from +12 to -38 Pa
    at the crossing step itself (sigma_c 50 Pa; continuous now). The larger drop that
    followed within 20 steps came from the particles' lattice fluid next to the platen,
    emptied by the moving-wall term before :func:`wall_normal_velocities` (docs/status.md).
    Returns the mass added: the density of the populations as stored (in fp32 the rounded
    ones; booking the density asked for instead moved the fluid mass by up to 4e-9 per
    cell, 1.7e-12 of the fluid for a move that refilled 600 cells).
    """
    rho = cell_density(f, z, ys, xs)
    if rho_pore == rho_pore:
        wet = 1.0 - min(eps[0, z, ys, xs] + eps[1, z, ys, xs], 1.0)
        rho = rho_pore + wet * (rho - rho_pore)
    usq = ux * ux + uy * uy
    for q in range(Q):
        eu = E[q, 0] * ux + E[q, 1] * uy
        f[q, z, y, x] = W[q] * (rho - 1.0 + rho * (3.0 * eu + 4.5 * eu * eu - 1.5 * usq))
    return cell_density(f, z, y, x)


@njit(cache=True)
def boundary_pore_terms(f, eps, rect, window, shift, xwall, out):
    """Per fluid cell next to each platen (the lines ``x = i0``, ``x = i1``, ``y = j0``,
    ``y = j1`` of ``rect``, inside ``window``): ``out[w, 0, z, k]`` = its fluid fraction
    ``1 - eps`` times its density deviation, ``out[w, 1, z, k]`` = the fluid fraction, at
    ``k`` its global index along the platen (local index + ``shift``: (x, y) offsets).
    ``out`` (4, 2, nz, L) is zero elsewhere, so that on a decomposed lattice the sum of the
    ranks' arrays holds every cell exactly once (:func:`pore_reference`)."""
    i0, i1, j0, j1 = rect[0], rect[1], rect[2], rect[3]
    for w in range(4):
        if w < 2:
            x = rect[w]
            if not (xwall and window[0] <= x < window[1]):
                continue
            for z in range(f.shape[1]):
                for y in range(max(j0, window[2]), min(j1 + 1, window[3])):
                    _pore_term(f, eps, z, y, x, out[w, :, z], y + shift[1])
        else:
            y = rect[w]
            if not window[2] <= y < window[3]:
                continue
            for z in range(f.shape[1]):
                for x in range(max(i0, window[0]), min(i1 + 1, window[1])):
                    _pore_term(f, eps, z, y, x, out[w, :, z], x + shift[0])


@njit(cache=True)
def _pore_term(f, eps, z, y, x, out, k):
    """``out[:, k]`` = cell (z, y, x)'s fluid fraction times its density deviation, and its
    fluid fraction (:func:`boundary_pore_terms`)."""
    wet = 1.0 - (eps[0, z, y, x] + eps[1, z, y, x])
    out[0, k] = wet * (cell_density(f, z, y, x) - 1.0)
    out[1, k] = wet


@njit(cache=True)
def pore_reference(terms):
    """(4,) pore density next to each platen from :func:`boundary_pore_terms` (summed over
    ranks): the fluid-fraction weighted mean density of the cells next to it, summed in
    global order (the same on every decomposition); NaN where no pore fluid touches it."""
    reference = np.full(4, np.nan)
    for w in range(4):
        dens, wet = 0.0, 0.0
        for z in range(terms.shape[2]):
            for k in range(terms.shape[3]):
                dens += terms[w, 0, z, k]
                wet += terms[w, 1, z, k]
        if wet > 0.0:
            reference[w] = 1.0 + dens / wet
    return reference


@njit(cache=True)
def _cover_column(f, x, rect, window):
    """Mass of the column ``x`` of the rectangle inside ``window`` (0 if ``x`` is outside)."""
    if not window[0] <= x < window[1]:
        return 0.0
    return column_mass(f, x, max(rect[2], window[2]), min(rect[3], window[3] - 1))


@njit(cache=True)
def _cover_row(f, y, rect, window):
    """Mass of the row ``y`` of the rectangle inside ``window`` (0 if ``y`` is outside)."""
    if not window[2] <= y < window[3]:
        return 0.0
    return row_mass(f, y, max(rect[0], window[0]), min(rect[1], window[1] - 1))


@njit(cache=True)
def _refill_column(f, eps, x, xs, rect, window, vw, strip, w, rho_pore):
    """Refill the column ``x`` of the rectangle inside ``window`` from column ``xs``."""
    if window[0] <= x < window[1]:
        for z in range(f.shape[1]):
            for y in range(max(rect[2], window[2]), min(rect[3] + 1, window[3])):
                strip[w] += refill_cell(f, eps, z, y, x, y, xs, vw[w, 0], vw[w, 1], rho_pore)


@njit(cache=True)
def _refill_row(f, eps, y, ys, rect, window, vw, strip, w, rho_pore):
    """Refill the row ``y`` of the rectangle inside ``window`` from row ``ys``."""
    if window[2] <= y < window[3]:
        for z in range(f.shape[1]):
            for x in range(max(rect[0], window[0]), min(rect[1] + 1, window[1])):
                strip[w] += refill_cell(f, eps, z, y, x, ys, x, vw[w, 0], vw[w, 1], rho_pore)


@njit(cache=True)
def move_rectangle(f, rect, new_rect, vw, strip, window, eps, rho_pore):
    """Cover / uncover cells so that ``rect`` becomes ``new_rect``, keeping the mass books.

    A covered cell's lattice mass leaves the rectangle and is taken off ``strip[w]``; an
    uncovered cell is refilled (:func:`refill_cell`, from its neighbour towards the fluid,
    at the platen velocity, the neighbour's density blended towards the pore density
    ``rho_pore[w]`` next to platen ``w`` by its particle covering ``eps``, the solids' map
    of the same cells) and its mass added to ``strip[w]``, so that
    ``lattice mass - sum(strip)`` is unchanged. x platens are moved first, then y platens
    (over the updated x range). ``rect`` (4,) int64 and ``strip`` (4,) are updated in place.

    Only cells inside ``window`` (``x0, x1, y0, y1``, as in :func:`wall_step`) are read or
    written: the whole array on one process; on a block of a decomposed lattice its owned
    cells, ``strip`` then books this block's share and a refilled cell next to a block
    face reads its neighbour from the (freshly exchanged) ghost layer.
    """
    while rect[0] != new_rect[0]:                      # x-min
        if new_rect[0] > rect[0]:
            strip[0] -= _cover_column(f, rect[0], rect, window)
            rect[0] += 1
        else:
            rect[0] -= 1
            _refill_column(f, eps, rect[0], rect[0] + 1, rect, window, vw, strip, 0,
                         rho_pore[0])
    while rect[1] != new_rect[1]:                      # x-max
        if new_rect[1] < rect[1]:
            strip[1] -= _cover_column(f, rect[1], rect, window)
            rect[1] -= 1
        else:
            rect[1] += 1
            _refill_column(f, eps, rect[1], rect[1] - 1, rect, window, vw, strip, 1,
                         rho_pore[1])
    while rect[2] != new_rect[2]:                      # y-min
        if new_rect[2] > rect[2]:
            strip[2] -= _cover_row(f, rect[2], rect, window)
            rect[2] += 1
        else:
            rect[2] -= 1
            _refill_row(f, eps, rect[2], rect[2] + 1, rect, window, vw, strip, 2,
                         rho_pore[2])
    while rect[3] != new_rect[3]:                      # y-max
        if new_rect[3] < rect[3]:
            strip[3] -= _cover_row(f, rect[3], rect, window)
            rect[3] -= 1
        else:
            rect[3] += 1
            _refill_row(f, eps, rect[3], rect[3] - 1, rect, window, vw, strip, 3,
                         rho_pore[3])
