"""The lattice of a coupled run: units, box, platens, and the checks made before it starts.

Everything that crosses between LIGGGHTS (SI) and the lattice goes through the run's one
:class:`lbm.units.UnitConverter`; this module builds it from ``[fluid]`` (Eqs. 14, 19),
sizes the lattice box around the specimen, hands the platens to the solver, and reads
the fluid's force on each platen back as the compressive normal force the platen
controller adds to the particles' force.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from coupler.config import Config, ConfigError
from coupler.coupling import CoupledInstability
from coupler.platens import NAMES, Platens
from lbm.lattice import CS2
from lbm.solver import FluidSolver, PlatenState
from lbm.units import UnitConverter

TAU_RANGE = (0.5 + 1e-3, 5.0)
"""BGK relaxation times accepted: above 0.5 (positive viscosity, Eq. 14); beyond ~5 the
halfway bounce-back wall slips noticeably (its error grows like (tau - 1/2)^2)."""
TAU_WARN = (0.55, 3.0)
"""Outside this range the run is allowed, with a warning (stability / wall accuracy)."""
MIN_CELLS_PER_DIAMETER = 6.0
"""The paper's resolution rule (Section 3): at least 6 lattice cells per particle diameter
(fewer per smallest diameter is warned about)."""
BEHIND_PLATEN_CELLS = 3
"""Lattice cells kept behind every platen at its farthest position."""


def fluid_units(config: Config, compressibility: float | None = None) -> UnitConverter:
    """The unit converter of ``[fluid]``, or of ``compressibility`` (1/Pa) if given (Eq. 19)."""
    fl = config.fluid
    nu = fl.viscosity / fl.density
    beta = compressibility if compressibility is not None else fl.compressibility
    try:
        if beta is not None:
            units = UnitConverter.from_compressibility(fl.dx, nu, fl.density, beta)
        else:
            units = UnitConverter.from_tau(fl.dx, nu, fl.density, fl.tau)
    except ValueError as err:
        key = "compressibility" if beta is not None else "tau"
        raise ConfigError(f"[fluid] {key}: {err}") from err
    return units


def slab_cells(config: Config) -> int:
    """Lattice cells across the periodic slab: its thickness must be a whole number of dx."""
    cells = config.specimen.thickness / config.fluid.dx
    n = round(cells)
    if n < 1 or abs(cells - n) > 1e-6 * cells:
        raise ConfigError(
            f"[specimen] thickness_factor = {config.specimen.thickness_factor}: the slab "
            f"thickness {config.specimen.thickness:.6e} m is {cells:.4f} cells of [fluid] dx = "
            f"{config.fluid.dx:.6e} m, not a whole number; choose thickness_factor = "
            f"{math.ceil(cells) * config.fluid.dx / config.specimen.max_diameter:.6f}"
        )
    return n


def lattice_box(
    config: Config, walls, axial_strain: float
) -> tuple[tuple[int, int, int], tuple[float, float, float]]:
    """Lattice ``shape`` (nx, ny, nz) and SI ``origin`` of its lower corner.

    The box holds the platens at ``walls`` (x_left, x_right, y_bottom, y_top) and where the
    side platens go when the specimen is shortened by ``axial_strain`` at constant area
    (width x 1/(1 - strain)), with ``BEHIND_PLATEN_CELLS`` cells to spare behind each.
    The slab's lower z face is at z = 0 (the specimen's periodic box starts there).

    The side platens' travel is rounded up to whole cells, so that the lattice nodes sit
    at the same place in the specimen whatever ``axial_strain`` (the run's final strain)
    is: with the travel as it came, the demo's grid moved by a fraction of a cell between
    a run to 0.2% and one to 1%, and p' at 0.2% strain differed by 4.7%. The nodes are
    then shifted by ``[fluid] grid_offset`` cells.
    """
    dx = config.fluid.dx
    x0, x1, y0, y1 = walls
    width = x1 - x0
    spread = math.ceil(0.5 * width * (1.0 / (1.0 - axial_strain) - 1.0) / dx) * dx
    pad = BEHIND_PLATEN_CELLS * dx
    shift_x, shift_y = (s * dx for s in config.fluid.grid_offset)
    lo_x, hi_x = x0 - spread - pad - shift_x, x1 + spread + pad
    lo_y, hi_y = y0 - pad - shift_y, y1 + pad
    nx = math.ceil((hi_x - lo_x) / dx)
    ny = math.ceil((hi_y - lo_y) / dx)
    return (nx, ny, slab_cells(config)), (lo_x, lo_y, 0.0)


def platen_state(platens: Platens) -> PlatenState:
    """Positions (m) and signed velocities (m/s, along +x / +y) of the four platens, in the
    solver's order x-min, x-max, y-min, y-max (= ``NAMES``)."""
    p = platens.platens
    return PlatenState(
        position=np.array([p[n].position for n in NAMES]),
        velocity=np.array([p[n].inward * p[n].speed for n in NAMES]),
    )


def fluid_normal_forces(solver: FluidSolver, platens: Platens,
                        measure: str) -> dict[str, float]:
    """Compressive normal force (N) of the fluid on each platen, relative to the reference
    pressure, by ``[coupling] platen_fluid_stress``:

    - ``pore_pressure``: N = p_w l L_z, the pore pressure next to the platen
      (:meth:`lbm.solver.FluidSolver.platen_pore_pressures_si`) on the platen's contact
      length times the slab thickness, the area its particle stress is measured on;
    - ``momentum_exchange``: N = -(F . n_in) of the bounce-back force, as for the particles'
      force (:mod:`coupler.platens`).
    """
    if measure == "pore_pressure":
        pressure = solver.platen_pore_pressures_si()
        if not np.isfinite(pressure).all():
            raise CoupledInstability(
                f"LBM step {solver.step_count}: a platen has no pore fluid next to it "
                f"(pore pressures {pressure} Pa): particles cover its whole length; use "
                "[coupling] platen_fluid_stress = \"momentum_exchange\" or a wider specimen")
        return {n: float(pressure[k]) * platens.contact_length(n) * platens.thickness
                for k, n in enumerate(NAMES)}
    forces = solver.platen_forces_si()
    return {
        n: -float(forces[k, platens.platens[n].axis]) * platens.platens[n].inward
        for k, n in enumerate(NAMES)
    }


def make_solver(config: Config, units: UnitConverter, shape, origin, comm=None):
    """The run's lattice on the box of :func:`lattice_box`: :class:`lbm.solver.FluidSolver`,
    or with ``comm`` (mpi4py, several ranks) :class:`lbm.parallel.ParallelFluid` cut into
    y blocks, one per rank (the processor grid LIGGGHTS is given, ``1 x ranks x 1``); both
    with the population storage of ``[fluid] scheme`` and ``precision``."""
    if comm is None:
        solver = FluidSolver(shape=shape, units=units, origin=origin,
                             precision=config.fluid.precision,
                             walls=True, scheme=config.fluid.scheme,
                             remap_distance_lu=config.coupling.remap_distance)
    else:
        from lbm.parallel import ParallelFluid

        solver = ParallelFluid(shape, units, comm=comm, dims=(1, comm.Get_size()),
                               origin=origin, precision=config.fluid.precision, walls=True,
                               scheme=config.fluid.scheme,
                               remap_distance_lu=config.coupling.remap_distance)
    solver.mach_limit = config.coupling.mach_limit
    return solver


#: ``[coupling] remap_distance`` (cells) above which :func:`check_parameters` warns: the
#: largest distance whose effect on a coupled run was measured
REMAP_WARN = 1e-2


def check_parameters(
    config: Config, units: UnitConverter, dem_dt: float, max_solid_speed: float
) -> list[str]:
    """Checks before anything runs; errors raise :class:`ConfigError` naming the key,
    warnings are returned (and printed to stderr).

    ``max_solid_speed`` (m/s) is the largest platen or particle speed expected.
    """
    notes = []
    tau = units.tau
    key = "compressibility" if config.fluid.compressibility is not None else "tau"
    if not TAU_RANGE[0] <= tau <= TAU_RANGE[1]:
        raise ConfigError(
            f"[fluid] {key}: gives tau = {tau:.4f}, outside the stable range "
            f"{TAU_RANGE}; change [fluid] {key} or dx"
        )
    if not TAU_WARN[0] <= tau <= TAU_WARN[1]:
        notes.append(
            f"[fluid] {key}: tau = {tau:.4f} is outside {TAU_WARN}; expect "
            "instability (low tau) or wall slip (high tau)"
        )
    mach = units.velocity_to_lu(max_solid_speed) / math.sqrt(CS2)
    if mach > config.coupling.mach_limit:
        raise ConfigError(
            f"[coupling] mach_limit = {config.coupling.mach_limit}: the fastest solid "
            f"({max_solid_speed:.3e} m/s) moves at lattice Mach {mach:.3f}; lower "
            "[biaxial] platen_velocity / inertial_number or increase [fluid] tau"
        )
    cells = config.specimen.min_diameter / config.fluid.dx
    if cells < MIN_CELLS_PER_DIAMETER:
        # A warning, not an error: Table 1 itself (0.71 um, dx = 0.123 um) has 5.77.
        notes.append(
            f"[fluid] dx = {config.fluid.dx:.4e}: {cells:.2f} cells per smallest diameter, "
            f"fewer than {MIN_CELLS_PER_DIAMETER:g}; drag is under-resolved and falls with "
            f"tau (this run: {tau:.3f}): at 6 cells per diameter, solid fraction 0.125, "
            "it was 6.5% low at tau 0.6, 29% at tau 1, 49% at tau 1.5 (docs/lbm.md); dx <= "
            f"{config.specimen.min_diameter / MIN_CELLS_PER_DIAMETER:.4e} m gives 6"
        )
    remap = config.coupling.remap_distance
    if remap > REMAP_WARN:
        notes.append(
            f"[coupling] remap_distance = {remap:g}: the spheres the fluid sees may lag "
            f"{remap:g} cells behind the particles; on the undrained demo 1e-2 changed the "
            f"pore pressure by 1.3% of sigma_c and 1e-3 by 0.13% (docs/lbm.md, Re-mapping); "
            f"{REMAP_WARN:g} or less is what was measured"
        )
    if dem_dt > config.timestep * (1 + 1e-12):
        raise ConfigError(
            f"[dem] timestep: the DEM step {dem_dt:.4e} s exceeds the safe "
            f"step {config.timestep:.4e} s (Eqs. 25-26)"
        )
    slab_cells(config)
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)
    return notes


def servo_stiffness_factor(config: Config, units: UnitConverter, platens: Platens) -> float:
    """Stiffness a stress-controlled platen feels with the pore fluid, relative to the
    skeleton's alone (the servo of :mod:`coupler.platens` is tuned for the latter).

    Skeleton: one row of contacts, ``K^n L / d_mean``. Undrained pore fluid (every lattice
    cell compresses, see :mod:`coupler.skempton`): moving a platen by ``dx`` changes the
    volume by ``L L_z dx`` of ``W L L_z``, i.e. ``dp = dx / (W beta)`` on the platen's
    ``L L_z``: ``k_fluid = L L_z / (W beta)``. Returns ``1 + k_fluid / k_skeleton`` with
    the smaller span of the specimen as created (``width0``, ``height0``) as ``W`` (the
    stiffer direction): one constant for the whole run, which a restart computes again
    from the checkpointed spans to the same value.

    The servo itself is tuned for the whole specimen, ``K^n L / W`` (:mod:`coupler.platens`),
    against which this factor would be ``1 + k_fluid W / (K^n L)``, ``W / d`` times more in
    its second term (4.2x slower a loop on the demo at beta 2.4e-5). Measured on the demo
    specimen (beta 2.4e-5, 2026-12-22), largest interval mean of the side pair's departure
    from sigma_c: at I = 1e-2 to 1% strain 0.35 with this factor against 0.74 with that one;
    at I = 1e-3 to 0.3%, 0.030 against 0.110 (p' and q within 1%). So the row of contacts
    stays: the faster loop holds the confining stress better.
    """
    s = config.specimen
    d_mean = 0.5 * (s.min_diameter + s.max_diameter)
    span = min(platens.width0, platens.height0)
    k_ratio = platens.thickness * d_mean / (span * units.beta * config.material.normal_stiffness)
    return 1.0 + k_ratio
