"""A saturated specimen: LIGGGHTS from the prepared specimen, the lattice around it.

The paper (Section 3): "After reaching equilibrium under the desired confining stress,
the LBM fluid was introduced into the calculation". Here the fluid is introduced at rest
in every lattice cell at the pressure ``[coupling] initial_pore_pressure`` (relative to
the lattice reference density; 0 by default), and every stress-controlled platen then
carries that pressure on top of the effective confining stress, so the skeleton's
effective stress is the consolidated one.

:class:`CoupledRun` advances both codes one LBM step at a time through
:class:`coupler.coupling.CoupledStepper`; stress-controlled platens feel the particles'
force plus the fluid's (:func:`coupler.fluid.fluid_normal_forces`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coupler.config import Config
from coupler.coupling import CoupledStepper, TimeStepPlan
from coupler.fluid import (check_parameters, fluid_normal_forces, fluid_units, make_solver,
                           platen_state)
from coupler.prepare import DemRun, load_specimen, open_dem_run
from lbm.lattice import CS2
from lbm.solver import FluidSolver
from lbm.units import UnitConverter


@dataclass
class CoupledRun:
    """An open coupled run: the DEM run, the lattice, and the stepper joining them."""

    config: Config
    dem: DemRun
    units: UnitConverter
    plan: TimeStepPlan
    solver: FluidSolver
    stepper: CoupledStepper
    initial_pore_pressure: float
    """Pressure the fluid was introduced at, Pa (relative to the reference density)."""

    @property
    def platens(self):
        return self.dem.platens

    def step(self) -> None:
        """One LBM step with its DEM substeps; the platens see particle + fluid force."""
        platens = self.dem.platens

        def fluid_on_platens():
            platens.set_external_forces(fluid_normal_forces(self.solver, platens))

        self.stepper.step(platen_state(platens), control=fluid_on_platens,
                          advance=platens.advance)

    def fluid_row(self) -> dict[str, float]:
        """Time-series columns of the fluid: mean pore pressure (Pa), fluid mass (lattice
        units), its change relative to the start, and the largest lattice Mach number."""
        mass = self.solver.fluid_mass_lu()
        return {"pore_pressure": self.solver.mean_pressure_si(), "fluid_mass_lu": mass,
                "fluid_mass_change_rel": mass / self._mass0 - 1.0,
                "lbm_step": float(self.solver.step_count)}

    def start_books(self) -> None:
        """Remember the fluid mass the run started with."""
        self._mass0 = self.solver.fluid_mass_lu()

    def close(self) -> None:
        self.dem.close()


def open_coupled_run(config: Config, log_path: Path, *, compressibility: float | None = None,
                     axial_strain: float = 0.0, max_solid_speed: float = 0.0) -> CoupledRun:
    """Open the prepared specimen of ``config`` with fluid (see the module docstring).

    ``compressibility`` (1/Pa) overrides ``[fluid]``; ``axial_strain`` sizes the lattice for
    the platen travel of a biaxial test; ``max_solid_speed`` (m/s) is checked against the
    Mach limit before anything runs.
    """
    units = fluid_units(config, compressibility)
    plan = TimeStepPlan.plan(units.dt, config.timestep)
    check_parameters(config, units, plan.dem_dt, max_solid_speed)
    packing, restart, _ = load_specimen(config)
    dem = open_dem_run(config, log_path, packing, restart=restart)
    dem.lmp.timestep = plan.dem_dt
    dem.lmp.enable_hydrodynamics()
    dem.lmp.setup()
    dem.platens.read()
    solver = make_solver(config, units, dem.platens, axial_strain)
    solver.mach_limit = config.coupling.mach_limit
    u0 = config.coupling.initial_pore_pressure
    rho0 = 1.0 + units.pressure_to_lu(u0) / CS2
    solver.set_equilibrium(np.full(solver.shape[::-1], rho0), np.zeros(3))
    solver.set_platens(platen_state(dem.platens))
    run = CoupledRun(config=config, dem=dem, units=units, plan=plan, solver=solver,
                     stepper=CoupledStepper(dem.lmp, solver, plan), initial_pore_pressure=u0)
    run.start_books()
    return run


def lbm_steps_for(duration: float, units: UnitConverter) -> int:
    """Whole LBM steps covering ``duration`` seconds."""
    return max(1, math.ceil(duration / units.dt))
