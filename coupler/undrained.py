"""The undrained DEM-LBM biaxial test (paper Section 3, Fig. 3a; Figs. 5-10).

The top and bottom platens move inwards at V_N; the side platens are stress-controlled
at the confining *total* stress (effective confining stress plus the initial pore
pressure), so they move under the particles' force plus the fluid's; the fluid between
the platens resists any change of volume. Recorded per sample: the intergranular stress
path (p', q from the contact forces, Eqs. 9-10, 27-28), the mean pore pressure
(Fig. 10), the specimen area, the platen forces split into particle and fluid parts,
the fluid mass between the platens, and the wall-clock split of the LBM step; particle
snapshots and mid-plane fluid fields at the configured strains.

Output ``<output_dir>/biaxial_coupled_<beta>.h5`` (layout of :mod:`coupler.output`, plus
the fluid columns and ``/fluid/<nnn>`` mid-plane fields); checkpoints every
``[coupling] checkpoint_interval`` LBM steps; ``restart=True`` continues the last one.
"""

from __future__ import annotations

import math
import shutil
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coupler.biaxial import STRAIN_TOLERANCE, Recorder, next_sample_strain, sample_strains
from coupler.bvalue import RESULT_FILE as BVALUE_FILE
from coupler.checkpoint import STATE_FILE, checkpoint_dir
from coupler.config import Config, ConfigError
from coupler.coupled_run import CoupledRun, open_coupled_run, world_comm
from coupler.coupling import CoupledInstability
from coupler.fluid import fluid_units
from coupler.interrupt import RunInterrupted, StopRequests
from coupler.output import (
    COUPLED_SECTIONS,
    DiscardedResult,
    ResultFile,
    RunRecord,
    bvalue_rows,
    config_differences,
    reopen_result,
    run_record,
)
from coupler.platens import NAMES
from coupler.plots import plot_result
from coupler.prepare import load_specimen
from coupler.stress import particle_reynolds, platen_velocity_for, seepage_stress
from coupler.threading_layer import running_layer
from coupler.vtk import clear_snapshots

MAX_OVERLAP_REL = 0.05
"""Mean overlap / diameter above which the run stops: the contacts are exploding."""
NONUNIFORM_PORE_PRESSURE = 0.1
"""Axial minus lateral pore pressure, as a fraction of sigma_c, above which a run warns."""
CONFINING_STRESS_TOLERANCE = 0.05
"""Largest departure of the side pair's mean total stress (interval mean) from its target,
as a fraction of sigma_c, above which a run warns: the side platens no longer hold the
paper's boundary condition (constant total confining stress)."""


def result_path(config: Config, beta: float) -> Path:
    """``<output_dir>/biaxial_coupled_<beta>.h5``."""
    return config.run.path / f"biaxial_coupled_{beta:.3g}.h5"


def axial_platen_speed(config: Config, pressure: float, height: float) -> float:
    """V_N (m/s): ``[biaxial] platen_velocity`` or the one giving ``inertial_number``."""
    b, s = config.biaxial, config.specimen
    if b.platen_velocity is not None:
        return b.platen_velocity
    d_mean = 0.5 * (s.min_diameter + s.max_diameter)
    return platen_velocity_for(b.inertial_number, d_mean, s.density, pressure, height)


def fluid_midplane(run: CoupledRun) -> dict[str, np.ndarray] | None:
    """Pressure (Pa) and in-plane velocity (m/s) of the fluid in the lattice mid-plane z
    (None on MPI ranks other than 0: the decomposed lattice gathers its fields there)."""
    k = run.solver.shape[2] // 2
    pressure, velocity = run.solver.pressure_si(), run.solver.velocity_si()
    solid = run.solver.solid_fraction()
    if pressure is None:
        return None
    return {"pressure": pressure[k], "velocity": velocity[k, :, :, :2],
            "solid_fraction": solid[k]}


def fluid_columns(run: CoupledRun) -> dict[str, float]:
    """The coupled run's own time-series columns: pore pressure, fluid mass, total stress on
    each platen (particles + fluid), the fluid's normal stress on the axial (top, bottom)
    and the lateral (left, right) platens, the seepage stress of the hydrodynamic forces
    on the particles (:func:`coupler.stress.seepage_stress`; ``seepage_q`` = (yy - xx) / 2,
    positive when it adds to the axial load), the lattice cell next to each platen
    (``lattice_edge_<platen>``: a change between two samples is a node crossing), and
    seconds per LBM step of each part."""
    platens = run.platens
    row = run.fluid_row()
    for n in NAMES:
        row[f"total_stress_{n}"] = platens.stress(n, include_external=True)
    fluid = {n: row[f"total_stress_{n}"] - platens.stress(n) for n in NAMES}
    row["pore_pressure_axial"] = 0.5 * (fluid["top"] + fluid["bottom"])
    row["pore_pressure_lateral"] = 0.5 * (fluid["left"] + fluid["right"])
    seepage = np.zeros((2, 2))      # the fluid is introduced at rest: no force yet
    if run.stepper.last_forces is not None:
        seepage = seepage_stress(run.stepper.last_positions, run.stepper.last_forces,
                                 platens.area * platens.thickness)
    row["seepage_sxx"], row["seepage_syy"] = float(seepage[0, 0]), float(seepage[1, 1])
    row["seepage_q"] = 0.5 * (row["seepage_syy"] - row["seepage_sxx"])
    for n, edge in zip(NAMES, run.solver.fluid_edges(), strict=True):
        row[f"lattice_edge_{n}"] = float(edge)
    row["reynolds_particle"] = particle_reynolds(run.stepper.last_velocities,
                                                 run.stepper.last_radii, run.units.nu)
    for key, value in run.stepper.timer.split().items():
        row[f"seconds_{key}"] = value
    return row


def check_overlaps(run: CoupledRun, row: dict) -> None:
    """Stop when the contacts explode (mean overlap beyond ``MAX_OVERLAP_REL``)."""
    if row["overlap_rel"] > MAX_OVERLAP_REL:
        raise CoupledInstability(
            f"LBM step {run.solver.step_count}: mean contact overlap is "
            f"{row['overlap_rel']:.3f} of the mean diameter (limit {MAX_OVERLAP_REL}); the "
            "specimen is collapsing: lower [biaxial] platen_velocity / inertial_number or "
            "the fluid compressibility, or raise [material] normal_stiffness")


def _check_restart(out: Path, config: Config) -> None:
    """ConfigError unless ``config`` continues the run whose result file is ``out``: the same
    settings of every section that shapes it (:func:`coupler.output.config_differences`;
    where it samples may change, and it may stop earlier: its lattice was sized for the
    final strain it was started with). Nor when there is nothing to continue: ``out`` is
    missing (its settings could not be checked), or the run finished (``out`` has its
    summary)."""
    record = run_record(out)
    if record is None:
        others = sorted(p.name for p in out.parent.glob("biaxial_coupled_*.h5"))
        held = (f" ({out.parent} holds {', '.join(others)}: the compressibility in the name "
                "follows from [fluid] tau or compressibility, so a run continues only with "
                "the fluid settings it was started with)") if others else ""
        raise ConfigError(f"--restart: there is no result file {out} to continue{held}; run "
                          "without --restart to start the run")
    differ = config_differences(record.config, config, COUPLED_SECTIONS)
    if record.finished:
        also = f", and it was run with other settings of {', '.join(differ)}" if differ else ""
        raise ConfigError(f"--restart: {out} is a finished run (it holds its summary), so "
                          f"there is nothing to continue{also}; run without --restart to run "
                          "it again")
    if differ:
        raise ConfigError(
            f"--restart: {out} was run with other settings of {', '.join(differ)}; restore "
            "them to continue it, or run without --restart to start again")


def _interrupted(out: Path) -> RunRecord | None:
    """The record of ``out`` when it is an unfinished run with a checkpoint next to it."""
    record = run_record(out)
    if record is None or record.finished or not (checkpoint_dir(out) / STATE_FILE).is_file():
        return None
    return record


def _check_new_run(out: Path) -> None:
    """ConfigError when ``out`` is an unfinished run with a checkpoint: a new run would
    overwrite the samples it wrote (a batch script that lacks ``--restart`` would lose them
    on every requeue). A checkpoint without such a result file cannot be continued; the new
    run removes it."""
    if _interrupted(out) is not None:
        ckpt = checkpoint_dir(out)
        raise ConfigError(f"{out} is an unfinished run with a checkpoint in {ckpt}: continue "
                          f"it with --restart, or remove {ckpt} to run it again from the "
                          "start")


def continuable(config: Config, beta: float, specimen_created: str) -> bool:
    """Whether the coupled run of ``config`` at ``beta`` was interrupted and can go on: its
    result file unfinished with a checkpoint, sheared from the specimen ``specimen_created``,
    with the same settings (:func:`_check_restart` would let it)."""
    record = _interrupted(result_path(config, beta))
    return record is not None and record.matches(specimen_created, config, COUPLED_SECTIONS)


def run_undrained_biaxial(config: Config, restart: bool = False,
                          compressibility: float | None = None,
                          start_over: bool = False) -> dict:
    """Run (or continue, ``restart``) the coupled undrained biaxial test; return the summary.

    ``compressibility`` (1/Pa) overrides ``[fluid]``. A new run over an interrupted one is
    refused (:func:`_check_new_run`) unless ``start_over``, which discards it.
    """
    wall_start = time.perf_counter()
    beta = fluid_units(config, compressibility).beta
    out = result_path(config, beta)
    ckpt = checkpoint_dir(out)
    if restart:
        _check_restart(out, config)
    elif not start_over:
        _check_new_run(out)
    packing, _, specimen_attrs = load_specimen(config)
    sigma_c = float(specimen_attrs["confining_stress"])
    b = config.biaxial
    v_n = axial_platen_speed(config, sigma_c, packing.height)
    run, progress = open_coupled_run(
        config, out.with_suffix(".log"), compressibility=compressibility,
        axial_strain=b.axial_strain_final, max_solid_speed=2.0 * v_n,
        checkpoint=ckpt if restart else None)
    comm = world_comm()
    ranks = 1 if comm is None else comm.Get_size()
    with run:
        platens = run.platens
        if not restart:
            ramp = config.coupling.loading_ramp_crossings * platens.width / run.units.cs
            platens.set_velocity(("bottom", "top"), v_n, ramp_time=ramp)
            platens.set_stress(("left", "right"), sigma_c + run.initial_pore_pressure,
                               mode="confining")
        writer = run.dem.lmp.rank == 0
        if writer and not restart and ckpt.exists():
            shutil.rmtree(ckpt)   # stale (or discarded, start_over): before the file is cut
        if not writer:
            h5 = DiscardedResult()
        elif restart:
            h5 = reopen_result(out, rows=progress["samples"], snapshots=progress["snapshots"])
        else:
            h5 = ResultFile(out, "biaxial", config, mode="coupled")
        with h5, StopRequests(comm) as stop:
            if not restart:
                h5.set_attrs(platen_velocity=v_n, lbm_dt=run.plan.lbm_dt, dem_dt=run.plan.dem_dt,
                             tau=run.units.tau, beta=beta, confining_stress=sigma_c,
                             thickness=platens.thickness,
                             specimen_porosity=float(specimen_attrs["porosity"]),
                             specimen_created=str(specimen_attrs["created"]))
            vtk_dir = out.parent / f"vtk_coupled_{beta:.3g}" if writer else None
            if writer and not restart:
                clear_snapshots(vtk_dir)
            if writer and restart and progress.get("ranks", ranks) != ranks:
                print(f"warning: the checkpoint was written on {progress['ranks']} MPI "
                      f"rank(s), the run continues on {ranks}: the reductions change order, "
                      "so it departs from an uninterrupted run as a serial run does from a "
                      "parallel one (1e-3 of p', docs/cluster.md)", file=sys.stderr)
            recorder = Recorder(run.dem, h5, vtk_dir, b.axial_strain_final)
            recorder.width0, recorder.height0, recorder.area0 = (platens.width0, platens.height0,
                                                                 platens.area0)
            written = progress.get("snapshots", 0)
            last = progress.get("snapshot_strain")
            if last is None:   # a checkpoint of an older demlbm: the strain of that count
                last = (sorted(b.snapshot_strains)[:written] or [-1.0])[-1]
            recorder.resume(written, last)
            samples = progress.get("samples", 0)
            first = progress.get("first")
            confining = ConfiningMonitor(sigma_c + run.initial_pore_pressure, sigma_c,
                                         **progress.get("confining", {}))
            reynolds_max = progress.get("reynolds_particle_max", 0.0)
            schedule = sample_strains(b.sample_strain, b.axial_strain_final, b.snapshot_strains)
            # continued: the next strain of this configuration's list (a restart may have
            # changed it) after the last sample; an older checkpoint kept only its own next
            last_sample = progress.get("last_sample")
            next_sample = (progress.get("next_sample", 0.0) if last_sample is None
                           else next_sample_strain(schedule, last_sample))
            while True:
                tick = time.perf_counter()
                strain = recorder.strain()["axial"]
                # the final strain too: a restart may stop earlier than the run began to
                if (strain >= next_sample - STRAIN_TOLERANCE
                        or strain >= b.axial_strain_final - STRAIN_TOLERANCE):
                    before = recorder.snapshots_written
                    row = recorder.sample(fluid_columns(run))
                    check_overlaps(run, row)
                    if recorder.snapshots_written > before:
                        h5.write_fluid_field(fluid_midplane(run), row["axial_strain"])
                    samples += 1
                    reynolds_max = max(reynolds_max, row["reynolds_particle"])
                    confining.close_interval()
                    first = first or {k: row[k] for k in ("pore_pressure", "p", "q")}
                    last_sample, next_sample = strain, next_sample_strain(schedule, strain)
                    rate = run.stepper.timer.steps_per_second()
                    recorder.bar.set_postfix_str(
                        ("" if rate is None else f"{rate:.0f} LBM steps/s ")
                        + f"u {row['pore_pressure']:.3g} Pa q {row['q']:.3g} Pa")
                    if strain >= b.axial_strain_final - STRAIN_TOLERANCE:
                        break
                run.step()
                confining.add(platens)
                signum = stop.pending()
                if signum or run.solver.step_count % config.coupling.checkpoint_interval == 0:
                    run.checkpoint(ckpt, {"samples": samples, "last_sample": last_sample,
                                          "next_sample": next_sample,
                                          "snapshots": recorder.snapshots_written,
                                          "snapshot_strain": recorder.snapshot_strain,
                                          "first": first, "ranks": ranks,
                                          "confining": confining.state(),
                                          "reynolds_particle_max": reynolds_max})
                if signum:
                    recorder.close()
                    raise RunInterrupted(
                        f"stopped by {signal.Signals(signum).name} at LBM step "
                        f"{run.solver.step_count} (axial strain "
                        f"{recorder.strain()['axial']:.4g}, {samples} samples written), "
                        f"checkpoint written to {ckpt}: 'demlbm biaxial CONFIG --mode coupled "
                        "--restart' continues it ('demlbm compare' and 'demo' continue it by "
                        "themselves)", signum)
                run.stepper.timer.total += time.perf_counter() - tick
            recorder.close()
            last = recorder.last
            if writer:
                warn_nonuniform_pore_pressure(last, float(config.specimen.confining_stress))
                warn_fluid_in_particles(last, float(config.specimen.confining_stress))
                warn_confining_stress(confining.worst)
            summary = _summary(config, run, first, last, beta, specimen_attrs,
                               time.perf_counter() - wall_start, out)
            summary["confining_stress_error_max"] = confining.worst
            summary["reynolds_particle_max"] = reynolds_max
            summary["confining_stress_asymmetry_max"] = confining.asymmetry
            h5.write_particles(recorder.last_particles)
            h5.write_walls(NAMES, list(platens.walls))
            h5.write_summary(summary)
    if writer:
        if ckpt.exists():   # finished: nothing to continue, and it holds a whole lattice
            shutil.rmtree(ckpt)
        summary["figures"] = [str(p) for p in plot_result(out)]
    return summary


def _summary(config, run, first, last, beta, specimen_attrs, wall_clock, out) -> dict:
    """The JSON summary: issue 4's keys plus the coupled run's own."""
    return {
        "mode": "coupled", "particles": config.specimen.n_particles,
        "porosity": float(specimen_attrs["porosity"]),
        "axial_strain": last["axial_strain"], "area_change_rel": last["area_change_rel"],
        "p_final": last["p"], "q_final": last["q"],
        "stress_agreement_rel": last["stress_agreement_rel"],
        "inertial_number": last["inertial_number"], "wall_clock_s": wall_clock,
        "output": str(out), "beta": beta,
        "B": measured_b(config, beta, str(specimen_attrs["created"])),
        "pore_pressure_initial": first["pore_pressure"],
        "pore_pressure_final": last["pore_pressure"],
        "pressure_in_particles_final": last["pressure_in_particles"],
        "pore_pressure_axial_minus_lateral": (last["pore_pressure_axial"]
                                              - last["pore_pressure_lateral"]),
        "fluid_mass_change_rel": last["fluid_mass_change_rel"],
        "lbm_steps": run.solver.step_count, "dem_substeps": run.plan.substeps,
        "lbm_dt": run.plan.lbm_dt, "dem_dt": run.plan.dem_dt, "tau": run.units.tau,
        "step_time_split": run.stepper.timer.split(),
        "lattice_time_split": {k: v / max(run.stepper.timer.steps, 1)
                               for k, v in run.solver.time_split.items()},
        "lattice_mappings": run.solver.mapping.mappings,
        "threading_layer": running_layer(),
    }


def warn_nonuniform_pore_pressure(row: dict, confining_stress: float) -> None:
    """Warn when the fluid presses on the axial platens harder than on the lateral ones by
    more than ``NONUNIFORM_PORE_PRESSURE`` of sigma_c: the pore pressure next to the
    platens is not uniform, so the undrained test is not the uniform one of Skempton's
    theory (measured causes and sizes: docs/status.md)."""
    gap = row["pore_pressure_axial"] - row["pore_pressure_lateral"]
    if abs(gap) > NONUNIFORM_PORE_PRESSURE * confining_stress:
        print(f"warning: the pore pressure on the axial platens exceeds that on the lateral "
              f"ones by {gap:.3g} Pa ({gap / confining_stress:.2f} of sigma_c): the pore "
              "fluid cannot equalise across the specimen at this loading rate, and its "
              "seepage forces add to q (the gap falls about as I^0.7, docs/status.md); "
              "lower [biaxial] inertial_number / platen_velocity",
              file=sys.stderr)


def warn_fluid_in_particles(row: dict, confining_stress: float) -> None:
    """Warn when the lattice fluid inside the particles ends more than sigma_c from the pore
    pressure. The PSM keeps compressible fluid in every cell (Eq. 22 drives it at the solid
    velocity, not its density), and contacts squeeze it; with the fluid mass between the
    platens kept, its compression takes up part of the undrained volume constraint, so the
    specimen's area changes by more than the pore fluid's compressibility allows
    (measured: docs/status.md)."""
    gap = row["pressure_in_particles"] - row["pore_pressure"]
    if abs(gap) > confining_stress:
        print(f"warning: the lattice fluid inside the particles is at "
              f"{row['pressure_in_particles']:.3g} Pa, the pore fluid at "
              f"{row['pore_pressure']:.3g} Pa ({gap / confining_stress:.2f} sigma_c apart): "
              "the partially saturated cells keep compressible fluid inside the particles, "
              "which takes up part of the undrained volume constraint (area change "
              f"{row['area_change_rel']:.2e}; docs/status.md)", file=sys.stderr)


@dataclass
class ConfiningMonitor:
    """How well the side pair holds the confining total stress ``target``: the mean of the
    two sides' total stress (particles + fluid; sigma_xx of the boundary, Eqs. 27-28)
    averaged over the LBM steps of every sample interval, and the largest departure of such
    a mean from ``target`` (``worst``, in ``sigma_c``). ``asymmetry`` is the largest
    interval mean of left minus right (in ``sigma_c``, absolute): no platen can remove it
    (the specimen slides freely between the pair, :mod:`coupler.platens`); it measures how
    far the pore pressure next to the two platens differs.

    The interval means keep a sustained trough between two samples, which the samples alone
    miss, and leave out the fluid's acoustic oscillation and the start-up wave of the first
    steps. Single steps depart much further: on the demo specimen at I = 1e-3, up to 0.44
    sigma_c during the first 40 LBM steps with the axial platens started at V_N at once, 0.06
    with the loading ramp (``[coupling] loading_ramp_crossings``)."""

    target: float
    sigma_c: float
    sums: list = field(default_factory=lambda: [0.0, 0.0, 0])
    """Running sums of the left and right total stress (Pa) and the number of steps."""
    worst: float = 0.0
    asymmetry: float = 0.0

    def add(self, platens) -> None:
        """One LBM step's side stresses."""
        self.sums[0] += platens.stress("left", include_external=True)
        self.sums[1] += platens.stress("right", include_external=True)
        self.sums[2] += 1

    def close_interval(self) -> None:
        """At a sample: fold the interval's means into ``worst`` and ``asymmetry`` and start
        the next interval."""
        left, right, steps = self.sums
        if steps:
            mean = 0.5 * (left + right) / steps
            self.worst = max(self.worst, abs(mean - self.target) / self.sigma_c)
            self.asymmetry = max(self.asymmetry, abs(left - right) / steps / self.sigma_c)
        self.sums = [0.0, 0.0, 0]

    def state(self) -> dict:
        """What a checkpoint keeps (the keyword arguments that rebuild it)."""
        return {"sums": list(self.sums), "worst": self.worst, "asymmetry": self.asymmetry}


def warn_confining_stress(error: float) -> None:
    """Warn when the side pair's mean total stress, averaged over a sample interval
    (:class:`ConfiningMonitor`), left its target by more than ``CONFINING_STRESS_TOLERANCE``
    of sigma_c."""
    if error > CONFINING_STRESS_TOLERANCE:
        print(f"warning: the side platens' mean total stress departed from the confining "
              f"stress by up to {error:.2f} of sigma_c (tolerance "
              f"{CONFINING_STRESS_TOLERANCE}), averaged over a sample interval, so the test "
              "was not at constant total confining stress (the paper's boundary condition) "
              "throughout. Known causes (docs/status.md): a loading rate the servo cannot "
              "follow through the stiff pore fluid (lower [biaxial] inertial_number / "
              "platen_velocity), and a side platen crossing a lattice node, which disturbs "
              "the pore pressure next to it by a few Pa (up to 0.2 sigma_c on the demo "
              "specimen)",
              file=sys.stderr)


def measured_b(config: Config, beta: float, specimen_created: str) -> float | None:
    """B at ``beta`` from the B-value result file of the same output directory (``demlbm
    bvalue``), None when that test has not been run there at this beta, on this specimen
    (``specimen_created``) and with these settings."""
    path = config.run.path / BVALUE_FILE
    if not path.is_file():
        return None
    try:
        rows = bvalue_rows(path, config, specimen_created)
    except OSError as err:        # not HDF5, truncated, or open in a sweep that is running
        print(f"warning: B not read from {path}: {err}", file=sys.stderr)
        return None
    for row in rows:
        if math.isclose(row["beta"], beta, rel_tol=1e-6):
            return float(row["B"])
    return None
