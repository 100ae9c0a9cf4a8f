"""Momentum conservation of a free sphere in a closed box of fluid (PSM + platens).

The sphere (density ratio 2) starts moving obliquely in fluid at rest; its motion is
integrated here with the returned hydrodynamic force (explicit Euler, one DEM step per
LBM step, re-mapped every step). The platens are fixed, so the momentum they take is
the time integral of the fluid force on them. Conserved:
``P = m v + P_fluid + sum_t F_platens dt``. Reference: ``P(0) = m v0``.
"""

import numpy as np

from lbm.solver import FluidSolver
from lbm.units import UnitConverter
from lbm.validation.result import ValidationResult, reduced_from_env

DX, NU, RHO = 0.123e-6, 1.12e-6, 1000.0


def run_momentum(reduced=False, tau=0.8, steps=None, box_cells=None, radius_cells=3.5,
                 density_ratio=2.0, tolerance=1e-9):
    """Relative drift ``|P(t) - P(0)| / |P(0)|`` of the total momentum after ``steps``."""
    reduced = reduced_from_env(reduced)
    n = box_cells or (20 if reduced else 32)
    steps = steps or (150 if reduced else 600)
    units = UnitConverter.from_tau(dx=DX, nu=NU, rho=RHO, tau=tau)
    solver = FluidSolver((n, n, n // 2), units, walls=True)
    radius = radius_cells * DX
    mass = density_ratio * RHO * 4.0 / 3.0 * np.pi * radius**3
    inertia = 0.4 * mass * radius**2
    x = np.array([[0.45 * n, 0.5 * n, 0.25 * n]]) * DX
    v = units.velocity_to_si(np.array([[0.02, 0.01, 0.015]]))
    w = np.zeros((1, 3))
    p0 = mass * v[0].copy()
    wall_impulse = np.zeros(3)
    dt = units.dt
    for _ in range(steps):
        solver.set_particles(x, v, w, np.array([radius]))
        solver.step(1)
        force = solver.particle_forces_si()
        torque = solver.particle_torques_si()
        wall_impulse += solver.platen_forces_si().sum(axis=0) * dt
        v = v + force / mass * dt
        w = w + torque / inertia * dt
        x = x + v * dt
    fluid = units.mass_to_si(1.0) * units.velocity_to_si(solver.fluid_momentum_lu())
    total = mass * v[0] + fluid + wall_impulse
    drift = float(np.linalg.norm(total - p0) / np.linalg.norm(p0))
    return ValidationResult(
        case="momentum", measured=drift, reference=0.0, rel_error=drift, tolerance=tolerance,
        passed=bool(drift <= tolerance),
        parameters={"tau": tau, "steps": steps, "box_cells": n, "radius_cells": radius_cells,
                    "density_ratio": density_ratio, "reduced": reduced},
        details={"metric": "|P(t) - P(0)| / |P(0)|, P = particle + fluid + platen impulse",
                 "particle_momentum_fraction": float(np.linalg.norm(mass * v[0])
                                                     / np.linalg.norm(p0)),
                 "wall_impulse_fraction": float(np.linalg.norm(wall_impulse)
                                                / np.linalg.norm(p0))})
