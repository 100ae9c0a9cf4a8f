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
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from coupler.checkpoint import checkpoint_dir
from coupler.config import Config
from coupler.coupled_run import CoupledRun, open_coupled_run
from coupler.output import ResultFile, reopen_result
from coupler.platens import NAMES
from coupler.prepare import load_specimen
from coupler.stress import inertial_number, platen_velocity_for, strains

MAX_OVERLAP_REL = 0.05
"""Mean overlap / diameter above which the run stops: the contacts are exploding."""


class CoupledInstability(RuntimeError):
    """The DEM side of a coupled run became unphysical; the message names step and fix."""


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


def fluid_midplane(run: CoupledRun) -> dict[str, np.ndarray]:
    """Pressure (Pa) and in-plane velocity (m/s) of the fluid in the lattice mid-plane z."""
    k = run.solver.shape[2] // 2
    return {"pressure": run.solver.pressure_si()[k],
            "velocity": run.solver.velocity_si()[k, :, :, :2],
            "solid_fraction": run.solver.solid_fraction()[k]}


def sample(run: CoupledRun, shear_rate: float) -> tuple[dict, dict, np.ndarray]:
    """One time-series row of the coupled test, the particles and their stresses."""
    platens = run.platens
    row, particles, sigma_p = run.dem.measure()
    strain = strains(platens.width, platens.height, platens.width0, platens.height0)
    row.update(time=platens.time, step=float(platens.steps), axial_strain=strain["axial"],
               lateral_strain=strain["lateral"], volumetric_strain=strain["volumetric"],
               width=platens.width, height=platens.height, area=platens.area,
               area_change_rel=platens.area / platens.area0 - 1.0)
    row.update(platens.record())
    for n in NAMES:
        row[f"total_stress_{n}"] = platens.stress(n, include_external=True)
    row.update(run.fluid_row())
    s = run.config.specimen
    row["inertial_number"] = inertial_number(shear_rate, 0.5 * (s.min_diameter + s.max_diameter),
                                             s.density, max(row["p"], 1e-30))
    for key, value in run.stepper.timer.split().items():
        row[f"seconds_{key}"] = value
    if row["overlap_rel"] > MAX_OVERLAP_REL:
        raise CoupledInstability(
            f"LBM step {run.solver.step_count}: mean contact overlap is "
            f"{row['overlap_rel']:.3f} of the mean diameter (limit {MAX_OVERLAP_REL}); the "
            "specimen is collapsing: lower [biaxial] platen_velocity / inertial_number or "
            "the fluid compressibility, or raise [material] normal_stiffness")
    return row, particles, sigma_p


def run_undrained_biaxial(config: Config, restart: bool = False,
                          compressibility: float | None = None) -> dict:
    """Run (or continue, ``restart``) the coupled undrained biaxial test; return the summary.

    ``compressibility`` (1/Pa) overrides ``[fluid]``.
    """
    wall_start = time.perf_counter()
    from coupler.fluid import fluid_units

    beta = fluid_units(config, compressibility).beta
    out = result_path(config, beta)
    ckpt = checkpoint_dir(out)
    _, _, specimen_attrs = load_specimen(config)
    sigma_c = float(specimen_attrs["confining_stress"])
    b = config.biaxial
    height0_guess = _specimen_height(config)
    v_n = axial_platen_speed(config, sigma_c, height0_guess)
    run, progress = open_coupled_run(
        config, out.with_suffix(".log"), compressibility=compressibility,
        axial_strain=b.axial_strain_final, max_solid_speed=2.0 * v_n,
        checkpoint=ckpt if restart else None)
    platens = run.platens
    u0 = run.initial_pore_pressure
    if not restart:
        platens.set_velocity(("bottom", "top"), v_n)
        platens.set_stress(("left", "right"), sigma_c + u0)
    shear_rate = 4.0 * v_n / platens.height0
    h5 = (reopen_result(out, rows=progress["samples"]) if restart
          else ResultFile(out, "biaxial", config, mode="coupled"))
    next_sample = progress.get("next_sample", 0.0)
    snapshots = list(b.snapshot_strains)[progress.get("snapshots", 0):]
    samples = progress.get("samples", 0)
    first_row = progress.get("first_row")
    last_row = None
    with h5, tqdm(total=b.axial_strain_final, unit="strain", file=sys.stderr,
                  bar_format="{desc} {percentage:3.0f}%|{bar}| {n:.4f}/{total:.3f} strain "
                             "[{elapsed}<{remaining}, {postfix}]") as bar:
        while True:
            strain = (platens.height0 - platens.height) / platens.height0
            if strain >= next_sample - 1e-12 or strain >= b.axial_strain_final:
                row, particles, sigma_p = sample(run, shear_rate)
                h5.append(row)
                samples += 1
                first_row = first_row or {k: row[k] for k in ("pore_pressure", "p", "q")}
                last_row = row
                next_sample = strain + b.sample_strain
                while snapshots and strain >= snapshots[0] - 1e-12:
                    h5.write_snapshot({**particles, "stress": sigma_p}, snapshots.pop(0),
                                      platens.time)
                    h5.write_fluid_field(fluid_midplane(run), row["axial_strain"])
                bar.n = min(strain, b.axial_strain_final)
                split = run.stepper.timer.split()
                bar.set_postfix_str(f"{1.0 / max(split['total'], 1e-12):.0f} LBM steps/s, "
                                    f"u {row['pore_pressure']:.3g} Pa, q {row['q']:.3g} Pa")
                if strain >= b.axial_strain_final:
                    break
            tick = time.perf_counter()
            run.step()
            run.stepper.timer.total += time.perf_counter() - tick
            if run.solver.step_count % config.coupling.checkpoint_interval == 0:
                run.checkpoint(ckpt, {"samples": samples, "next_sample": next_sample,
                                      "snapshots": len(b.snapshot_strains) - len(snapshots),
                                      "first_row": first_row})
        summary = _summary(config, run, first_row, last_row, beta, shear_rate,
                           time.perf_counter() - wall_start, out)
        h5.write_particles({**particles, "stress": sigma_p})
        h5.write_walls(NAMES, list(platens.walls))
        h5.write_summary(summary)
    run.close()
    return summary


def _specimen_height(config: Config) -> float:
    packing, _, _ = load_specimen(config)
    return packing.height


def _summary(config, run, first, last, beta, shear_rate, wall_clock, out) -> dict:
    from coupler.skempton import skempton_b

    spec_attrs = load_specimen(config)[2]
    c_s = float(spec_attrs["compressibility_drained"])
    porosity = float(spec_attrs["porosity"])
    return {
        "mode": "coupled", "particles": config.specimen.n_particles, "porosity": porosity,
        "axial_strain": last["axial_strain"], "area_change_rel": last["area_change_rel"],
        "p_final": last["p"], "q_final": last["q"],
        "stress_agreement_rel": last["stress_agreement_rel"],
        "inertial_number": last["inertial_number"], "wall_clock_s": wall_clock,
        "output": str(out), "beta": beta,
        "B": skempton_b(1.0, beta, c_s) if math.isfinite(c_s) and c_s > 0 else float("nan"),
        "pore_pressure_initial": first["pore_pressure"],
        "pore_pressure_final": last["pore_pressure"],
        "fluid_mass_change_rel": last["fluid_mass_change_rel"],
        "lbm_steps": run.solver.step_count, "dem_substeps": run.plan.substeps,
        "lbm_dt": run.plan.lbm_dt, "dem_dt": run.plan.dem_dt, "tau": run.units.tau,
        "shear_rate": shear_rate, "step_time_split": run.stepper.timer.split(),
    }
