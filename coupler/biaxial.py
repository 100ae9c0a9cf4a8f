"""DEM-only biaxial tests of the prepared specimen (paper Section 3, Fig. 3a).

The top and bottom platens move inward at V_N (``[biaxial] platen_velocity``, or the V_N
giving ``inertial_number`` at the initial p', see :func:`coupler.stress.platen_velocity_for`).
The side platens follow one of two rules:

``cv``       constant area (DEM-CV, the paper's undrained reference): width = A_0 / height at
             the end of every control interval (:class:`coupler.platens.Platens`).
``drained``  stress-controlled at the confining stress sigma_c.

:class:`Recorder` samples the time series, writes particle snapshots at the configured
strains (HDF5 + VTK) and shows progress; the coupled (fluid) mode reuses it.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from coupler.config import Config
from coupler.output import ResultFile
from coupler.platens import NAMES
from coupler.plots import plot_result
from coupler.prepare import DemRun, equilibrate, load_specimen, open_dem_run
from coupler.specimen import area_porosity
from coupler.stress import inertial_number, platen_velocity_for, strains
from coupler.vtk import clear_snapshots, write_particles_vtk

MODES = ("cv", "drained")
STRAIN_TOLERANCE = 1e-12
"""Two axial strains closer than this are the same sample (and a target is reached)."""
SIDE_STRESS_TOLERANCE = 0.05
"""Departure of a drained run's final mean side-platen stress from sigma_c, as a fraction of
sigma_c, above which the run warns."""


def sample_strains(sample_strain: float, final: float, snapshots: Iterable[float]) -> np.ndarray:
    """The axial strains a shearing run samples at, ascending: 0 and every multiple of
    ``sample_strain`` below ``final``, each snapshot strain, and ``final`` itself. So the
    snapshots are taken at their strains and the run ends at ``final``, not up to a sample
    interval beyond them."""
    grid = sample_strain * np.arange(math.ceil(final / sample_strain))
    grid = grid[grid < final - STRAIN_TOLERANCE]
    merged = np.unique(np.concatenate([grid, np.asarray(list(snapshots), float), [final]]))
    return merged[np.concatenate([[True], np.diff(merged) > STRAIN_TOLERANCE])]


def next_sample_strain(schedule: np.ndarray, strain: float) -> float:
    """The first strain of ``schedule`` beyond ``strain`` (its last when none is)."""
    beyond = schedule[schedule > strain + STRAIN_TOLERANCE]
    return float(beyond[0]) if beyond.size else float(schedule[-1])


class Recorder:
    """Time series, snapshots and progress of one shearing run.

    ``sample(extra)`` measures the run (contact and wall stresses, strains, platens, I) and
    appends one row (plus the ``extra`` columns, e.g. pore pressure) to the HDF5 file;
    particle snapshots are written when the axial strain passes the next snapshot strain,
    and the particles of the last sample are kept for the run's final state.
    """

    def __init__(self, run: DemRun, h5: ResultFile, vtk_dir: Path, strain_final: float):
        self.run, self.h5, self.vtk_dir = run, h5, vtk_dir
        platens = run.platens
        self.width0, self.height0, self.area0 = platens.width, platens.height, platens.area
        self.pending = sorted(run.config.biaxial.snapshot_strains)
        self.snapshots_written = 0
        self.snapshot_strain = -1.0
        """Axial strain of the last snapshot written (-1 before the first)."""
        self.max_area_change = 0.0
        self.inertial = []
        self.last: dict[str, float] = {}
        self.last_particles: dict[str, np.ndarray] = {}
        """The particles at the last sample (the run's final state, ``/particles``)."""
        self.bar = tqdm(total=strain_final, desc="axial strain", unit="", file=sys.stderr,
                        bar_format="{desc}: {n:.4g}/{total:.4g} |{bar}| {elapsed}<{remaining} "
                                   "{postfix}", disable=run.lmp.rank != 0)  # one bar under MPI

    def strain(self) -> dict[str, float]:
        p = self.run.platens
        return strains(p.width, p.height, self.width0, self.height0)

    def sample(self, extra: dict[str, float] | None = None) -> dict[str, float]:
        run, platens = self.run, self.run.platens
        row, particles, sigma_p = run.measure()
        eps = self.strain()
        s = run.config.specimen
        shear_rate = abs((platens.platens["top"].speed + platens.platens["bottom"].speed)
                         / platens.height
                         - (platens.platens["left"].speed + platens.platens["right"].speed)
                         / platens.width)
        inertial = inertial_number(shear_rate, 0.5 * (s.min_diameter + s.max_diameter),
                                   s.density, row["p"])
        area_change = platens.area / self.area0 - 1.0
        self.max_area_change = max(self.max_area_change, abs(area_change))
        if shear_rate > 0:
            self.inertial.append(inertial)
        row.update(time=platens.time, step=platens.steps, axial_strain=eps["axial"],
                   lateral_strain=eps["lateral"], volumetric_strain=eps["volumetric"],
                   width=platens.width, height=platens.height, area=platens.area,
                   area_change_rel=area_change, inertial_number=inertial,
                   porosity=area_porosity(particles["radii"], platens.area),
                   **platens.record(), **(extra or {}))
        self.h5.append(row)
        state = {**particles, "stress": sigma_p}
        while self.pending and eps["axial"] >= self.pending[0] - STRAIN_TOLERANCE:
            self.pending.pop(0)
            self.snapshots_written += 1
            self.snapshot_strain = eps["axial"]
            self.h5.write_snapshot(state, eps["axial"], platens.time)
            if self.vtk_dir is not None:     # None: an MPI rank that does not write
                write_particles_vtk(self.vtk_dir / f"snapshot_{eps['axial']:.4f}.vtk", state)
        self.bar.n = min(eps["axial"], self.bar.total)
        self.bar.set_postfix_str(f"q/p' {row['ratio']:.3f} p' {row['p']:.3g} Pa "
                                 f"I {inertial:.1e}")
        self.last = row
        self.last_particles = state
        return row

    def resume(self, written: int, last_strain: float) -> None:
        """Continue after ``written`` snapshots, the last at ``last_strain``: the snapshot
        strains still to come are those beyond it (of the configuration now, which a
        restart may have changed)."""
        self.snapshots_written, self.snapshot_strain = written, last_strain
        self.pending = [e for e in self.pending if e > last_strain + STRAIN_TOLERANCE]

    def close(self) -> None:
        self.bar.close()


def _shear(run: DemRun, recorder: Recorder, schedule: np.ndarray, control_steps: int,
           strain_per_step: float) -> None:
    """Run the DEM until the axial strain reaches each strain of ``schedule`` in turn, and
    sample there. The platens are controlled every ``control_steps`` steps from the start,
    whatever the schedule: where a strain falls inside a control interval, the interval is
    run in two parts with the speeds kept, so where a run samples does not change what it
    computes (so :func:`coupler.output.config_differences` leaves the sampling keys out)."""
    interval = control_steps * run.config.timestep
    left = 0                      # steps of the current control interval still to run
    for target in schedule[1:]:
        if recorder.strain()["axial"] >= target - STRAIN_TOLERANCE:
            continue              # passed within the last step, with the strain before it
        while (strain := recorder.strain()["axial"]) < target - STRAIN_TOLERANCE:
            control = left == 0
            left = control_steps if control else left
            steps = min(left, math.ceil((target - strain) / strain_per_step))
            run.platens.advance(steps, control=control, control_interval=interval)
            left -= steps
        recorder.sample()


def side_stress_error(row: dict[str, float], sigma_c: float) -> float:
    """|mean stress of the side platens - sigma_c| / sigma_c of one time-series row."""
    return abs(0.5 * (row["stress_left"] + row["stress_right"]) - sigma_c) / sigma_c


def run_biaxial(config: Config, mode: str) -> dict:
    """Shear the prepared specimen of ``config`` in ``mode`` (``cv`` or ``drained``) to
    ``[biaxial] axial_strain_final``; write ``biaxial_<mode>.h5``, VTK snapshots and figures
    into ``[run] output_dir`` and return the summary."""
    if mode not in MODES:
        raise ValueError(f"mode {mode!r}: choose one of {MODES} (coupled is demlbm's own mode)")
    wall_start = time.perf_counter()
    b, s = config.biaxial, config.specimen
    packing, restart, specimen_attrs = load_specimen(config)
    out = config.run.path
    run = open_dem_run(config, out / f"biaxial_{mode}.log", packing, restart=restart)
    with run:
        run.set_damping(True)
        run.platens.set_stress(NAMES, s.confining_stress)
        start = equilibrate(run, "start equilibrium")
        run.set_damping(False)
        velocity = b.platen_velocity or platen_velocity_for(
            b.inertial_number, 0.5 * (s.min_diameter + s.max_diameter), s.density, start["p"],
            run.platens.height, sides_at_rest=mode == "drained")
        run.platens.set_velocity(("bottom", "top"), velocity)
        if mode == "cv":
            run.platens.set_constant_area()
        strain_per_step = 2.0 * velocity * config.timestep / run.platens.height
        h5_path = out / f"biaxial_{mode}.h5"
        with ResultFile(h5_path, "biaxial", config, mode=mode) as h5:
            h5.set_attrs(platen_velocity=velocity, timestep=config.timestep,
                         confining_stress=s.confining_stress, thickness=s.thickness,
                         specimen_porosity=float(specimen_attrs["porosity"]),
                             specimen_created=str(specimen_attrs["created"]))
            clear_snapshots(out / f"vtk_{mode}")
            recorder = Recorder(run, h5, out / f"vtk_{mode}", b.axial_strain_final)
            first = recorder.sample()
            _shear(run, recorder, sample_strains(b.sample_strain, b.axial_strain_final,
                                                 b.snapshot_strains),
                   b.control_steps, strain_per_step)
            recorder.close()
            last = recorder.last
            h5.write_particles(recorder.last_particles)
            h5.write_walls(NAMES, run.platens.walls)
            summary = {
                "mode": mode, "particles": s.n_particles,
                "porosity": float(specimen_attrs["porosity"]),
                "porosity_final": last["porosity"], "axial_strain": last["axial_strain"],
                "volumetric_strain": last["volumetric_strain"],
                "area_change_rel": recorder.max_area_change,
                "p_initial": first["p"], "q_initial": first["q"],
                "p_final": last["p"], "q_final": last["q"], "ratio_final": last["ratio"],
                "stress_agreement_rel": start["stress_agreement_rel"],
                "stress_agreement_rel_final": last["stress_agreement_rel"],
                "inertial_number": float(np.mean(recorder.inertial or [0.0])),
                "inertial_number_max": float(np.max(recorder.inertial or [0.0])),
                "side_stress_error_final": side_stress_error(last, s.confining_stress),
                "platen_velocity": velocity, "timestep": config.timestep,
                "steps": run.platens.steps, "liggghts_s": run.platens.liggghts_seconds,
                "output": str(h5_path.resolve()),
            }
            summary["wall_clock_s"] = time.perf_counter() - wall_start
            h5.write_summary(summary)
    if mode == "drained" and summary["side_stress_error_final"] > SIDE_STRESS_TOLERANCE:
        print(f"warning: the side platens ended at a mean stress "
              f"{summary['side_stress_error_final']:.2f} of sigma_c away from it (tolerance "
              f"{SIDE_STRESS_TOLERANCE}): their stress servo lags the shearing at this rate; "
              "lower [biaxial] inertial_number / platen_velocity", file=sys.stderr)
    summary["figures"] = [str(p) for p in plot_result(h5_path)]
    return summary
