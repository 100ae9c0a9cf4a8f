"""Plane channel flows between y platens: Poiseuille (body force) and Couette (sliding wall).

Walls are the solver's y platens at the halfway positions (lattice faces), so the
channel width is exactly ``H`` cells; x and z are periodic (3 cells each).
"""

import numpy as np

from lbm.solver import FluidSolver, PlatenState
from lbm.units import UnitConverter
from lbm.validation.result import ValidationResult, reduced_from_env

DX, NU, RHO = 0.123e-6, 1.12e-6, 1000.0


def _channel(height, tau, sliding_u_si=0.0):
    units = UnitConverter.from_tau(dx=DX, nu=NU, rho=RHO, tau=tau)
    solver = FluidSolver((3, height + 2, 3), units, walls="y")
    sliding = np.zeros((4, 3))
    sliding[3, 0] = sliding_u_si
    solver.set_platens(PlatenState(position=np.array([0.0, 3 * DX, DX, (height + 1) * DX]),
                                   velocity=np.zeros(4), sliding=sliding))
    y = (np.arange(1, height + 1) + 0.5) * DX - DX     # distance from the lower wall, m
    return units, solver, y


def poiseuille_error(height, tau, umax_lu=0.01, efolds=9.0):
    """L2 relative error of the steady body-force-driven profile, channel of ``height`` cells."""
    units = UnitConverter.from_tau(dx=DX, nu=NU, rho=RHO, tau=tau)
    h = height * DX
    umax = units.velocity_to_si(umax_lu)
    accel = 8.0 * NU * umax / h**2                     # u(y) = accel y (h - y) / (2 nu)
    units, solver, y = _channel(height, tau)
    solver.set_body_force(np.array([RHO * accel, 0.0, 0.0]))
    exact = accel * y * (h - y) / (2.0 * NU)
    profile = np.zeros((3, height + 2, 3, 3))
    profile[:, 1:-1, :, 0] = exact[None, :, None]
    solver.set_equilibrium(1.0, profile)
    # slowest mode decays as exp(-nu pi^2 t / h^2)
    steps = int(efolds * height**2 / (np.pi**2 * units.nu_lu))
    solver.step(steps)
    u = solver.velocity_si()[1, 1:-1, 1, 0]
    return float(np.sqrt(((u - exact) ** 2).sum() / (exact**2).sum())), steps


def run_poiseuille(reduced=False, tau=0.8, heights=(8, 16, 32)):
    """Plane Poiseuille flow: L2 error at 32 cells < 1%, order in [1.8, 2.2].

    ``tau = 0.8`` avoids the BGK/bounce-back "magic" value ``1/2 + sqrt(3/16)`` where the
    wall error vanishes. The order is the least-squares slope of log(error) vs log(H).
    """
    reduced = reduced_from_env(reduced)
    errors = []
    steps = []
    for h in heights:
        e, s = poiseuille_error(h, tau, efolds=6.0 if reduced else 9.0)
        errors.append(e)
        steps.append(s)
    order = -np.polyfit(np.log(heights), np.log(errors), 1)[0]
    e32 = errors[list(heights).index(32)] if 32 in heights else errors[-1]
    passed = bool(e32 < 0.01 and 1.8 <= order <= 2.2)
    return ValidationResult(
        case="poiseuille", measured=float(order), reference=2.0,
        rel_error=abs(order - 2.0) / 2.0, tolerance=0.1, passed=passed,
        parameters={"tau": tau, "heights": list(heights), "reduced": reduced},
        details={"metric": "convergence order of the L2 error; also L2(H=32) < 1%",
                 "l2_errors": errors, "l2_error_32": e32, "steps": steps})


def run_couette(reduced=False, tau=1.0, height=None, u_wall_lu=0.01):
    """Plane Couette flow from rest: linear profile to 1e-6 of the wall speed.

    ``height`` defaults to 16 cells (8 when reduced).
    """
    reduced = reduced_from_env(reduced)
    height = height or (8 if reduced else 16)
    units = UnitConverter.from_tau(dx=DX, nu=NU, rho=RHO, tau=tau)
    uw = units.velocity_to_si(u_wall_lu)
    units, solver, y = _channel(height, tau, sliding_u_si=uw)
    steps = int(20.0 * height**2 / (np.pi**2 * units.nu_lu))   # exp(-20) ~ 2e-9
    solver.step(steps)
    u = solver.velocity_si()[1, 1:-1, 1, 0]
    exact = uw * y / (height * DX)
    err = float(np.abs(u - exact).max() / uw)
    return ValidationResult(
        case="couette", measured=err, reference=0.0, rel_error=err, tolerance=1e-6,
        passed=bool(err <= 1e-6),
        parameters={"tau": tau, "height": height, "u_wall_lu": u_wall_lu, "reduced": reduced},
        details={"metric": "max |u - u_exact| / u_wall", "steps": steps})
