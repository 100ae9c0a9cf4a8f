"""Instability detection: NaN, negative density, Mach number too high."""

import math

import numpy as np

from lbm.errors import LatticeInstability
from lbm.fields import moments
from lbm.lattice import CS2


def check_stats(stats, step, mach_limit, populations, cells, origin=(0, 0, 0)):
    """Raise :class:`LatticeInstability` if the per-plane statistics of a step are bad.

    Parameters
    ----------
    stats : (nz, 3) float64
        From the kernels (:func:`lbm.kernels.rows.fold_stats`), over the fluid cells only
        (the fluid rectangle, platen perimeter included; never the cells inside the platens
        or the ghost layers of a block): per z plane min density, max ``u.u`` of the
        pre-collision moments, NaN-propagating sum. A plane without such cells holds
        ``(inf, 0, 0)``.
    step : int
        Step number for the message.
    mach_limit : float
        Largest allowed ``|u| / c_s``.
    populations : callable
        Returns the (Q, nz, ny, nx) populations; called only to locate the offending cell
        when a check fails.
    cells : tuple of slices
        ``(slice_z, slice_y, slice_x)`` of the cells ``stats`` covers in ``populations()``
        (e.g. :meth:`lbm.solver.FluidSolver.fluid_cells`); the offending cell is looked for
        among them only.
    origin : (3,) int
        Index ``(z, y, x)`` of ``populations()[:, 0, 0, 0]`` in the reported cell's
        coordinates (a block's offset in the global lattice).
    """
    rmin = stats[:, 0].min()
    u2max = stats[:, 1].max()
    finite = np.isfinite(stats[:, 2]).all()
    if finite and rmin > 0.0 and u2max <= (mach_limit**2) * CS2:
        return
    f = populations()
    rho, u = moments(np.ascontiguousarray(f[(slice(None),) + tuple(cells)]), np.zeros(3))
    speed2 = (u**2).sum(axis=-1)
    if not finite:
        bad = ~np.isfinite(rho) | ~np.isfinite(speed2)
        cause = "NaN/inf in the populations"
        fix = "reduce the time step (lower tau or beta) or the velocities, or refine dx"
    elif rmin <= 0.0:
        bad = rho <= 0.0
        cause = f"non-positive density (min {rmin:.3g})"
        fix = "reduce the pressure loading rate or the velocities, or increase tau"
    else:
        bad = speed2 >= speed2.max()
        cause = (f"Mach number {math.sqrt(u2max / CS2):.3g} above the limit {mach_limit:g}")
        fix = ("reduce the particle/platen velocities or the time step (tau, beta), "
               "or raise mach_limit if you accept the compressibility error")
    cell = None
    if bad.any():
        start = (s.indices(n)[0] for s, n in zip(cells, f.shape[1:], strict=True))
        cell = tuple(int(c) + int(o) + int(s) for c, o, s in
                     zip(np.argwhere(bad)[0], origin, start, strict=True))
    raise LatticeInstability(f"step {step}: {cause} at cell (z, y, x)={cell}; {fix}")
