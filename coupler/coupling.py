"""The coupled DEM-LBM step (paper Section 2.3).

One LBM step, as the paper orders it:

1. particle state out of LIGGGHTS (positions, velocities, angular velocities,
   radii; local atoms, current order);
2. solids mapped onto the lattice (partially saturated cells, Eqs. 20-22) and
   the platens placed where the DEM has them;
3. one fused collide-and-stream;
4. hydrodynamic force and torque per particle (Eqs. 23-24), converted to SI
   by the run's single :class:`lbm.units.UnitConverter`;
5. forces and torques into LIGGGHTS (``fix couple/lb/onetoone``), held
   constant over an integer number of DEM substeps, which LIGGGHTS then runs.

The specimen is a monolayer: particle centres lie in one x-y plane, so the
hydrodynamic force along z and the torque about x and y are set to zero
(the paper notes they are negligible; keeping them would let round-off push
particles out of the plane).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np


class CoupledInstability(RuntimeError):
    """The DEM side of a coupled run became unphysical; the message names step and fix."""


STEP_PARTS = ("state_out", "mapping", "lattice", "forces_in", "liggghts", "control")


@dataclass(frozen=True)
class TimeStepPlan:
    """LBM and DEM time steps with an integer number of DEM substeps (Section 2.3).

    The LBM step comes first (from nu, dx and tau or beta, Eq. 14/19); the DEM step is
    the largest ``dt_lbm / n`` (integer ``n >= 1``) not above ``dem_dt_max``, the safe
    fraction of the critical period T_min of Eqs. (25)-(26).
    """

    lbm_dt: float
    """s."""
    dem_dt: float
    """s; equals ``lbm_dt / substeps``."""
    substeps: int
    """DEM steps per LBM step."""
    dem_dt_max: float
    """The safe DEM step the plan respects, s."""

    @classmethod
    def plan(cls, lbm_dt: float, dem_dt_max: float) -> "TimeStepPlan":
        if not (lbm_dt > 0 and dem_dt_max > 0):
            raise ValueError(
                f"time steps must be positive, got lbm_dt={lbm_dt}, dem_dt_max={dem_dt_max}"
            )
        substeps = max(1, math.ceil(lbm_dt / dem_dt_max * (1.0 - 1e-12)))
        return cls(
            lbm_dt=lbm_dt, dem_dt=lbm_dt / substeps, substeps=substeps, dem_dt_max=dem_dt_max
        )


@dataclass
class StepTimer:
    """Wall-clock seconds per part of the coupled step (``STEP_PARTS``).

    ``total`` is kept by the experiment's loop around everything one LBM step costs
    (sampling and output included), so ``rest`` is the Python glue outside the parts.
    """

    seconds: dict = field(default_factory=lambda: {k: 0.0 for k in STEP_PARTS})
    steps: int = 0
    total: float = 0.0

    def split(self) -> dict:
        """Seconds per LBM step for each part, plus ``rest`` (Python glue) and ``total``."""
        n = max(self.steps, 1)
        out = {k: v / n for k, v in self.seconds.items()}
        out["total"] = self.total / n
        out["rest"] = max(out["total"] - sum(self.seconds.values()) / n, 0.0)
        return out

    def steps_per_second(self) -> float | None:
        """LBM steps per wall-clock second so far, or None before the first timed step."""
        return self.steps / self.total if self.steps and self.total > 0.0 else None


#: the :class:`CoupledStepper` arrays of the last step that a checkpoint keeps (what the
#: first sample after a restart reads: the seepage stress, the Reynolds number)
LAST_STEP_ARRAYS = ("last_positions", "last_forces", "last_velocities", "last_radii")


class CoupledStepper:
    """Advance LIGGGHTS and the lattice together, one LBM step at a time.

    Parameters
    ----------
    lmp : coupler.liggghts.Liggghts
        Instance with ``fix couple/lb/onetoone`` enabled (``enable_hydrodynamics``).
    solver : lbm.solver.FluidSolver
        The lattice; its box must contain the platens at all times.
    plan : TimeStepPlan
        LIGGGHTS' time step must already be ``plan.dem_dt``.
    """

    def __init__(self, lmp, solver, plan: TimeStepPlan):
        if not math.isclose(lmp.timestep, plan.dem_dt, rel_tol=1e-9):
            raise ValueError(
                f"LIGGGHTS time step {lmp.timestep:.6g} s differs from the plan's "
                f"DEM step {plan.dem_dt:.6g} s; set lmp.timestep = plan.dem_dt"
            )
        self.lmp = lmp
        self.solver = solver
        self.plan = plan
        self.timer = StepTimer()
        self.last_positions = None
        """(N, 3) particle positions (m) the last step mapped, None before the first step."""
        self.last_forces = None
        """(N, 3) hydrodynamic forces (N) of the last step, in the order of
        ``last_positions``."""
        self.last_velocities = self.last_radii = None
        """(N, 3) velocities (m/s) and (N,) radii (m) of the particles the last step mapped,
        in the order of ``last_positions`` (the Reynolds number of the next sample)."""

    def step(self, platen_state, control=None, advance=None) -> None:
        """One LBM step and its DEM substeps.

        ``platen_state`` (:class:`lbm.solver.PlatenState`, SI) is where the platens are
        and how fast they move during this step. ``control``, if given, is called after
        the fluid forces are known and before LIGGGHTS runs (it hands the fluid's platen
        forces to the platen controller); its time counts as ``control``. ``advance(n)``
        runs the n DEM substeps (default ``lmp.run``; a platen controller's ``advance``
        moves the platens as well).
        """
        t0 = time.perf_counter()
        lmp, solver, sec = self.lmp, self.solver, self.timer.seconds
        if lmp.ranks > 1:   # every rank maps all particles (by ID): see deliver below
            positions, velocities, omegas, radii = (lmp.by_id(n)
                                                    for n in ("x", "v", "omega", "radius"))
        else:
            positions = np.array(lmp.positions())
            velocities = np.array(lmp.velocities())
            omegas = np.array(lmp.angular_velocities())
            radii = np.array(lmp.radii())
        t1 = time.perf_counter()
        solver.set_platens(platen_state)
        solver.set_particles(positions, velocities, omegas, radii)
        t2 = time.perf_counter()
        solver.step(1)
        forces = solver.particle_forces_si()
        torques = solver.particle_torques_si()
        t3 = time.perf_counter()
        forces[:, 2] = 0.0  # monolayer: no out-of-plane force ...
        torques[:, :2] = 0.0  # ... and no in-plane torque
        self.last_positions, self.last_forces = positions, forces
        self.last_velocities, self.last_radii = velocities, radii
        if lmp.ranks > 1:   # the full (rank-summed) force of every particle, to its owner
            lmp.set_hydrodynamics_by_id(np.arange(1, len(forces) + 1), forces, torques,
                                        missing="ignore")
        else:
            lmp.set_hydrodynamics(forces, torques)
        t4 = time.perf_counter()
        if control is not None:
            control()
        t5 = time.perf_counter()
        (advance or lmp.run)(self.plan.substeps)
        t6 = time.perf_counter()
        sec["state_out"] += t1 - t0
        sec["mapping"] += t2 - t1
        sec["lattice"] += t3 - t2
        sec["forces_in"] += t4 - t3
        sec["control"] += t5 - t4
        sec["liggghts"] += t6 - t5
        self.timer.steps += 1
