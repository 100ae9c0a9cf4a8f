"""In-place collide-and-stream with the AA pattern (Bailey et al. 2009): the bulk of a lattice.

One population array instead of two. Two kinds of step alternate; with ``C_q(x)`` the
post-collision population ``q`` of cell ``x`` (what the two-grid pull kernels of
:mod:`lbm.kernels.bgk` / :mod:`lbm.kernels.psm` leave in ``g``):

* **odd** step: the stored state is *swapped*, ``F[OPP q](x) = C_q(x)``. Cell ``x`` reads its
  incoming ``q`` from ``F[OPP q](x - e_q)``, collides, and writes its outgoing ``q`` to
  ``F[q](x + e_q)``: the state becomes *streamed*, ``F[q](x + e_q) = C'_q(x)``.
* **even** step: cell ``x`` reads its incoming ``q`` from ``F[q](x)`` (already streamed),
  collides, and writes its outgoing ``q`` to ``F[OPP q](x)``: swapped again.

In both, direction array ``r`` is read and written at the same index ``x + e_r`` (odd) or
``x`` (even) by one cell only, so a step is race-free in any order and needs no second grid:
240 B per fp64 update with ordinary stores (no write-allocate, half the memory).

Periodic on every axis; with platens (:mod:`lbm.inplace_walls`) or on a block of
:class:`lbm.parallel.ParallelFluid`, ``window`` restricts the update to the cells it owns.

The per-direction arrays are slices of one flat buffer whose stride is padded
(:func:`direction_stride`): with strides a multiple of 4 KiB the stores of one direction
and the loads of the next share their low address bits and the core stalls on false
store-to-load dependences (4K aliasing; measured 1.3-1.6x slower without the pad).

Vectorisation: the cell loops are written out in :func:`_plane`, which is compiled with
``noalias`` array arguments (:data:`lbm.kernels.NOALIAS`); the 15 direction arrays are
disjoint slices, so that is true, and LLVM vectorises the loads and stores of different
arrays without run-time overlap checks. The two end cells of a row in an odd step, whose x
index wraps, are segments of their own through the same loops (each copy of them adds
compile time). One call of :func:`_plane` does a whole z plane: a call that passes the 15
arrays costs some 70 ns, which, paid for every segment of every row when the loops had a
function of their own, cost several per cent of a step (measured in
``docs/lbm-performance.md``, 2026-12-17).
"""

import numpy as np
from numba import njit, prange, uint64

from lbm.kernels import NOALIAS, OPT, first_call_scheduled
from lbm.kernels.intrinsics import typed
from lbm.kernels.rows import (
    R_B1,
    R_B2,
    R_BT,
    R_RHO,
    R_UX,
    R_UY,
    R_UZ,
    R_V1,
    R_V2,
    S,
    _bgk15,
    _psm15,
    block_has_solid,
    block_scratch,
    force_block,
    inverse_period,
    row_buffer,
    solid_block,
    unstable,
)

#: padding (bytes) added to each direction's stride, see the module notes; 9 lines
DIRECTION_PAD_BYTES = 576


def direction_stride(cells: int, itemsize: int) -> int:
    """Elements between the starts of two direction arrays: ``cells`` rounded up to whole
    64-byte lines plus :data:`DIRECTION_PAD_BYTES`."""
    line = 64 // itemsize
    return -(-cells // line) * line + DIRECTION_PAD_BYTES // itemsize


@njit(inline="always", **OPT)
def directions(buf, stride, cells):
    """The 15 direction arrays ``buf[q * stride : q * stride + cells]`` as a tuple."""
    s = stride
    n = cells
    return (buf[0:n], buf[s:s + n], buf[2 * s:2 * s + n], buf[3 * s:3 * s + n],
            buf[4 * s:4 * s + n], buf[5 * s:5 * s + n], buf[6 * s:6 * s + n],
            buf[7 * s:7 * s + n], buf[8 * s:8 * s + n], buf[9 * s:9 * s + n],
            buf[10 * s:10 * s + n], buf[11 * s:11 * s + n], buf[12 * s:12 * s + n],
            buf[13 * s:13 * s + n], buf[14 * s:14 * s + n])


@njit(inline="always", **OPT)
def _load(fs, lo, i):
    """``fs[q][lo[q] + i]`` for every q (``lo`` a 15-tuple of offsets)."""
    return (fs[0][uint64(lo[0] + i)], fs[1][uint64(lo[1] + i)], fs[2][uint64(lo[2] + i)],
            fs[3][uint64(lo[3] + i)], fs[4][uint64(lo[4] + i)], fs[5][uint64(lo[5] + i)],
            fs[6][uint64(lo[6] + i)], fs[7][uint64(lo[7] + i)], fs[8][uint64(lo[8] + i)],
            fs[9][uint64(lo[9] + i)], fs[10][uint64(lo[10] + i)], fs[11][uint64(lo[11] + i)],
            fs[12][uint64(lo[12] + i)], fs[13][uint64(lo[13] + i)], fs[14][uint64(lo[14] + i)])


@njit(inline="always", **OPT)
def _store(fs, lo, i, v):
    """``fs[q][lo[q] + i] = v[q]`` for every q."""
    fs[0][uint64(lo[0] + i)] = v[0]
    fs[1][uint64(lo[1] + i)] = v[1]
    fs[2][uint64(lo[2] + i)] = v[2]
    fs[3][uint64(lo[3] + i)] = v[3]
    fs[4][uint64(lo[4] + i)] = v[4]
    fs[5][uint64(lo[5] + i)] = v[5]
    fs[6][uint64(lo[6] + i)] = v[6]
    fs[7][uint64(lo[7] + i)] = v[7]
    fs[8][uint64(lo[8] + i)] = v[8]
    fs[9][uint64(lo[9] + i)] = v[9]
    fs[10][uint64(lo[10] + i)] = v[10]
    fs[11][uint64(lo[11] + i)] = v[11]
    fs[12][uint64(lo[12] + i)] = v[12]
    fs[13][uint64(lo[13] + i)] = v[13]
    fs[14][uint64(lo[14] + i)] = v[14]


@njit(inline="always", **OPT)
def _opposite(v):
    """The first 15 entries of ``v`` with each direction swapped for its opposite (``OPP``)."""
    return (v[0], v[2], v[1], v[4], v[3], v[6], v[5], v[14], v[13], v[12], v[11], v[10], v[9],
            v[8], v[7])


@njit(inline="always", **OPT)
def _moments_out(ob, i, r):
    """Column ``i`` of the rows of ``ob`` that :func:`lbm.kernels.rows.force_block` reads
    (density and velocity) from a cell function's result ``r``."""
    ob[uint64(R_RHO * S + i)] = r[15]
    ob[uint64(R_UX * S + i)] = r[16]
    ob[uint64(R_UY * S + i)] = r[17]
    ob[uint64(R_UZ * S + i)] = r[18]
    return r


@njit(inline="always", **OPT)
def _bgk(v, om, omm):
    """BGK/TRT collision (Eq. 13) of one cell from its 15 incoming populations ``v``."""
    return _bgk15(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10], v[11],
                  v[12], v[13], v[14], om, omm)


@njit(inline="always", **OPT)
def _psm(v, om, omm, ob, i):
    """Two-solid PSM collision (Eqs. 20-22) of one cell, solid data from column ``i`` of
    ``ob`` (:func:`lbm.kernels.rows.solid_block`)."""
    return _moments_out(ob, i, _psm15(
        v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10], v[11], v[12], v[13],
        v[14], om, omm, ob[uint64(R_BT * S + i)], ob[uint64(R_B1 * S + i)],
        ob[uint64(R_B2 * S + i)], ob[uint64(R_V1 * S + i)], ob[uint64((R_V1 + 1) * S + i)],
        ob[uint64((R_V1 + 2) * S + i)], ob[uint64(R_V2 * S + i)],
        ob[uint64((R_V2 + 1) * S + i)], ob[uint64((R_V2 + 2) * S + i)]))


@njit(inline="always", **OPT)
def _offsets(z, y, nz, ny, nx, odd):
    """15-tuple: index of cell ``(z, y, x)``'s slot in each direction array, minus ``x``, for
    ``0 < x < nx - 1``. Even step: the cell itself. Odd step: ``x + e_r`` in direction array
    ``r``, periodic in y and z (written out for the ordering of :mod:`lbm.lattice`, which
    :mod:`lbm.kernels.rows` asserts)."""
    c = (z * ny + y) * nx
    if not odd:
        return (c, c, c, c, c, c, c, c, c, c, c, c, c, c, c)
    zm, zp = (z - 1 if z > 0 else nz - 1), (z + 1 if z < nz - 1 else 0)
    ym, yp = (y - 1 if y > 0 else ny - 1), (y + 1 if y < ny - 1 else 0)
    pp, mp = (zp * ny + yp) * nx, (zm * ny + yp) * nx      # (e_z, e_y) = (+1, +1), (-1, +1)
    pm, mm = (zp * ny + ym) * nx, (zm * ny + ym) * nx      # (+1, -1), (-1, -1)
    return (c, c + 1, c - 1, (z * ny + yp) * nx, (z * ny + ym) * nx, (zp * ny + y) * nx,
            (zm * ny + y) * nx, pp + 1, mp + 1, pm + 1, mm + 1, pp - 1, mp - 1, pm - 1, mm - 1)


@njit(inline="always", **OPT)
def _wrapped(lo, x, nx):
    """The odd-step offsets of :func:`_offsets` for the end cell ``x = 0`` or ``nx - 1``, whose
    neighbour across the x face wraps: directions with ``e_x = -1`` (x = 0) or ``+1``."""
    if x == 0:
        return (lo[0], lo[1], lo[2] + nx, lo[3], lo[4], lo[5], lo[6], lo[7], lo[8], lo[9],
                lo[10], lo[11] + nx, lo[12] + nx, lo[13] + nx, lo[14] + nx)
    return (lo[0], lo[1] - nx, lo[2], lo[3], lo[4], lo[5], lo[6], lo[7] - nx, lo[8] - nx,
            lo[9] - nx, lo[10] - nx, lo[11], lo[12], lo[13], lo[14])


@njit(inline="always", **OPT)
def _shift(lo, d):
    """``lo[q] + d`` for every q."""
    return (lo[0] + d, lo[1] + d, lo[2] + d, lo[3] + d, lo[4] + d, lo[5] + d, lo[6] + d,
            lo[7] + d, lo[8] + d, lo[9] + d, lo[10] + d, lo[11] + d, lo[12] + d, lo[13] + d,
            lo[14] + d)


@njit(**NOALIAS)
def _plane(fs, z, nz, ny, nx, odd, tm, om, omm, psm, epsf, idsf, centres, vels, omegas,
           period, iperiod, window, acc, chunk, u2_limit, stats, ob, scratch):
    """The rows of plane ``z`` in ``window`` (see :func:`inplace_step`): per block of at most
    ``S`` cells of a row, the PSM solid data (:func:`lbm.kernels.rows.solid_block`) where it
    is covered, the cells (direction array r at ``offs[r] + i``; the module notes say what it
    holds in an odd and an even step; a PSM cell's moments go to ``ob``), the force sums into
    ``acc[chunk]`` and the number of unstable cells into ``stats[z]``. ``scratch`` is the
    block's int64 scratch (:func:`lbm.kernels.rows.block_scratch`: the slot-1 runs and the
    second-slot cells).

    The unstable cells are counted in the cell loops, in registers
    (:func:`lbm.kernels.rows.unstable`). With each cell's density and ``u.u`` stored to
    ``ob`` for a fold after the loop, fp32 BGK ran slower in 9 of 10 pairs of processes at
    208^3 on 2 threads (median 1.34x; fp64 alike either way;
    ``docs/lbm-performance.md``, 2026-12-22)."""
    vol = nz * ny * nx
    for y in range(window[2], window[3]):
        row = _offsets(z, y, nz, ny, nx, odd)
        for xb in range(window[0], window[1], S):
            n = min(S, window[1] - xb)
            e0 = (z * ny + y) * nx + xb
            solid = psm and block_has_solid(epsf, e0, vol, n)
            m1 = m = 0
            bad = typed(0.0, om)
            if solid:
                m1, m = solid_block(epsf, idsf, e0, vol, n, xb, y, z, tm, centres, vels,
                                    omegas, period, iperiod, ob, scratch)
            # odd steps: the end cells of the row, whose x neighbours wrap, are
            # segments of their own (through the same loops: one copy of each)
            lo = 1 if odd and xb == 0 else 0
            hi = n - 1 if odd and xb + n == nx else n
            for seg in range(3):
                if seg == 0:
                    i0, i1, offs = lo, hi, _shift(row, xb)
                else:
                    x = 0 if seg == 1 else nx - 1
                    i0 = x - xb
                    i1 = i0 + 1 if (xb <= x < xb + n and not lo <= i0 < hi) else i0
                    offs = _shift(_wrapped(row, x, nx), xb)
                if odd and solid:
                    for i in range(i0, i1):
                        r = _psm(_opposite(_load(fs, offs, i)), om, omm, ob, i)
                        _store(fs, offs, i, r)
                        bad += unstable(r[15], r[19], u2_limit)
                elif odd:
                    for i in range(i0, i1):
                        r = _bgk(_opposite(_load(fs, offs, i)), om, omm)
                        _store(fs, offs, i, r)
                        bad += unstable(r[15], r[19], u2_limit)
                elif solid:
                    for i in range(i0, i1):
                        r = _psm(_load(fs, offs, i), om, omm, ob, i)
                        _store(fs, offs, i, _opposite(r))
                        bad += unstable(r[15], r[19], u2_limit)
                else:
                    for i in range(i0, i1):
                        r = _bgk(_load(fs, offs, i), om, omm)
                        _store(fs, offs, i, _opposite(r))
                        bad += unstable(r[15], r[19], u2_limit)
            if solid:
                force_block(ob, idsf, e0, vol, 0, n, xb, y, z, centres, period,
                            iperiod, acc, chunk, scratch, m1, m)
            stats[z] += np.float64(bad)


@njit(inline="always", **OPT)
def _rows(buf, stride, nz, ny, nx, odd, tau, omega_m, psm, eps, ids, centres, vels, omegas,
          period, window, acc, u2_limit, stats):
    """The body of :func:`inplace_step` and :func:`inplace_fluid_step`: the z planes in
    ``acc.shape[0]`` parallel chunks, each with its own row buffer and scratch."""
    vol = nz * ny * nx
    fs = directions(buf, stride, vol)
    omega = 1.0 / tau
    om = typed(omega, buf)
    omm = typed(omega_m, buf)
    lim = typed(u2_limit, buf)
    tm = tau - 0.5
    iperiod = inverse_period(period)
    epsf = eps.reshape(-1)
    idsf = ids.reshape(-1)
    acc[:] = 0.0
    nchunk = acc.shape[0]
    for c in prange(nchunk):
        ob = row_buffer(buf)
        scratch = block_scratch()
        for z in range(c * nz // nchunk, (c + 1) * nz // nchunk):
            stats[z] = 0.0
            _plane(fs, z, nz, ny, nx, odd, tm, om, omm, psm, epsf, idsf, centres, vels,
                   omegas, period, iperiod, window, acc, c, lim, stats, ob, scratch)


@njit(parallel=True, cache=True, **OPT)
def inplace_step(buf, stride, nz, ny, nx, odd, tau, omega_m, psm, eps, ids, centres, vels,
                 omegas, period, window, acc, u2_limit, stats):
    """One AA step (odd or even, see the module notes) of the cells in ``window``.

    Parameters
    ----------
    buf : (Q * stride,) float64 or float32
        The populations (shifted, ``f_i - w_i``), direction q at ``buf[q * stride:]``.
    stride : int
        :func:`direction_stride` of ``nz * ny * nx`` cells.
    odd : bool
        Which of the two steps.
    tau, omega_m : float
        Relaxation time and odd-moment rate (``1/tau`` for BGK).
    psm : bool
        Whether there are particles: row blocks with covered cells take the two-solid PSM
        collision and add Eqs. (23)-(24) to ``acc``; the others plain BGK.
    window : (4,) int64
        ``x0, x1, y0, y1``: only cells ``x0 <= x < x1``, ``y0 <= y < y1`` (all z) are
        updated, and give forces and unstable cells: the whole lattice when it is periodic, the
        interior of the fluid rectangle with platens (:mod:`lbm.inplace_walls` updates its
        perimeter and adds its unstable cells), the owned part of it on a block of
        :class:`lbm.parallel.ParallelFluid`.
    eps, ids, centres, vels, omegas, period, acc, u2_limit, stats
        As in :func:`lbm.kernels.psm.psm_step` (``acc`` is zeroed).
    """
    _rows(buf, stride, nz, ny, nx, odd, tau, omega_m, psm, eps, ids, centres, vels, omegas,
          period, window, acc, u2_limit, stats)


@njit(parallel=True, cache=True, **OPT)
def inplace_fluid_kernel(buf, stride, nz, ny, nx, odd, tau, omega_m, eps, ids, centres, vels,
                         omegas, period, window, acc, u2_limit, stats):
    """:func:`inplace_step` without particles (BGK in every cell; the arguments as there),
    compiled apart so that it can take another machine scheduler; called as
    :data:`inplace_fluid_step`."""
    _rows(buf, stride, nz, ny, nx, odd, tau, omega_m, False, eps, ids, centres, vels, omegas,
          period, window, acc, u2_limit, stats)


#: :func:`inplace_fluid_kernel`, compiled under the particle-free kernels' machine scheduler
#: (:data:`lbm.kernels.FLUID_SCHEDULER`, :func:`lbm.kernels.machine_scheduler`; the
#: scheduling changes no result)
inplace_fluid_step = first_call_scheduled(inplace_fluid_kernel)
