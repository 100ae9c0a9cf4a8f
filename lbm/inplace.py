"""One-grid population storage advanced in place by the AA pattern (:mod:`lbm.kernels.inplace`).

Used by :class:`lbm.solver.FluidSolver` and :class:`lbm.parallel.ParallelFluid` (on each
rank's block, ghost layers included) with ``scheme="aa"``. Everything outside the
kernel sees the populations as the two-grid solver keeps them (``(Q, nz, ny, nx)``, the
post-collision populations of each cell, not yet streamed): :meth:`InPlacePopulations.array`
rebuilds that array from the stored state, :meth:`InPlacePopulations.assign` stores one.
"""

import numpy as np

from lbm.inplace_walls import inplace_wall_step, perimeter_densities, perimeter_links
from lbm.kernels.inplace import direction_stride, inplace_fluid_step, inplace_step
from lbm.kernels.stores import full_on_line
from lbm.lattice import OPP, E, Q
from lbm.walls import perimeter_cells


class InPlacePopulations:
    """Shifted populations of a ``(nz, ny, nx)`` lattice (or block) in one padded buffer.

    ``streamed`` is False after an even step (and after :meth:`assign`): direction array
    ``OPP[q]`` holds ``C_q(x)`` at ``x``; True after an odd step: direction array ``q`` holds
    ``C_q(x)`` at ``x + e_q`` (notation of :mod:`lbm.kernels.inplace`).
    """

    def __init__(self, shape_zyx, dtype):
        self.shape = tuple(int(n) for n in shape_zyx)
        self.cells = int(np.prod(self.shape))
        self.stride = direction_stride(self.cells, np.dtype(dtype).itemsize)
        self.buf = full_on_line((Q * self.stride,), dtype, 0)
        self.streamed = False
        self._rho_perimeter = None   # densities of the platens' perimeter cells, per step

    @property
    def dtype(self):
        return self.buf.dtype

    def _direction(self, r):
        """Direction array ``r`` as a (nz, ny, nx) view."""
        return self.view()[r]

    def array(self):
        """The post-collision populations ``C`` as a new ``(Q, nz, ny, nx)`` array."""
        out = np.empty((Q,) + self.shape, self.dtype)
        for q in range(Q):
            if self.streamed:   # C_q(x) sits at x + e_q
                out[q] = np.roll(self._direction(q), shift=(-E[q, 2], -E[q, 1], -E[q, 0]),
                                 axis=(0, 1, 2))
            else:
                out[q] = self._direction(OPP[q])
        return out

    def assign(self, f, streamed=False):
        """Store the ``(Q, nz, ny, nx)`` post-collision populations ``f``, in the swapped
        layout, or in the streamed one (what :meth:`array` read it from) with ``streamed``."""
        f = np.asarray(f)
        if f.shape != (Q,) + self.shape:
            raise ValueError(f"populations of shape {f.shape}, expected {(Q,) + self.shape}")
        for q in range(Q):
            if streamed:
                self._direction(q)[...] = np.roll(f[q], shift=(E[q, 2], E[q, 1], E[q, 0]),
                                                  axis=(0, 1, 2))
            else:
                self._direction(OPP[q])[...] = f[q]
        self.streamed = bool(streamed)

    def add_to_directions(self, increments):
        """Add ``increments[q]`` to population ``q`` of every cell (a uniform body force)."""
        for q in range(Q):
            if increments[q] != 0.0:
                self._direction(q if self.streamed else OPP[q])[...] += increments[q]

    def step(self, tau, omega_m, eps, ids, centres, vels, omegas, period, acc, u2_limit, stats,
             platens=None, bulk=None, window=None):
        """One time step (:func:`lbm.kernels.inplace.inplace_step`); PSM where ``eps`` covers
        cells when there are particles (``centres`` not empty), else BGK.

        ``bulk`` and ``window`` (``x0, x1, y0, y1``, default everything): the cells the bulk
        kernel updates, and those that are updated at all (the owned cells of a block of
        :class:`lbm.parallel.ParallelFluid`). ``platens``: None, or ``(rect, xwall, vw,
        wacc)`` as in :func:`lbm.walls.wall_step`; then ``bulk`` is the interior of the fluid
        rectangle, and :func:`lbm.inplace_walls.inplace_wall_step` updates its perimeter.
        ``u2_limit``, ``stats`` (nz,) out: the instability check's limit and its count of
        unstable cells over the cells of ``bulk`` and the perimeter
        (:func:`lbm.kernels.bgk.bgk_step`).
        """
        nz, ny, nx = self.shape
        odd = not self.streamed
        whole = np.array([0, nx, 0, ny], dtype=np.int64)
        bulk = whole if bulk is None else np.asarray(bulk, dtype=np.int64)
        window = whole if window is None else np.asarray(window, dtype=np.int64)
        if platens is not None:
            rect, xwall, vw, wacc = platens
            if self._rho_perimeter is None:
                self._rho_perimeter = np.ones(self.shape)
            cells = perimeter_cells(rect, xwall, window)
            slots, walled = perimeter_links(cells, ny, nx, self.stride, rect, xwall)
            perimeter_densities(self.buf, nz, ny, nx, self.streamed, cells, slots,
                                self._rho_perimeter)
        args = (eps, ids, centres, vels, omegas, period, bulk, acc, u2_limit, stats)
        if len(centres) > 0:
            inplace_step(self.buf, self.stride, nz, ny, nx, odd, tau, omega_m, True, *args)
        else:
            inplace_fluid_step(self.buf, self.stride, nz, ny, nx, odd, tau, omega_m, *args)
        if platens is not None:
            inplace_wall_step(self.buf, nz, ny, nx, odd, self._rho_perimeter, cells, slots,
                              walled, rect, xwall, vw, tau, omega_m, eps, ids, centres, vels,
                              omegas, period, acc, wacc, u2_limit, stats)
        self.streamed = not self.streamed

    def view(self):
        """The buffer as a ``(Q, nz, ny, nx)`` view in its stored layout (for halo exchanges)."""
        item = self.buf.itemsize
        nz, ny, nx = self.shape
        return np.lib.stride_tricks.as_strided(
            self.buf, shape=(Q, nz, ny, nx),
            strides=(self.stride * item, ny * nx * item, nx * item, item))
