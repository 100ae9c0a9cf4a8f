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

import contextlib
import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coupler.checkpoint import read_checkpoint, restore_platens, write_checkpoint
from coupler.config import Config, ConfigError
from coupler.coupling import LAST_STEP_ARRAYS, CoupledStepper, TimeStepPlan
from coupler.fluid import (
    check_parameters,
    fluid_normal_forces,
    fluid_units,
    lattice_box,
    make_solver,
    platen_state,
    servo_stiffness_factor,
)
from coupler.platens import NAMES
from coupler.prepare import DemRun, load_specimen, open_dem_run
from lbm.lattice import CS2
from lbm.solver import FluidSolver
from lbm.units import UnitConverter


def world_comm():
    """``MPI.COMM_WORLD`` when started by mpirun on several ranks, else None (no MPI)."""
    ranks = int(os.environ.get("OMPI_COMM_WORLD_SIZE", os.environ.get("PMI_SIZE", "1")))
    if ranks <= 1:
        return None
    from mpi4py import MPI

    return MPI.COMM_WORLD


SERVO_INTEGRAL_CROSSINGS = 5.0
"""Integral time of the stress-controlled platens in coupled runs, in acoustic crossing
times of the specimen: without it the servo lags the axial platens by a stress error of
V_N / (servo gain), hundreds of Pa at I = 1e-2 with a stiff fluid (measured)."""


@dataclass
class CoupledRun:
    """An open coupled run: the DEM run, the lattice, and the stepper joining them."""

    config: Config
    dem: DemRun
    units: UnitConverter
    plan: TimeStepPlan
    solver: FluidSolver
    """Or :class:`lbm.parallel.ParallelFluid` on several MPI ranks."""
    stepper: CoupledStepper
    initial_pore_pressure: float
    """Pressure the fluid was introduced at, Pa (relative to the reference density)."""
    lattice_shape: tuple
    lattice_origin: tuple
    mass0: float = 0.0
    """Fluid mass inside the platens at the start of the run (lattice units)."""
    control_every: int = 1
    """LBM steps between two platen-control updates."""

    @property
    def platens(self):
        return self.dem.platens

    def step(self) -> None:
        """One LBM step with its DEM substeps; the platens see particle + fluid force.

        Platen speeds are re-chosen every ``control_every`` LBM steps (about ``[coupling]
        control_steps`` DEM steps) and held in between. They are chosen after the lattice
        step, from its fluid force, so the lattice runs the step after a re-choice at the
        speeds before it; its platen positions come from the DEM at every step, so the
        fluid's platens trail the DEM's by at most one LBM step of travel, which does not
        add up (V_N dt / dx = 4e-4 cells on the demo, a review of 2026-12-22).
        """
        platens = self.dem.platens
        control = self.solver.step_count % self.control_every == 0

        def fluid_on_platens():
            platens.set_external_forces(fluid_normal_forces(
                self.solver, platens, self.config.coupling.platen_fluid_stress))

        held = self.control_every * self.plan.lbm_dt
        self.stepper.step(platen_state(platens), control=fluid_on_platens,
                          advance=lambda n: platens.advance(n, control=control,
                                                            control_interval=held))

    def fluid_row(self) -> dict[str, float]:
        """Time-series columns of the fluid: mean pore pressure (Pa), the mean pressure of the
        lattice fluid inside the particles (Pa, ``pressure_in_particles``), fluid mass inside
        the platens (lattice units) and its change relative to the start of the run."""
        mass = self.solver.fluid_mass_lu()
        return {"pore_pressure": self.solver.mean_pressure_si(),
                "pressure_in_particles": self.solver.mean_pressure_si(inside_particles=True),
                "fluid_mass_lu": mass,
                "fluid_mass_change_rel": mass / self.mass0 - 1.0,
                "lbm_step": float(self.solver.step_count)}

    def checkpoint(self, directory: Path, progress: dict) -> None:
        """Write a checkpoint (:mod:`coupler.checkpoint`) with the loop's ``progress`` and the
        last step's particle positions and forces (the seepage stress of the next sample)."""
        progress = {**progress, "lattice_shape": list(self.lattice_shape),
                    "lattice_origin": list(self.lattice_origin), "fluid_mass0_lu": self.mass0}
        arrays = {name: getattr(self.stepper, name) for name in LAST_STEP_ARRAYS}
        write_checkpoint(directory, self.dem.lmp, self.solver, self.dem.platens, progress,
                         arrays)

    def close(self) -> None:
        self.dem.close()

    def __enter__(self) -> CoupledRun:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_coupled_run(config: Config, log_path: Path, *, compressibility: float | None = None,
                     axial_strain: float = 0.0, max_solid_speed: float = 0.0,
                     checkpoint: Path | None = None) -> tuple[CoupledRun, dict]:
    """Open the prepared specimen of ``config`` with fluid (see the module docstring).

    ``compressibility`` (1/Pa) overrides ``[fluid]``; ``axial_strain`` sizes the lattice for
    the platen travel of a biaxial test; ``max_solid_speed`` (m/s) is checked against the
    Mach limit before anything runs. With ``checkpoint`` (a directory of
    :mod:`coupler.checkpoint`) the run continues from it instead. Returns the run and the
    loop's progress counters of the checkpoint (empty for a new run).
    """
    units = fluid_units(config, compressibility)
    plan = TimeStepPlan.plan(units.dt, config.timestep)
    check_parameters(config, units, plan.dem_dt, max_solid_speed)
    packing, restart, _ = load_specimen(config)
    # the same tolerance as a whole number of cells (coupler.fluid.slab_cells): a dx given
    # to 8 digits made 17 cells 6e-9 thicker than the prepared slab, and was refused
    if not math.isclose(packing.thickness, config.specimen.thickness, rel_tol=1e-6):
        raise ConfigError(
            f"[specimen] thickness_factor: the prepared specimen's slab is "
            f"{packing.thickness:.9e} m thick, the configuration's {config.specimen.thickness:.9e}"
            " m (a whole number of [fluid] dx); re-run 'demlbm prepare' with this "
            "configuration")
    progress, lattice_state, platen_attrs = {}, None, None
    if checkpoint is not None:
        lattice_state, platen_attrs, progress, restart = read_checkpoint(checkpoint)
        walls = tuple(float(platen_attrs[f"{n}_position"]) for n in NAMES)
        packing = dataclasses.replace(packing, walls=walls)
        shape, origin = tuple(progress["lattice_shape"]), tuple(progress["lattice_origin"])
    else:
        shape, origin = lattice_box(config, packing.walls, axial_strain)
    comm = world_comm()
    dem = open_dem_run(config, log_path, packing, restart=restart, comm=comm,
                       processors=None if comm is None else (1, comm.Get_size(), 1))
    with contextlib.ExitStack() as on_failure:   # a failed set-up leaves no LIGGGHTS behind
        on_failure.callback(dem.close)
        dem.lmp.timestep = plan.dem_dt
        dem.lmp.enable_hydrodynamics()
        if lattice_state is None:
            # LIGGGHTS reports platen forces only after a step: one DEM step with the platens
            # at rest, so the first control sees the particles' real force (not zero). A
            # restart takes the forces from the checkpoint instead.
            dem.platens.advance(1, control=False)
        solver = make_solver(config, units, shape, origin, comm)
        u0 = config.coupling.initial_pore_pressure
        if lattice_state is None:
            rho0 = 1.0 + units.pressure_to_lu(u0) / CS2
            solver.set_equilibrium(np.full(solver.shape[::-1], rho0), np.zeros(3))
            solver.set_platens(platen_state(dem.platens))
        else:
            solver.load_state(lattice_state)
            restore_platens(dem.platens, platen_attrs)
        stepper = CoupledStepper(dem.lmp, solver, plan)
        if lattice_state is not None:
            for name in LAST_STEP_ARRAYS:   # older checkpoints: no velocities, radii
                setattr(stepper, name, progress["arrays"].get(name))
        run = CoupledRun(config=config, dem=dem, units=units, plan=plan, solver=solver,
                         stepper=stepper, initial_pore_pressure=u0, lattice_shape=shape,
                         lattice_origin=origin)
        run.mass0 = progress.get("fluid_mass0_lu", solver.fluid_mass_lu())
        run.control_every = max(1, round(config.coupling.control_steps / plan.substeps))
        # servo constants from the spans as created (restored on a restart): one value per run
        dem.platens.stiffness_factor = servo_stiffness_factor(config, units, dem.platens)
        dem.platens.integral_time = SERVO_INTEGRAL_CROSSINGS * max(
            dem.platens.width0, dem.platens.height0) / units.cs
        on_failure.pop_all()
    return run, progress
