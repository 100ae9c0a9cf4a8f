"""Where the lattice fluid inside the particles gains pressure (docs/status.md).

The partially saturated cells keep compressible fluid inside every particle. Two probes on
a periodic 64 x 32 x 16 lattice at the coupled runs' resolution (dx 0.123 um) and the
paper's lowest compressibility (9.65e-7 1/Pa):

* ``translate``: one sphere (radius 4 cells) moving through the box at constant speed;
* ``contact``: two spheres, touching at the start, pressed into each other at that speed
  each for half the run, then drawn apart again (the overlap of a loading contact, then
  of an unloading one).

Printed every 500 LBM steps: the pore pressure (cells weighted by their fluid fraction)
and the pressure of the fluid inside the particles (weighted by their covering fraction),
``FluidSolver.mean_pressure_si``. Usage: ``python examples/fluid_in_contacts.py [SPEED]``,
the speed in lattice units per step (default 4e-5: the spheres overlap by 0.16 cells, 2% of
their diameter, after half the run; a contact at 50 Pa overlaps about 1%).
"""

import sys

import numpy as np

from lbm.solver import FluidSolver
from lbm.units import UnitConverter

UNITS = UnitConverter.from_compressibility(dx=0.123e-6, nu=1.12e-6, rho=1000.0, beta=9.65e-7)
SHAPE = (64, 32, 16)
RADIUS_CELLS = 4.0
STEPS = 4000


def spheres(case: str, step: int, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres (cells) and velocities (lattice units) of the probe's spheres at ``step``."""
    y, z = 16.3, 8.2
    if case == "translate":
        return np.array([[16.0 + speed * step, y, z]]), np.array([[speed, 0.0, 0.0]])
    half = STEPS // 2
    pressed = speed * min(step, STEPS - step)        # how far each has moved in
    sign = 1.0 if step < half else -1.0
    gap = 2.0 * RADIUS_CELLS - 2.0 * pressed
    centres = np.array([[32.0 - gap / 2, y, z], [32.0 + gap / 2, y, z]])
    return centres, np.array([[sign * speed, 0.0, 0.0], [-sign * speed, 0.0, 0.0]])


def probe(case: str, speed: float) -> list[tuple[int, float, float]]:
    solver = FluidSolver(SHAPE, UNITS, walls=False)
    solver.set_equilibrium(1.0, np.zeros(3))
    readings = []
    for step in range(STEPS + 1):
        centres, velocities = spheres(case, step, speed)
        n = len(centres)
        solver.set_particles(centres * UNITS.dx, UNITS.velocity_to_si(velocities),
                             np.zeros((n, 3)), np.full(n, RADIUS_CELLS * UNITS.dx))
        if step % 500 == 0:
            readings.append((step, solver.mean_pressure_si(),
                             solver.mean_pressure_si(inside_particles=True)))
        solver.step(1)
    return readings


if __name__ == "__main__":
    speed = float(sys.argv[1]) if len(sys.argv) > 1 else 4e-5
    for case in ("translate", "contact"):
        print(case)
        for step, pore, inside in probe(case, speed):
            print(f"  step {step:5d}  pore {pore:9.3f} Pa  inside the particles {inside:9.3f} Pa")
