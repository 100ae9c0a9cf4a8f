"""Specimen preparation (paper Section 3): loose placement, isotropic consolidation to the
confining stress, equilibrium, and the drained compressibility C_s of the skeleton.

Stages, in one LIGGGHTS run:

1. Loose, overlap-free grid placement (:func:`coupler.specimen.loose_packing`), then
   compaction: the four platens move in at half the speed cap until the discs cover
   1 - ``target_porosity`` - ``COMPACTION_MARGIN`` of the area, or the platens carry sigma_c
   (jammed earlier) (:func:`compact`).  The servo then only closes the last percent: over a
   longer approach its integral term winds up (9409 spheres, servo from disc fraction 0.75:
   76 Pa for a 50 Pa target, still rising after 3e5 steps), and without the integral the
   approach crawls (the global damping resists the moving packing and the servo reads that
   resistance as stress: 14 Pa after 1e5 steps).
2. Consolidation with the friction lowered to ``[specimen] consolidation_friction``
   (rolling friction off too when it is 0): standard practice for a dense specimen; 0 gives
   the densest packing and a small friction tunes the porosity (``examples/paper.toml``:
   0.1 for the paper's 0.15).
   All four platens are stress-controlled at sigma_c, until equilibrium (below).  Global
   viscous damping is on in stages 2-4 (:meth:`DemRun.set_damping`), never while shearing.
3. Friction restored to ``[material] friction`` (the property is redefined in place, checked
   in this build), equilibrium again.  This is the specimen: LIGGGHTS restart file (contact
   history included) + HDF5 (particles, platens, porosity, measures).
4. Drained isotropic increment d sigma = ``compressibility_increment_rel`` sigma_c on all
   platens, equilibrium, C_s = (dV/V) / d sigma (Skempton's skeleton compressibility, for the
   B-value test).  This state is not kept.

Equilibrium criterion (all at once, checked every ``CHECK_INTERVALS`` control intervals):
mean |net particle force| / mean contact force < ``force_ratio_tolerance`` (the max over
particles is reported as ``max_unbalanced_force_ratio``), kinetic /
elastic energy < ``kinetic_ratio_tolerance``, every platen stress within
``stress_tolerance`` of its target.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from coupler import specimen as sp
from coupler.config import Config, SpecimenConfig, contact_material
from coupler.liggghts import Liggghts
from coupler.materials import ContactMaterial
from coupler.output import ResultFile, read_result
from coupler.platens import NAMES, Platens
from coupler.stress import define_pair_contacts, measures, read_contacts

MAX_IMPACT_OVERLAP = 1e-2
"""Platen speed cap as overlap/diameter of an impact: v_max = 1e-2 d omega_0 (matters only
while the loose packing is compacted; near equilibrium the servo is slower)."""
COMPACTION_MARGIN = 0.03
"""The kinematic compaction stops at a disc area fraction of 1 - target_porosity - this."""
CHECK_INTERVALS = 25
"""Control intervals between two equilibrium checks."""
SPECIMEN_H5 = "specimen.h5"
SPECIMEN_RESTART = "specimen.restart"


@dataclass
class DemRun:
    """An open LIGGGHTS run of a specimen between its four platens."""

    config: Config
    lmp: Liggghts
    platens: Platens
    material: ContactMaterial

    def measure(self) -> tuple[dict[str, float], dict[str, np.ndarray], np.ndarray]:
        """(scalar measures, particles by ID, particle stresses (N, 2, 2)) of this instant."""
        particles = sp.read_particles(self.lmp)
        contacts = read_contacts(self.lmp, self.platens, particles["positions"])
        volume = self.platens.area * self.platens.thickness
        row, sigma_p = measures(
            particles,
            contacts,
            self.platens.wall_stress_tensor(),
            volume,
            self.material.normal_stiffness,
        )
        return row, particles, sigma_p

    def set_damping(self, on: bool) -> None:
        """Global viscous damping for equilibration (``fix viscous``), off for shearing.

        gamma = m omega_0 min(1, 2 pi / n) with omega_0 = sqrt(K^n / m) of a mean sphere and
        n = sqrt(N) the spheres across the specimen (:func:`damping_coefficient`).
        Hysteretic contacts oscillating below their largest overlap are elastic (Eq. 6
        unloads and reloads at E_r K^n), so without damping a packing rings for ever.
        """
        if on:
            gamma = damping_coefficient(self.config.specimen, self.material.normal_stiffness)
            self.lmp.command(f"fix damping all viscous {gamma!r}")
        else:
            self.lmp.command("unfix damping")

    def set_friction(self, friction: float | None) -> None:
        """Redefine the material's properties with a new contact friction (None: the config's)."""
        self.material = contact_material(self.config, friction)
        self.lmp.commands(material_property_commands(self.material))

    def close(self) -> None:
        self.lmp.close()

    def __enter__(self) -> DemRun:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def material_property_commands(material: ContactMaterial) -> list[str]:
    """The material's property commands, with elastic particle-platen contacts.

    Hysteretic model: particle-platen pairs get E_r = 1 (Eq. 6 with equal loading and
    unloading stiffness).  The paper's rigid frictionless walls need no dissipation, and
    elastic wall contacts carry no loading history: LIGGGHTS' restart file does not keep the
    history of mesh-wall contacts (seen: wall forces jumped to ~2x after a restart with
    E_r = 100), and a servo sees one platen stiffness whether it advances or retreats.
    """
    commands = material.property_commands()
    if material.unloading_ratio == 1.0:
        return commands
    n, p = material.ntypes, material.particle_type
    values = " ".join(repr(material.unloading_ratio if i == j == p else 1.0)
                      for i in range(1, n + 1) for j in range(1, n + 1))
    return [*commands, "fix mat_UnloadingStiffness all property/global UnloadingStiffness "
            f"peratomtypepair {n} {values}"]


def damping_coefficient(spec: SpecimenConfig, normal_stiffness: float) -> float:
    """Global viscous damping gamma (kg/s) that critically damps the specimen's slowest mode.

    A specimen n = sqrt(N) spheres across has its slowest mode at omega_min ~ pi omega_0 / n
    (a half wave between opposite platens, omega_0 = sqrt(K^n / m) of a mean sphere);
    critical damping of it is gamma = 2 m omega_min = m omega_0 (2 pi / n).  Stronger damping
    overdamps the slow modes and relaxation slows down as n^2 (measured: 9409 spheres with
    gamma = m omega_0 had not settled after 7e-3 s, 6e5 steps); the fast modes are damped
    by the contacts themselves.  Capped at m omega_0 (damping ratio 0.5 of one contact).
    """
    d = 0.5 * (spec.min_diameter + spec.max_diameter)
    mass = spec.density * math.pi / 6.0 * d**3
    across = math.sqrt(spec.n_particles)
    return math.sqrt(normal_stiffness * mass) * min(1.0, 2.0 * math.pi / across)


def max_platen_speed(config: Config) -> float:
    """Speed cap (m/s) of stress-controlled platens: MAX_IMPACT_OVERLAP d omega_0, with
    omega_0 = sqrt(K^n / m) of a sphere of the mean diameter."""
    s = config.specimen
    d = 0.5 * (s.min_diameter + s.max_diameter)
    mass = s.density * math.pi / 6.0 * d**3
    return MAX_IMPACT_OVERLAP * d * math.sqrt(config.material.normal_stiffness / mass)


def open_dem_run(
    config: Config,
    log_path: Path,
    packing: sp.Packing,
    *,
    friction: float | None = None,
    data_file: Path | None = None,
    restart: Path | None = None,
    comm=None,
    processors: tuple[int, int, int] | None = None,
) -> DemRun:
    """Start LIGGGHTS on a specimen from a data file (new) or a restart file (prepared).

    Sets the material (``friction`` overrides the config's), the time step of Eqs. (25)-(26)
    with LIGGGHTS' ``fix check/timestep/gran`` watching it, the platens at the packing's
    wall positions, plane-strain integration and the contact computes. ``comm`` (mpi4py)
    runs LIGGGHTS on those ranks, on the ``processors`` grid (px, py, pz) if given.
    """
    material = contact_material(config, friction)
    lmp = Liggghts(log_path, comm=comm)
    with contextlib.ExitStack() as on_failure:   # a failed set-up leaves no LIGGGHTS behind
        on_failure.callback(lmp.close)
        run = _set_up_dem_run(config, log_path, packing, material=material, lmp=lmp,
                              data_file=data_file, restart=restart, processors=processors)
        on_failure.pop_all()
    return run


def _set_up_dem_run(
    config: Config,
    log_path: Path,
    packing: sp.Packing,
    *,
    material: ContactMaterial,
    lmp: Liggghts,
    data_file: Path | None,
    restart: Path | None,
    processors: tuple[int, int, int] | None,
) -> DemRun:
    """The body of :func:`open_dem_run` once LIGGGHTS is started."""
    s = config.specimen
    if processors is not None:
        lmp.command("processors " + " ".join(str(int(p)) for p in processors))
    if lmp.ranks > 1:   # keep the atom order: see Liggghts.symmetrise_contact_history
        lmp.command("atom_modify sort 0 0.0")
    if restart is not None:
        with _c_stdout_to_devnull():  # read_restart prints "version 3 8" on the C stdout
            lmp.commands(sp.restart_commands(restart, s.max_diameter))
    else:
        lmp.commands(sp.system_commands(data_file, s.max_diameter))
        lmp.commands([material.pair_style(), "pair_coeff * *"])
    lmp.commands(material_property_commands(material))
    lmp.timestep = config.timestep
    # check/timestep/gran needs a Young's modulus: a nominal E = K^n / d_min (soft_particles
    # lifts LIGGGHTS' 5e6 Pa floor); its Rayleigh/Hertz warnings go to the log.
    modulus = material.normal_stiffness / s.min_diameter
    lmp.commands(
        [
            "soft_particles yes",
            f"fix nominal_E all property/global youngsModulus peratomtype {modulus!r} {modulus!r}",
            "fix nominal_nu all property/global poissonsRatio peratomtype 0.3 0.3",
            "fix timestep_check all check/timestep/gran 1000 0.2 0.2",
        ]
    )
    lmp.commands(sp.integrator_commands())
    platens = Platens(
        lmp,
        packing,
        sp.domain_for(packing),
        material,
        0.5 * (s.min_diameter + s.max_diameter),
        Path(log_path).parent,
    )
    platens.gain = config.biaxial.servo_gain
    platens.max_speed = max_platen_speed(config)
    define_pair_contacts(lmp)
    if restart is not None and lmp.ranks > 1 and material.symmetric_history is not None:
        # the restart's history read under another layout than the one that wrote it
        lmp.symmetrise_contact_history(material.symmetric_history,
                                       Path(log_path).with_suffix(".init.restart"))
    lmp.setup()
    platens.read()
    return DemRun(config, lmp, platens, material)


@contextlib.contextmanager
def _c_stdout_to_devnull():
    """Send file descriptor 1 to /dev/null meanwhile (keeps ``--json`` output clean)."""
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            libc.fflush(None)
            os.dup2(saved, 1)
            os.close(saved)


def equilibrium_reached(row: dict[str, float], run: DemRun) -> bool:
    """The criterion of this module's docstring."""
    s = run.config.specimen
    stress_ok = all(
        abs(run.platens.stress(n, include_external=True) - p.target_stress)
        <= s.stress_tolerance * p.target_stress
        for n, p in run.platens.platens.items()
        if p.mode == "stress"
    )
    return (
        stress_ok
        and row["unbalanced_force_ratio"] < s.force_ratio_tolerance
        and row["kinetic_ratio"] < s.kinetic_ratio_tolerance
    )


def equilibrate(run: DemRun, label: str) -> dict[str, float]:
    """Run control intervals until :func:`equilibrium_reached` or the time cap; return the
    last measures plus ``equilibrium`` (1/0) and ``time`` (s) of this stage."""
    cap = run.config.specimen.max_consolidation_time
    steps = run.config.biaxial.control_steps
    start = run.platens.time
    with tqdm(
        total=cap,
        desc=label,
        unit="s",
        file=sys.stderr,
        leave=False,
        bar_format="{desc}: {percentage:3.0f}% of time cap |{bar}| {postfix}",
    ) as bar:
        while True:
            for _ in range(CHECK_INTERVALS):
                run.platens.advance(steps)
            row, _, _ = run.measure()
            elapsed = run.platens.time - start
            bar.n = min(elapsed, cap)
            bar.set_postfix_str(
                f"force ratio {row['unbalanced_force_ratio']:.1e} "
                f"(max {row['max_unbalanced_force_ratio']:.1e}) "
                f"KE ratio {row['kinetic_ratio']:.1e} p' {row['wall_p']:.3g} Pa"
            )
            done = equilibrium_reached(row, run)
            if done or elapsed >= cap:
                break
    row.update(equilibrium=float(done), time=elapsed)
    if not done:
        print(
            f"warning: {label}: no equilibrium within max_consolidation_time = {cap} s "
            f"(force ratio {row['unbalanced_force_ratio']:.2e}, kinetic ratio "
            f"{row['kinetic_ratio']:.2e})",
            file=sys.stderr,
        )
    return row


def compact(run: DemRun, radii: np.ndarray) -> None:
    """Stage 1: platens in at half the speed cap until the discs of ``radii`` cover
    1 - target_porosity - ``COMPACTION_MARGIN`` of the area or the mean platen stress
    reaches sigma_c (a specimen jammed early; the impacts of the sweep alone reach
    ~0.5 sigma_c); the platens are stopped at the end."""
    platens, s = run.platens, run.config.specimen
    platens.set_velocity(NAMES, 0.5 * platens.max_speed)
    disc_area = float(np.sum(np.pi * radii**2))
    fraction = 1.0 - s.target_porosity - COMPACTION_MARGIN
    while (disc_area / platens.area < fraction
           and np.mean([platens.stress(n) for n in NAMES]) < s.confining_stress):
        platens.advance(run.config.biaxial.control_steps)
    platens.set_velocity(NAMES, 0.0)


def run_prepare(config: Config) -> dict:
    """Prepare the specimen of ``config`` (stages in the module docstring); return a summary.

    Writes ``specimen.h5`` and ``specimen.restart`` into ``[run] output_dir``.
    """
    wall_start = time.perf_counter()
    out = config.run.path
    out.mkdir(parents=True, exist_ok=True)
    s = config.specimen
    packing = sp.loose_packing(s, config.run.seed)
    data_file = sp.write_data_file(
        out / "specimen_loose.data", packing, s.density, sp.domain_for(packing)
    )
    with open_dem_run(config, out / "prepare.log", packing, friction=s.consolidation_friction,
                      data_file=data_file) as run:
        run.set_damping(True)
        compact(run, packing.radii)
        run.platens.set_stress(NAMES, s.confining_stress)
        consolidation = equilibrate(run, f"consolidation (friction {s.consolidation_friction:g})")
        run.set_friction(None)
        final, particles, sigma_p = _final_equilibrium(run)
        restart = out / SPECIMEN_RESTART
        run.lmp.command(f"write_restart {restart}")
        porosity = sp.area_porosity(particles["radii"], run.platens.area)
        compressibility = drained_compressibility(run)
    summary = {
        "mode": "prepare",
        "particles": s.n_particles,
        "porosity": porosity,
        "target_porosity": s.target_porosity,
        "confining_stress": s.confining_stress,
        "width": final["width"],
        "height": final["height"],
        "p_final": final["p"],
        "q_final": final["q"],
        "wall_p": final["wall_p"],
        "stress_agreement_rel": final["stress_agreement_rel"],
        "unbalanced_force_ratio": final["unbalanced_force_ratio"],
        "max_unbalanced_force_ratio": final["max_unbalanced_force_ratio"],
        "kinetic_ratio": final["kinetic_ratio"],
        "overlap_rel": final["overlap_rel"],
        "coordination": final["coordination"],
        "equilibrium": bool(final["equilibrium"]),
        "consolidation_time": consolidation["time"],
        "compressibility_drained": compressibility,
        "timestep": config.timestep,
        "steps": run.platens.steps,
        "liggghts_s": run.platens.liggghts_seconds,
        "wall_clock_s": time.perf_counter() - wall_start,
        "output": str((out / SPECIMEN_H5).resolve()),
        "restart": str(restart.resolve()),
    }
    with ResultFile(out / SPECIMEN_H5, "specimen", config) as h5:
        h5.write_particles({**particles, "stress": sigma_p})
        h5.write_walls(NAMES, [final[f"position_{n}"] for n in NAMES])
        h5.set_attrs(
            porosity=porosity,
            confining_stress=s.confining_stress,
            compressibility_drained=compressibility,
            thickness=s.thickness,
            timestep=config.timestep,
            restart=SPECIMEN_RESTART,
            seed=config.run.seed,
            **{
                k: final[k]
                for k in (
                    "stress_agreement_rel",
                    "unbalanced_force_ratio",
                    "max_unbalanced_force_ratio",
                    "kinetic_ratio",
                    "overlap_rel",
                    "coordination",
                )
            },
        )
        h5.write_summary(summary)
    return summary


def _final_equilibrium(run: DemRun) -> tuple[dict[str, float], dict, np.ndarray]:
    """Equilibrium with the full material; measures plus platen positions and sizes."""
    row = equilibrate(run, "equilibrium (friction restored)")
    measured, particles, sigma_p = run.measure()
    row.update(measured)
    row.update(
        width=run.platens.width,
        height=run.platens.height,
        **{f"position_{n}": p.position for n, p in run.platens.platens.items()},
    )
    return row, particles, sigma_p


def drained_compressibility(run: DemRun) -> float:
    """C_s = (dV/V) / d sigma' (1/Pa) for the isotropic increment of the config (stage 4).

    ``d sigma'`` is the change of the mean platen stress that was reached, not the one asked
    for: equilibrium accepts every platen within 1% of its target, a fifth of a 5%
    increment (on the demo specimen 2.587 Pa were reached for 2.5 asked, which made C_s
    3.5% high)."""
    s = run.config.specimen
    area0 = run.platens.area
    before, _, _ = run.measure()
    increment = s.compressibility_increment_rel * s.confining_stress
    run.platens.set_stress(NAMES, s.confining_stress + increment)
    after = equilibrate(run, "drained increment (C_s)")
    reached = after["wall_p"] - before["wall_p"]
    if reached <= 0.0:
        raise RuntimeError(
            f"the drained increment (C_s) did not raise the mean platen stress ({reached:.3g} "
            f"Pa for {increment:.3g} asked): raise [specimen] max_consolidation_time or "
            "compressibility_increment_rel")
    return (area0 - run.platens.area) / area0 / reached


def load_specimen(config: Config) -> tuple[sp.Packing, Path, dict]:
    """The prepared specimen of ``config``: packing (walls from the HDF5), restart path and
    the specimen file's root attributes.  Raises FileNotFoundError with the fix."""
    path = config.run.path / SPECIMEN_H5
    if not path.is_file():
        raise FileNotFoundError(
            f"no prepared specimen at {path}; run "
            f"'demlbm prepare {config.source or 'CONFIG'}' first"
        )
    result = read_result(path)
    p = result.particles
    packing = sp.Packing(
        ids=p["ids"],
        positions=p["positions"],
        radii=p["radii"],
        walls=tuple(float(w) for w in result.walls),
        thickness=float(result.attrs["thickness"]),
    )
    sp.check_walls(packing, str(path))
    return packing, path.parent / str(result.attrs["restart"]), result.attrs
