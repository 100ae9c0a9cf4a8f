"""The B-value test of the saturated specimen (paper Section 4.1, Fig. 3b, Fig. 4, Table 2).

All four platens are stress-controlled; once the fluid is in, the total stress on every
platen is raised by ``d sigma = [coupling] bvalue_stress_increment_rel x sigma_c``. The
platens move under particle plus fluid force, the fluid between them is compressed, and
the mean fluid stress on the platens (fluid normal force over platen area, averaged over
the four) rises by ``du``: ``B = du / d sigma``, with ``d sigma`` the rise of the mean total
platen stress reached (the servo holds each platen near its target, not at it).

Steady-state criterion: the wall fluid stress is averaged over windows of
``STEADY_CROSSINGS`` acoustic crossing times of the specimen. The response is steady when
the last ``STEADY_WINDOWS`` windows each have a standard deviation below ``STEADY_TOL`` x
d sigma and each mean differs from the one before by less than that. One agreeing pair is
not enough: the stress relaxes towards its end value with a time constant of about two
window lengths (9 us on the demo specimen at beta = 2.4e-5), and the first window holds
the rise and the overshoot, whose mean can fall close to the next one's by chance (the
demo's B then read 0.690, against 0.660 at the end of a run held 68 us). The test stops
there, or at the first window's end past ``[coupling] bvalue_max_time`` (then ``steady``
is false).

The theory (Skempton 1954, :mod:`coupler.skempton`) uses the drained C_s that
``demlbm prepare`` measured on the same specimen with the increment ``[specimen]
compressibility_increment_rel`` (a skeleton's C_s depends on the increment: the sweep
warns when it is not the B test's), and three fluid fractions: the specimen's 2D porosity
(the paper's), the slab's 3D porosity, and the fraction of the lattice volume whose fluid
the test really compressed (measured from the density change of every cell between the
platens).
"""

from __future__ import annotations

import datetime
import sys
import time
from pathlib import Path

import h5py
import numpy as np
from tqdm import tqdm

from coupler.config import Config, ConfigError
from coupler.coupled_run import CoupledRun, open_coupled_run
from coupler.fluid import fluid_units
from coupler.output import bvalue_rows, config_json
from coupler.platens import NAMES
from coupler.prepare import load_specimen
from coupler.skempton import lattice_fluid_fraction, skempton_b, slab_porosity

STEADY_CROSSINGS = 4.0
"""Window of the steady-state test, in acoustic crossing times (width / c_s)."""
STEADY_TOL = 0.01
"""Relative (to d sigma) change of the window mean, and window standard deviation, of the
wall fluid stress below which the response is steady."""
STEADY_WINDOWS = 3
"""Consecutive flat windows whose means agree that make the response steady."""
RESULT_FILE = "bvalue.h5"


def wall_fluid_stress(run: CoupledRun) -> float:
    """Mean fluid normal stress on the four platens, Pa (force / (contact length x L_z))."""
    platens = run.platens
    stresses = [platens.platens[n].external_force
                / (platens.contact_length(n) * platens.thickness) for n in NAMES]
    return float(np.mean(stresses))


def wall_total_stress(run: CoupledRun) -> float:
    """Mean total normal stress (particles + fluid) on the four platens, Pa."""
    return float(np.mean([run.platens.stress(n, include_external=True) for n in NAMES]))


def steady_window(width: float, units) -> int:
    """LBM steps of one window of the steady-state criterion: ``STEADY_CROSSINGS`` acoustic
    crossings of a specimen ``width`` m wide (at least 10)."""
    return max(int(STEADY_CROSSINGS * width / units.cs / units.dt), 10)


def check_max_time(config: Config, width: float, beta: float) -> None:
    """ConfigError unless ``[coupling] bvalue_max_time`` holds one window at ``beta`` for a
    specimen ``width`` m wide."""
    units = fluid_units(config, beta)
    window = steady_window(width, units)
    if config.coupling.bvalue_max_time < window * units.dt:
        raise ConfigError(f"[coupling] bvalue_max_time = {config.coupling.bvalue_max_time:g} s"
                          f" is shorter than one window of the steady-state criterion at "
                          f"beta = {beta:g} 1/Pa ({window * units.dt:.3g} s, "
                          f"{STEADY_CROSSINGS:g} acoustic crossings of the specimen)")


def run_bvalue(config: Config, beta: float, out: Path) -> dict:
    """One B-value test at fluid compressibility ``beta`` (1/Pa); its time series go to the
    group ``beta_<beta>`` of the HDF5 file ``out``. Returns the row of Table 2 plus
    diagnostics."""
    packing, _, attrs = load_specimen(config)
    sigma_c = float(attrs["confining_stress"])
    c_s = float(attrs["compressibility_drained"])
    d_sigma = config.coupling.bvalue_stress_increment_rel * sigma_c
    label = f"beta_{beta:.3g}"
    run, _ = open_coupled_run(config, config.run.path / f"bvalue_{beta:.3g}.log",
                              compressibility=beta)
    with run:
        platens = run.platens
        u0 = run.initial_pore_pressure
        platens.set_stress(NAMES, sigma_c + u0)
        run.step()
        sl = run.solver.fluid_cells()
        rho_before = run.solver.density_lu()[sl]
        solid = run.solver.solid_fraction()[sl]
        area0 = platens.area
        start_stress = wall_fluid_stress(run)
        start_total = wall_total_stress(run)
        start_pressure = run.solver.mean_pressure_si()
        platens.set_stress(NAMES, sigma_c + u0 + d_sigma)

        window = steady_window(platens.width, run.units)
        max_steps = int(config.coupling.bvalue_max_time / run.units.dt)
        times, stresses, windows = [], [], []
        steady = False
        # the test stops at a window's end: at most the first one past the cap
        with tqdm(total=-(-max_steps // window) * window, desc=f"B-value beta={beta:.3g}",
                  file=sys.stderr, leave=False) as bar:
            while run.solver.step_count < max_steps:
                chunk, chunk_total = [], []
                for _ in range(window):
                    run.step()
                    value = wall_fluid_stress(run)
                    chunk.append(value)
                    chunk_total.append(wall_total_stress(run))
                    times.append(platens.time)
                    stresses.append(value)
                bar.update(window)
                windows.append((float(np.mean(chunk)), float(np.std(chunk))))
                total = float(np.mean(chunk_total))
                bar.set_postfix_str(f"B so far {(windows[-1][0] - start_stress) / d_sigma:.3f}")
                if is_steady(windows, STEADY_TOL * d_sigma):
                    steady = True
                    break
        # over the total stress increment reached, as C_s is (coupler.prepare): the servo
        # holds each platen near, not at, its target
        reached = total - start_total
        b_measured = (windows[-1][0] - start_stress) / reached
        rho_after = run.solver.density_lu()[sl]
        n_lattice = lattice_fluid_fraction(rho_before, rho_after, solid)
        porosity_2d = float(attrs["porosity"])
        porosity_3d = slab_porosity(packing.radii, area0, platens.thickness)
        row = {
            "beta": beta, "B": b_measured,
            "B_theory_2d": skempton_b(porosity_2d, beta, c_s),
            "B_theory_3d": skempton_b(porosity_3d, beta, c_s),
            "B_theory_lattice": skempton_b(min(max(n_lattice, 1e-9), 1.0), beta, c_s),
            "steady": steady, "porosity_2d": porosity_2d, "porosity_3d": porosity_3d,
            "fluid_fraction_lattice": n_lattice, "C_s": c_s, "stress_increment": reached,
            "stress_increment_target": d_sigma,
            "volumetric_strain": 1.0 - platens.area / area0,
            "pore_pressure_increment": run.solver.mean_pressure_si() - start_pressure,
            "fluid_mass_change_rel": run.fluid_row()["fluid_mass_change_rel"],
            "lbm_steps": run.solver.step_count, "tau": run.units.tau,
        }
        with h5py.File(out, "a") as h5:  # once the test is done; its row last (a group
            if label in h5:              # without one is skipped, coupler.output.bvalue_rows)
                del h5[label]
            g = h5.create_group(label)
            g.create_dataset("time", data=np.array(times))
            g.create_dataset("wall_fluid_stress", data=np.array(stresses))
            g.attrs.update(config=config_json(config), specimen_created=str(attrs["created"]))
            g.attrs.update(row)
    return row


def is_steady(windows: list[tuple[float, float]], tolerance: float) -> bool:
    """Whether the last ``STEADY_WINDOWS`` of ``windows`` (mean, standard deviation of the
    wall fluid stress, Pa) are flat and agree: every standard deviation, and every change of
    the mean from one of them to the next, below ``tolerance`` (Pa)."""
    if len(windows) < STEADY_WINDOWS:
        return False
    means, spreads = np.array(windows[-STEADY_WINDOWS:]).T
    return bool(np.all(spreads < tolerance) and np.all(np.abs(np.diff(means)) < tolerance))


def run_bvalue_sweep(config: Config, compressibilities=None) -> dict:
    """The B-value test at every compressibility (default ``[coupling]
    bvalue_compressibilities``): Table 2, Figure 4, and the JSON summary."""
    from coupler.plots import plot_bvalue

    start = time.perf_counter()
    betas = list(compressibilities or config.coupling.bvalue_compressibilities)
    width = load_specimen(config)[0].width
    for beta in betas:   # every beta is checked before anything runs
        check_max_time(config, width, beta)
    drained, undrained = (config.specimen.compressibility_increment_rel,
                          config.coupling.bvalue_stress_increment_rel)
    if drained != undrained:
        print(f"warning: C_s was measured with [specimen] compressibility_increment_rel = "
              f"{drained:g}, the B test raises the stress by [coupling] "
              f"bvalue_stress_increment_rel = {undrained:g}: a skeleton's C_s depends on "
              "the increment, so Skempton's B is not for the same skeleton", file=sys.stderr)
    out = config.run.path / RESULT_FILE
    keep_matching_tests(out, config, str(load_specimen(config)[2]["created"]))
    results = [run_bvalue(config, beta, out) for beta in betas]
    print(format_table(results), file=sys.stderr)
    for row in results:
        if not row["steady"]:
            print(f"warning: at beta = {row['beta']:.3g} 1/Pa the wall fluid stress was not "
                  f"steady by [coupling] bvalue_max_time = {config.coupling.bvalue_max_time:g}"
                  f" s, so its B = {row['B']:.3f} is not the end value; raise "
                  "bvalue_max_time", file=sys.stderr)
    figures = plot_bvalue(out)
    return {"mode": "bvalue", "C_s": results[0]["C_s"], "results": results,
            "output": str(out), "figures": [str(f) for f in figures],
            "wall_clock_s": time.perf_counter() - start}


def format_table(results: list[dict]) -> str:
    """Table 2 of the paper, with the two theories side by side."""
    lines = [f"{'beta (1/Pa)':>12} {'B measured':>11} {'B theory 2D':>12} "
             f"{'B theory lattice':>17} {'n_lattice':>10} {'steady':>7}"]
    for r in results:
        lines.append(f"{r['beta']:>12.3e} {r['B']:>11.3f} {r['B_theory_2d']:>12.3f} "
                     f"{r['B_theory_lattice']:>17.3f} {r['fluid_fraction_lattice']:>10.3f} "
                     f"{str(r['steady']):>7}")
    return "\n".join(lines)


def keep_matching_tests(out: Path, config: Config, specimen_created: str) -> None:
    """Open (or create) the B-value result file ``out`` for a sweep with ``config``: the
    tests it holds at other compressibilities stay (a sweep adds to them, and replaces
    its own), unless they were run on another specimen or with other settings
    (:data:`coupler.output.BVALUE_SECTIONS`); those are removed, and named."""
    kept = ({f"beta_{row['beta']:.3g}" for row in bvalue_rows(out, config, specimen_created)}
            if out.is_file() else set())
    with h5py.File(out, "a") as h5:
        stale = [name for name in h5 if name not in kept]
        for name in stale:
            del h5[name]
        if "results" in h5.attrs:    # the table of an older version (now in the groups)
            del h5.attrs["results"]
        h5.attrs.update(kind="bvalue", config=config_json(config),
                        created=datetime.datetime.now(datetime.timezone.utc).isoformat())
    if stale:
        print(f"note: {out} held B-value tests of another specimen, with other settings or "
              f"of an older version of demlbm ({', '.join(stale)}); removed", file=sys.stderr)
