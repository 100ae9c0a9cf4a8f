"""Instability detection: NaN, negative density, Mach number too high."""

import math

import numpy as np

from lbm.errors import LatticeInstability
from lbm.fields import moments
from lbm.lattice import CS2


def speed_limit_u2(mach_limit):
    """The largest ``u.u`` (lattice units) the instability check allows, ``(Ma_max c_s)^2``,
    for a Mach limit ``Ma_max``: what the kernels compare each cell against. ValueError
    unless ``0 < Ma_max <= 1`` (NaN would fail every cell; a negative one, squared, would
    pass for its opposite; above 1 the flow is past the lattice's speed of sound)."""
    mach = float(mach_limit)
    if not 0.0 < mach <= 1.0:
        raise ValueError(f"mach_limit = {mach_limit!r}: must lie in (0, 1] (the largest "
                         "|u| / c_s the instability check lets through; 0.1-0.3 is usual)")
    return mach**2 * CS2


def check_stats(stats, step, mach_limit, populations, cells, origin=(0, 0, 0), total=None):
    """Raise :class:`LatticeInstability` if the kernels found unstable cells in a step.

    Parameters
    ----------
    stats : (nz,) float64
        From the kernels (:func:`lbm.kernels.rows.unstable`), over the fluid cells only
        (the fluid rectangle, platen perimeter included; never the cells inside the platens
        or the ghost layers of a block): per z plane, the number of cells whose
        pre-collision moments have a density that is not positive, a speed above
        ``mach_limit`` (:func:`speed_limit_u2`), or a NaN.
    step : int
        Step number for the message.
    mach_limit : float
        Largest allowed ``|u| / c_s``.
    populations : callable
        Returns the (Q, nz, ny, nx) populations; called only when a check fails, to name the
        cause and the offending cell.
    cells : tuple of slices
        ``(slice_z, slice_y, slice_x)`` of the cells ``stats`` covers in ``populations()``
        (e.g. :meth:`lbm.solver.FluidSolver.fluid_cells`); the offending cell is looked for
        among them only.
    origin : (3,) int
        Index ``(z, y, x)`` of ``populations()[:, 0, 0, 0]`` in the reported cell's
        coordinates (a block's offset in the global lattice).
    total : float, optional
        The number of unstable cells the message gives; default ``stats.sum()`` (on an MPI
        rank, the count over all ranks).

    The cause is read from the populations after the step: NaN first, then a density that
    is not positive (the collision keeps each cell's density), else the speed. A cell over
    the speed limit before its collision may be under it after; the message then names the
    fastest cell after the step.
    """
    unstable = float(stats.sum()) if total is None else float(total)
    if unstable == 0.0:
        return
    f = populations()
    rho, u = moments(np.ascontiguousarray(f[(slice(None),) + tuple(cells)]), np.zeros(3))
    speed2 = (u**2).sum(axis=-1)
    nan = ~np.isfinite(rho) | ~np.isfinite(speed2)
    counted = f"{unstable:.0f} cell{'' if unstable == 1.0 else 's'}"
    if nan.any():
        bad = nan
        cause = f"NaN/inf in the populations ({counted} failed the check)"
        fix = "reduce the time step (lower tau or beta) or the velocities, or refine dx"
    elif rho.min() <= 0.0:
        bad = rho <= 0.0
        cause = f"non-positive density (min {rho.min():.3g}; {counted})"
        fix = "reduce the pressure loading rate or the velocities, or increase tau"
    else:
        bad = speed2 >= speed2.max()
        cause = (f"Mach number above the limit {mach_limit:g} in {counted} (the fastest "
                 f"after the step: {math.sqrt(speed2.max() / CS2):.3g})")
        fix = ("reduce the particle/platen velocities or the time step (tau, beta), "
               "or raise mach_limit if you accept the compressibility error")
    start = (s.indices(n)[0] for s, n in zip(cells, f.shape[1:], strict=True))
    cell = tuple(int(c) + int(o) + int(s) for c, o, s in
                 zip(np.argwhere(bad)[0], origin, start, strict=True))
    raise LatticeInstability(f"step {step}: {cause} at cell (z, y, x)={cell}; {fix}")
