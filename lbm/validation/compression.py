"""Undrained compression of a closed box of pure fluid by the four moving platens.

The platens (off-lattice positions) move in with a smooth velocity ``v sin^2(pi t/T)``
until the volume is 0.99 V0, then stop; the mean pressure is averaged over the last
acoustic periods. Checks: fluid mass inside conserved to 1e-6 (relative) and pressure
rise within 2% of ``(V0/V - 1)/beta`` (exact for the lattice equation of state
``p = c_s^2 rho`` with the mass conserved: ``rho/rho0 = V0/V``).

Two mass measures are checked: the solver's :meth:`fluid_mass_lu` (lattice mass minus
the strip books of :mod:`lbm.walls`, conserved by construction unless something leaks)
and, independently of the books, ``mean lattice density x physical volume``.
"""

import numpy as np

from lbm.solver import FluidSolver, PlatenState
from lbm.units import UnitConverter
from lbm.validation.result import ValidationResult, reduced_from_env

DX, NU, RHO = 0.123e-6, 1.12e-6, 1000.0


def run_compression(reduced=False, tau=1.0, volume_change=0.01, box_cells=None, nz=None,
                    move_steps=None, hold_steps=None, scheme="aa"):
    """Compress by ``volume_change`` of V0; see module docstring for the checks.
    ``scheme``: the solver's population storage (:class:`lbm.solver.FluidSolver`)."""
    reduced = reduced_from_env(reduced)
    n = box_cells or (24 if reduced else 48)
    nz = nz or (3 if reduced else 8)
    move_steps = move_steps or (20 * n)
    hold_steps = hold_steps or (20 * n)
    units = UnitConverter.from_tau(dx=DX, nu=NU, rho=RHO, tau=tau)
    solver = FluidSolver((n, n, nz), units, walls=True, scheme=scheme)
    lo, hi = 1.37 * DX, (n - 1.21) * DX                 # off-lattice initial positions
    pos0 = np.array([lo, hi, lo + 0.05 * DX, hi - 0.11 * DX])
    solver.set_platens(PlatenState(position=pos0, velocity=np.zeros(4)))
    lx, ly = pos0[1] - pos0[0], pos0[3] - pos0[2]
    # equal inward travel d of each platen: (lx - 2d)(ly - 2d) = (1 - dV) lx ly
    b = lx + ly
    d = (b - np.sqrt(b * b - 4.0 * volume_change * lx * ly)) / 4.0
    vmax = 2.0 * d / (move_steps * units.dt)          # mean of sin^2 is 1/2
    m0 = solver.fluid_mass_lu()
    # independent of the books: mean lattice density times the physical volume
    g0 = solver.density_lu()[solver.fluid_cells()].mean() * solver.pore_volume_si()
    sign = np.array([1.0, -1.0, 1.0, -1.0])
    for k in range(move_steps):
        v = vmax * np.sin(np.pi * (k + 0.5) / move_steps) ** 2 * sign
        solver.set_platens(PlatenState(position=solver.platen_positions_si(), velocity=v))
        solver.step(1)
    solver.set_platens(PlatenState(position=solver.platen_positions_si(), velocity=np.zeros(4)))
    solver.step(hold_steps // 2)
    pressures = []
    wall_p = []
    for _ in range(hold_steps // 2):
        solver.step(1)
        pressures.append(solver.mean_pressure_si())
        wall_p.append(solver.platen_forces_si()[0, 0])
    p = solver.platen_positions_si()
    v0 = lx * ly
    v1 = (p[1] - p[0]) * (p[3] - p[2])
    ref = (v0 / v1 - 1.0) / units.beta
    measured = float(np.mean(pressures))
    err = abs(measured - ref) / ref
    mass_err = abs(solver.fluid_mass_lu() - m0) / m0
    g1 = solver.density_lu()[solver.fluid_cells()].mean() * solver.pore_volume_si()
    mass_geo_err = abs(g1 - g0) / g0
    # force on the x-min platen over its area against the pore pressure
    area = (p[3] - p[2]) * nz * DX
    wall_pressure = float(np.mean(wall_p)) / area * -1.0
    passed = bool(err <= 0.02 and mass_err <= 1e-6 and mass_geo_err <= 1e-6)
    return ValidationResult(
        case="compression", measured=measured, reference=float(ref), rel_error=float(err),
        tolerance=0.02, passed=passed,
        parameters={"tau": tau, "volume_change": volume_change, "box_cells": n, "nz": nz,
                    "move_steps": move_steps, "hold_steps": hold_steps, "reduced": reduced},
        details={"metric": "mean pore pressure rise (Pa) vs (V0/V - 1)/beta; and mass",
                 "mass_rel_change": float(mass_err), "mass_tolerance": 1e-6,
                 "mass_rel_change_rho_mean_times_volume": float(mass_geo_err),
                 "volume_ratio": v1 / v0, "xmin_wall_pressure_pa": wall_pressure,
                 "pressure_std_pa": float(np.std(pressures))})
