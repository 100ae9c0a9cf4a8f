"""Mapping spheres onto the lattice: per-cell covering fractions of up to two particles.

Covering fraction of a cell (unit cube centred on the cell centre) by a sphere of radius
R at distance d from the cell centre:

* ``d <= R - sqrt(3)/2``: the cube is inside, ``eps = 1``;
* ``d >= R + sqrt(3)/2``: outside, ``eps = 0``;
* otherwise (cells cut by the surface, ~ 4 pi R^2 of them, so the cost grows with
  N (d/dx)^2; the mapping evaluates this formula only on the cells that are not surely
  inside): the exact volume of the cube below the tangent plane of the sphere nearest
  the cell centre, shifted by the mean sag of the sphere over the cell,
  ``s = R - d - 1/(12 d)`` (the surface ``|x - c| = R`` expanded to second order about the
  cell centre, averaged over the cube: ``<|delta_perp|^2> = 1/6``). The cube-plane volume
  is a smooth piecewise cubic in ``s`` and in the normal, so the mapped volume is smooth
  in the particle position.

Slots: each cell keeps the two particles with the largest fractions; if their fractions
sum past 1 (overlapping particles) both are scaled so the sum is 1.
"""

import math

import numpy as np
from numba import get_num_threads, njit, prange

from lbm.kernels import FASTMATH

_HALF_DIAG = 0.5 * math.sqrt(3.0)
_MIN_NORMAL = 1e-3  # the volume is even in each normal component, so the error is O(1e-6)


@njit(inline="always")
def _cube3(t):
    m = max(t, 0.0)
    return m * m * m


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def cube_fraction_below_plane(nx, ny, nz, s):
    """Volume of the unit cube centred at 0 on the side ``n . p <= s`` (|n| = 1).

    Inclusion-exclusion over the 8 cube corners, unrolled and branch-free.
    """
    a1 = max(abs(nx), _MIN_NORMAL)
    a2 = max(abs(ny), _MIN_NORMAL)
    a3 = max(abs(nz), _MIN_NORMAL)
    b = s + 0.5 * (a1 + a2 + a3)
    if b <= 0.0:
        return 0.0
    if b >= a1 + a2 + a3:
        return 1.0
    total = ((_cube3(b) - _cube3(b - a1) - _cube3(b - a2) - _cube3(b - a3))
             + (_cube3(b - a1 - a2) + _cube3(b - a1 - a3) + _cube3(b - a2 - a3))
             - _cube3(b - a1 - a2 - a3))
    return min(1.0, max(0.0, total / (6.0 * a1 * a2 * a3)))


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def cell_fraction(dx, dy, dz, radius):
    """Covering fraction of the cell whose centre is at ``(dx, dy, dz)`` from the sphere centre."""
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if d <= radius - _HALF_DIAG:
        return 1.0
    if d >= radius + _HALF_DIAG:
        return 0.0
    inv = 1.0 / d
    return cube_fraction_below_plane(dx * inv, dy * inv, dz * inv, radius - d - 1.0 / (12.0 * d))


# Cells per call of _chunk_fractions: a constant trip count, fully vectorised (one AVX2 or
# AVX-512 ymm vector of fp64). The cells that need the formula are the ends of a sphere's rows,
# 1-3 cells each at the paper's 6-12 cells per diameter, and the short rows near its poles:
# 4 wastes fewer lanes than 8 (825x825x16 lattice, 10,000 spheres, one thread, in one process:
# the interior left out with chunks of 4, 95.7-95.8 ms, of 8, 96.5-96.6; whole rows in chunks
# of 8, 102.7-103.2; of 16, slower still).
_CHUNK = 4


@njit(inline="always", fastmath=FASTMATH, error_model="numpy")
def _inside_span(cx, xlo, m, dyz2, r):
    """``(nl, nin)``: cells ``nl .. nl + nin - 1`` of the row ``xlo .. xlo + m - 1`` are
    surely inside the sphere (``d <= r - sqrt(3)/2``, where the fraction is exactly 1); the
    span is shrunk by a relative 1e-12 so that no cell on its edge is taken in by rounding."""
    inner = r - _HALF_DIAG
    rin2 = inner * inner - dyz2
    if inner <= 0.0 or rin2 <= 0.0:
        return m, 0
    rin = math.sqrt(rin2) * (1.0 - 1e-12) - 1e-9
    ilo = int(math.ceil(cx - rin))
    ihi = int(math.floor(cx + rin))
    if ihi < ilo:
        return m, 0
    return ilo - xlo, ihi - ilo + 1


@njit(inline="always", fastmath=FASTMATH, error_model="numpy")
def _row_fractions(dy, dz, r, cx, xlo, m, out):
    """``out[i] = cell_fraction(xlo + i - cx, dy, dz, r)`` for ``i < m`` (``out`` needs
    ``_CHUNK - 1`` cells to spare): the cells surely inside (:func:`_inside_span`) are set to
    1; the others, at the two ends, take the same formula as :func:`cell_fraction`, written
    branch-free (selects instead of ``if``, no ``min``/``max`` calls) in chunks of constant
    length so that it vectorises.
    """
    nl, nin = _inside_span(cx, xlo, m, dy * dy + dz * dz, r)
    for c0 in range(0, nl, _CHUNK):
        _chunk_fractions(dy, dz, r, cx, xlo + c0, out[c0:c0 + _CHUNK])
    for c0 in range(nl + nin, m, _CHUNK):
        _chunk_fractions(dy, dz, r, cx, xlo + c0, out[c0:c0 + _CHUNK])
    for i in range(nl, nl + nin):  # after the ends: the left end's last chunk may reach here
        out[i] = 1.0


@njit(inline="always", fastmath=FASTMATH, error_model="numpy")
def _chunk_fractions(dy, dz, r, cx, xlo, out):
    dyz2 = dy * dy + dz * dz
    ay, az = abs(dy), abs(dz)
    x0 = xlo - cx  # one int -> float conversion, not one per lane (AVX2 has no vector form)
    for i in range(_CHUNK):
        ddx = x0 + i
        d = math.sqrt(ddx * ddx + dyz2)
        dd = d if d > 1e-12 else 1e-12
        inv = 1.0 / dd
        a1 = abs(ddx) * inv
        a2 = ay * inv
        a3 = az * inv
        a1 = a1 if a1 > _MIN_NORMAL else _MIN_NORMAL
        a2 = a2 if a2 > _MIN_NORMAL else _MIN_NORMAL
        a3 = a3 if a3 > _MIN_NORMAL else _MIN_NORMAL
        asum = a1 + a2 + a3
        b = (r - dd - inv / 12.0) + 0.5 * asum
        total = ((_cube3(b) - _cube3(b - a1) - _cube3(b - a2) - _cube3(b - a3))
                 + (_cube3(b - a1 - a2) + _cube3(b - a1 - a3) + _cube3(b - a2 - a3))
                 - _cube3(b - a1 - a2 - a3))
        v = total / (6.0 * a1 * a2 * a3)
        v = v if v < 1.0 else 1.0
        v = v if v > 0.0 else 0.0
        v = 1.0 if b >= asum else v
        v = 0.0 if b <= 0.0 else v
        v = 1.0 if d <= r - _HALF_DIAG else v
        v = 0.0 if d >= r + _HALF_DIAG else v
        out[i] = v


@njit(inline="always", error_model="numpy")
def _insert_row(eps, ids, z, y, xlo, m, nx, xperiodic, frac, p):
    """Insert the fractions ``frac[:m]`` of sphere ``p`` into cells ``xlo..xlo+m-1`` of row
    ``(z, y)`` (wrapped if ``xperiodic``, else clipped). Returns whether a cell of the row now
    holds two particles."""
    if xperiodic:  # at most two runs: m <= nx (check_periodic_reach)
        start = xlo % nx
        first = min(m, nx - start)
        two = _insert_run(eps, ids, z, y, start, frac, 0, first, p)
        if first < m:
            two |= _insert_run(eps, ids, z, y, 0, frac, first, m - first, p)
        return two
    lo = max(xlo, 0)
    hi = min(xlo + m, nx)
    return hi > lo and _insert_run(eps, ids, z, y, lo, frac, lo - xlo, hi - lo, p)


@njit(inline="always", error_model="numpy")
def _insert_run(eps, ids, z, y, x0, frac, f0, count, p):
    """Cells ``x0 .. x0 + count - 1`` of row ``(z, y)`` take the fractions ``frac[f0:]`` of
    sphere ``p`` where they are among the cell's two largest (a zero fraction changes
    nothing), without branches; returns whether a cell of the run holds two particles.
    Against one branch per cell, the paper's case (9409 spheres, 924x832x13) in one process,
    six rounds: 44.1-45.1 ms against 45.4-46.6 on 2 threads, 84.3-85.1 against 85.8-88.9 on
    1, bit-identical ``eps`` and ``ids``."""
    used = False
    for i in range(count):
        x = x0 + i
        e = np.float32(frac[f0 + i])
        first, second = eps[0, z, y, x], eps[1, z, y, x]
        first_id = ids[0, z, y, x]
        top = e > first
        beats_second = e > second
        new_second = first if top else (e if beats_second else second)
        eps[0, z, y, x] = e if top else first
        ids[0, z, y, x] = p if top else first_id
        eps[1, z, y, x] = new_second
        ids[1, z, y, x] = first_id if top else (p if beats_second else ids[1, z, y, x])
        used |= new_second > 0.0
    return used


@njit(inline="always")
def _clear_row(eps, ids, z, y):
    """Empty both slots of row ``(z, y)``. Rows are cleared just before their first insertion
    (then still in cache), not all at once: clearing a whole plane first wrote 4 arrays of it
    out to memory and read them back during the insertions (825x825x16 lattice, 10,000
    spheres: 68 ms against 84 ms)."""
    eps[0, z, y] = 0.0
    eps[1, z, y] = 0.0
    ids[0, z, y] = -1
    ids[1, z, y] = -1


#: smallest sphere radius the mapping takes, cells: the mapped volume of a sphere is off by
#: up to 3.5% at 1 cell (over 40 random centres), 10% at 0.8, and 0 at 0.5 on a node; 1.2%
#: at 1.5, 0.12% at 3 (the paper's 6 cells per diameter)
MIN_RADIUS_CELLS = 1.0


def check_radii(radii_cells):
    """ValueError unless every radius (cells) is finite, positive and at least
    :data:`MIN_RADIUS_CELLS`."""
    radii = np.asarray(radii_cells, dtype=np.float64)
    if radii.size == 0:
        return
    if not np.isfinite(radii).all():
        raise ValueError("particle radii must be finite")
    if radii.min() <= 0.0:
        raise ValueError("particle radii must be positive")
    if radii.min() < MIN_RADIUS_CELLS:
        raise ValueError(
            f"a sphere of radius {radii.min():.3g} cells is below the {MIN_RADIUS_CELLS:g} "
            "cell the covering fractions resolve (mapped volume off by 3.5% at 1 cell, "
            "10% at 0.8, all of it at 0.5); refine dx (the paper uses 6 cells per diameter)")


def check_periodic_reach(radii, periodic_lengths):
    """ValueError if a sphere reaches its own periodic image along one of the axes of
    ``periodic_lengths`` ({axis name: length in cells}; ``radii`` in cells).

    The cells a sphere covers lie within ``R + sqrt(3)/2`` of its centre. Below half the
    period a row meets each sphere once (which :func:`map_spheres` assumes). A run of cells
    along x may still go past the half period (a sphere covering whole rows), which the
    kernels correct for (:func:`lbm.kernels.rows._wrap_start`).
    """
    radii = np.asarray(radii, dtype=np.float64)
    if radii.size == 0:
        return
    reach = float(radii.max()) + _HALF_DIAG
    for axis, length in periodic_lengths.items():
        if reach >= 0.5 * length:
            raise ValueError(
                f"a sphere of radius {reach - _HALF_DIAG:.4g} cells reaches its own periodic "
                f"image along {axis} ({length} cells): the radius plus half a cell diagonal "
                f"({reach:.4g}) must stay below half the box ({0.5 * length:g}); lengthen the "
                f"box along {axis} or put platens there")


def row_order(centres):
    """Permutation listing particles by the lattice cell of their centre, z slowest, then y,
    then x; centres in one cell by their exact z, y, x. So it does not depend on the order
    the particles come in, and neither does anything the solver computes with it.

    The bulk kernels walk the lattice plane by plane and row by row, and read the data of
    each particle they meet (centre, velocities, force sums). In this order the particles of
    one row sit together in memory, in any order they were given: on the benchmark's FCC bed
    at 208^3 on 2 threads the in-place PSM step took 10.1 ns per cell sorted against 13.4 in
    the bed's own x-major order and 15.1 shuffled (fp64; ``docs/lbm-performance.md``,
    "2026-12-18, second session").

    ``centres`` (N, 3) in cell-index coordinates (columns x, y, z).
    """
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    cells = np.rint(c)
    return np.lexsort((c[:, 0], c[:, 1], c[:, 2], cells[:, 0], cells[:, 1], cells[:, 2]))


def numbered_as_given(ids, src):
    """``ids`` (kernel particle indices, -1 where empty) renumbered with ``src``, the caller's
    index of each kernel particle (``-1`` stays ``-1``)."""
    lookup = np.full(len(src) + 1, -1, dtype=ids.dtype)  # ids of -1 pick the last entry
    lookup[:-1] = src
    return lookup[ids]


#: a kept mapping is that of spheres less than this many cells from where they are
MAX_REMAP_DISTANCE = 0.5


class MappingReuse:
    """Whether the covering fractions of the last mapping may serve the particles as they
    are now.

    ``distance`` (cells): the last mapping is kept while no centre has moved this far from
    where it was mapped (and the particles are the same, with the same radii); 0, the
    default and the paper's practice, maps every time. A kept mapping is that of spheres
    displaced by less than ``distance``; the solid velocities, the lever arms of the
    torques and everything else the kernels compute take the current centres. Measured
    effect on a coupled run: ``docs/lbm.md`` (Re-mapping).
    """

    def __init__(self, distance: float = 0.0):
        distance = float(distance)
        if not 0.0 <= distance < MAX_REMAP_DISTANCE:
            raise ValueError(f"remap distance must be in [0, {MAX_REMAP_DISTANCE}) cells, got "
                             f"{distance}")
        self.distance = distance
        self.centres = None  # (N, 3) centres of the last mapping, in the order given
        self.radii = None
        self.mappings = 0  # mappings of at least one particle

    def keeps(self, centres, radii) -> bool:
        """True when the last mapping may be kept for ``centres``, ``radii``."""
        if (self.distance == 0.0 or self.centres is None
                or centres.shape != self.centres.shape or not np.array_equal(radii, self.radii)):
            return False
        step = centres - self.centres
        moved = np.einsum("ij,ij->i", step, step)
        return not (moved.size and moved.max() >= self.distance * self.distance)

    def forget(self) -> None:
        """Map the next particles whatever their displacement (a state is being restored)."""
        self.centres = None

    def mapped_centres(self, centres):
        """The centres of the last mapping, for a checkpoint (``centres`` if none yet)."""
        return np.array(centres if self.centres is None else self.centres, copy=True)

    def mapped(self, centres, radii) -> None:
        """Record a mapping of ``centres``, ``radii``."""
        self.centres = np.array(centres, dtype=np.float64, copy=True)
        self.radii = np.array(radii, dtype=np.float64, copy=True)
        self.mappings += len(self.centres) > 0


def map_spheres(centres, radii, periodic, eps, ids):
    """Fill the covering fractions and particle indices of every cell.

    Parameters
    ----------
    centres : (N, 3) float64
        Sphere centres in cell-index coordinates (cell (i, j, k) has centre (i, j, k)),
        columns x, y, z.
    radii : (N,) float64
        Radii in cells.
    periodic : (3,) bool
        Periodic axes (x, y, z); on other axes cells outside the box are dropped.
    eps : (2, nz, ny, nx) float32, out
        Covering fractions, largest first; renormalised so that ``eps[0] + eps[1] <= 1``.
    ids : (2, nz, ny, nx) int32, out
        Particle indices (-1 where empty).

    Parallel over blocks of rows (each row written by one block only: no races). Each z
    plane is cut into enough blocks for 8 per thread, at most one per 16 rows, so that they
    balance over the threads when a few central planes hold most of the spheres' cells (the
    paper's 13 planes on 2 threads: 46-48 ms against 50-52 ms with one block per plane).
    Each cell meets the spheres in the same order in any split, so the result does not
    depend on the thread count.
    """
    ny, nz = eps.shape[2], eps.shape[1]
    ny_blocks = max(1, min(ny // 16, -(-8 * get_num_threads() // nz)))
    _map_row_blocks(centres, radii, periodic, eps, ids, ny_blocks)


@njit(parallel=True, cache=True, fastmath=FASTMATH, error_model="numpy")
def _map_row_blocks(centres, radii, periodic, eps, ids, ny_blocks):
    """:func:`map_spheres` with each z plane cut into ``ny_blocks`` blocks of rows."""
    nz, ny, nx = eps.shape[1], eps.shape[2], eps.shape[3]
    n = centres.shape[0]
    # visiting particles in order of y keeps the touched rows in cache
    order = np.argsort(centres[:, 1] * nx + centres[:, 0])
    rmax = radii.max() if n > 0 else 0.0
    for task in prange(nz * ny_blocks):
        z = task // ny_blocks
        y0 = (task % ny_blocks) * ny // ny_blocks
        y1 = (task % ny_blocks + 1) * ny // ny_blocks
        fresh = np.ones(y1 - y0, np.bool_)  # rows not cleared yet (see _clear_row)
        two = np.zeros(y1 - y0, np.bool_)  # rows with a second slot: may need renormalising
        frac = np.empty(2 * int(rmax + _HALF_DIAG) + 3 + _CHUNK)
        for k in range(n):
            p = order[k]
            r = radii[p]
            cz = centres[p, 2]
            reach = r + _HALF_DIAG
            dz = z - cz
            if periodic[2]:
                dz -= nz * np.rint(dz / nz)
            if abs(dz) >= reach:
                continue
            ry = math.sqrt(reach * reach - dz * dz)
            ylo = int(math.ceil(centres[p, 1] - ry))
            yhi = int(math.floor(centres[p, 1] + ry))
            for yy in range(ylo, yhi + 1):
                y = yy % ny if periodic[1] else yy
                if y < y0 or y >= y1:
                    continue
                dy = yy - centres[p, 1]
                rem = reach * reach - dz * dz - dy * dy
                if rem <= 0.0:
                    continue
                rx = math.sqrt(rem)
                xlo = int(math.ceil(centres[p, 0] - rx))
                xhi = int(math.floor(centres[p, 0] + rx))
                m = xhi - xlo + 1
                if fresh[y - y0]:
                    _clear_row(eps, ids, z, y)
                    fresh[y - y0] = False
                _row_fractions(dy, dz, r, centres[p, 0], xlo, m, frac)
                if _insert_row(eps, ids, z, y, xlo, m, nx, periodic[0], frac, p):
                    two[y - y0] = True
        for y in range(y0, y1):
            if fresh[y - y0]:
                _clear_row(eps, ids, z, y)
            if not two[y - y0]:
                continue
            for x in range(nx):
                t = eps[0, z, y, x] + eps[1, z, y, x]
                if t > 1.0:
                    eps[0, z, y, x] /= t
                    eps[1, z, y, x] /= t
