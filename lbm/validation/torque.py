"""Torque on a sphere rotating in a periodic cube (PSM, Eq. 24).

Reference: ``T = 8 pi mu a^3 Omega / (1 - phi)``, ``phi = 4/3 pi a^3 / L^3``. The periodic
correction follows from the Fourier sum of a periodic rotlet lattice: the images induce a
uniform counter-rotation ``-T / (6 mu L^3)`` at the sphere (the missing k = 0 term of the
isotropic kernel ``(I - k k / k^2) / (4 mu k^2)`` curl'ed twice, averaged over directions:
``(2/3) T / (4 mu L^3)``), so ``T = 8 pi mu a^3 (Omega + T / (6 mu L^3))``, i.e. the
1/(1 - phi) factor; the next corrections are O(phi^(10/3)).
"""

import numpy as np

from lbm.solver import FluidSolver
from lbm.units import UnitConverter
from lbm.validation.result import ValidationResult, reduced_from_env

DX, NU, RHO = 0.123e-6, 1.12e-6, 1000.0


def run_torque(reduced=False, radius_cells=None, box_cells=None, tau=0.6, tolerance=0.05,
               max_steps=20000):
    """Steady torque on a rotating sphere against ``8 pi mu a^3 Omega / (1 - phi)``.

    Defaults: a = 6 cells in a 48^3 box (a = 4, 24^3 when reduced). The tolerance (5%)
    is that of the drag case: both measure the PSM's effective radius (torque ~ a^3).
    """
    reduced = reduced_from_env(reduced)
    a = radius_cells or (4.0 if reduced else 6.0)
    n = box_cells or (24 if reduced else 48)
    units = UnitConverter.from_tau(dx=DX, nu=NU, rho=RHO, tau=tau)
    solver = FluidSolver((n, n, n), units, walls=False)
    omega_lu = 0.01 / a                               # surface speed 0.01 dx/dt
    omega = np.array([[0.0, 0.0, units.angular_velocity_to_si(omega_lu)]])
    solver.set_particles(np.full((1, 3), 0.5 * n * DX), np.zeros((1, 3)), omega,
                         np.array([a * DX]))
    check, t_prev, steps = 100, 0.0, 0
    while steps < max_steps:
        solver.step(check)
        steps += check
        t_now = float(solver.particle_torques_si()[0, 2])
        if abs(t_now - t_prev) <= 1e-4 * abs(t_now):
            break
        t_prev = t_now
    phi = 4.0 / 3.0 * np.pi * a**3 / n**3
    mu = NU * RHO
    ref = -8.0 * np.pi * mu * (a * DX) ** 3 * omega[0, 2] / (1.0 - phi)
    err = abs(t_now - ref) / abs(ref)
    return ValidationResult(
        case="torque", measured=t_now, reference=float(ref), rel_error=float(err),
        tolerance=tolerance, passed=bool(err <= tolerance),
        parameters={"radius_cells": a, "box_cells": n, "tau": tau, "reduced": reduced},
        details={"steps": steps, "phi": phi, "periodic_factor": 1.0 / (1.0 - phi),
                 "metric": "torque (N m) about z; the fluid resists the rotation"})
