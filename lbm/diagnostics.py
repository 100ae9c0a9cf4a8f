"""Instability detection: NaN, negative density, Mach number too high."""

import math

import numpy as np

from lbm.errors import LatticeInstability
from lbm.fields import moments
from lbm.lattice import CS2


def check_stats(stats, step, mach_limit, populations):
    """Raise :class:`LatticeInstability` if the per-plane statistics of a step are bad.

    Parameters
    ----------
    stats : (nz, 3) float64
        From the kernels: per z plane min density, max ``u.u``, NaN-propagating sum.
    step : int
        Step number for the message.
    mach_limit : float
        Largest allowed ``|u| / c_s``.
    populations : callable
        Returns the (Q, nz, ny, nx) populations; called only to locate the offending cell
        when a check fails.
    """
    rmin = stats[:, 0].min()
    u2max = stats[:, 1].max()
    finite = np.isfinite(stats).all()
    if finite and rmin > 0.0 and u2max <= (mach_limit**2) * CS2:
        return
    rho, u = moments(populations(), np.zeros(3))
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
    cell = tuple(int(c) for c in np.argwhere(bad)[0]) if bad.any() else None
    raise LatticeInstability(f"step {step}: {cause} at cell (z, y, x)={cell}; {fix}")
