"""Two-particle checks of the contact law in the real LIGGGHTS (paper Eqs. 6-8).

Each check builds a tiny LIGGGHTS system through :class:`coupler.liggghts.Liggghts`
(SI units, ``atom_style granular``, ``newton off``, ``communicate single vel yes``,
1 um spheres as in Table 1, density from the material), runs it with a log in a
temporary directory and returns a :class:`lbm.validation.result.ValidationResult`
comparing what LIGGGHTS did with the model's analytic value:

``restitution``   head-on collision: e against the model's e (2%); the contact
                  duration goes in ``details`` (against the model's and pi sqrt(m_eff/K^n)).
``stiffness``     normal force against overlap: loading slope against K^n (1%);
                  the unloading slope (E_r K^n, Eq. 6) goes in ``details``.
``sliding``       a kinematically sheared contact: the tangential force caps at
                  mu F_n (1%); the initial slope (K^s) goes in ``details``.
``rolling``       a contact rolled without slip: the rolling moment caps at
                  mu_r R* F_n (1%); the initial slope (K^m) goes in ``details``.
``wall_friction`` a particle pressed on and slid along a frictionless mesh wall:
                  no tangential force (|F_t| / F_n below 1e-9).

The kinematic checks (stiffness, sliding, rolling, wall) run without a time
integrator: positions stay put while LIGGGHTS integrates the contact history from
the prescribed velocities, so the force law is seen free of dynamics.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from coupler.liggghts import Liggghts, write_platen_stl
from coupler.materials import ContactMaterial, ContactModel, RollingModel
from coupler.materials import material as named_material

DIAMETER = 1.0e-6
"""Sphere diameter (m) of the checks: Table 1's grains are 0.71-1.42 um."""


def _result(
    case, measured, reference, tolerance, parameters, details, absolute=False, conditions=None
):
    """A ValidationResult; ``passed`` also needs every entry of ``conditions`` (stored in
    ``details['conditions']``); ``absolute`` makes rel_error an absolute difference."""
    from lbm.validation.result import ValidationResult

    if absolute or reference == 0:
        rel_error = abs(measured - reference)
        details = {"metric": "absolute difference", **details}  # a case may name it better
    else:
        rel_error = abs(measured - reference) / abs(reference)
    conditions = {k: bool(v) for k, v in (conditions or {}).items()}
    if conditions:
        details = {**details, "conditions": conditions}
    passed = bool(rel_error <= tolerance) and all(conditions.values())
    return ValidationResult(
        case=case,
        measured=float(measured),
        reference=float(reference),
        rel_error=float(rel_error),
        tolerance=float(tolerance),
        passed=passed,
        parameters=parameters,
        details=details,
    )


def _reduced(reduced: bool) -> bool:
    from lbm.validation.result import reduced_from_env

    return reduced_from_env(reduced)


def _material(material) -> ContactMaterial:
    if material is None:
        return named_material()
    if isinstance(material, str):
        return named_material(material)
    if not isinstance(material, ContactMaterial):
        raise TypeError(
            f"material must be a ContactMaterial or a model name, got {type(material).__name__}"
        )
    return material


def _parameters(mat: ContactMaterial, **extra) -> dict:
    return {
        "model": mat.model.value,
        "rolling_model": mat.rolling_model.value,
        "diameter_m": DIAMETER,
        "density_kg_m3": mat.density,
        **extra,
    }


@contextmanager
def _system(
    mat: ContactMaterial, name: str, log_dir=None, half_box=(4e-6, 4e-6, 4e-6), boundary="f f f"
):
    """A LIGGGHTS instance with an empty box and the material's commands sent."""
    tmp = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp(prefix="demlbm_contact_"))
    hx, hy, hz = half_box
    lmp = Liggghts(tmp / f"{name}.log")
    try:
        lmp.commands(
            [
                "units si",
                "atom_style granular",
                "atom_modify map array",
                "atom_modify sort 0 0.0",
                f"boundary {boundary}",
                "newton off",
                "communicate single vel yes",
                f"region box block {-hx!r} {hx!r} {-hy!r} {hy!r} {-hz!r} {hz!r} units box",
                f"create_box {mat.ntypes} box",
                f"neighbor {0.2 * DIAMETER!r} bin",
                "neigh_modify delay 0",
                *mat.commands(),
            ]
        )
        yield lmp
    finally:
        lmp.close()
    if log_dir is None:
        shutil.rmtree(tmp, ignore_errors=True)


def _add_sphere(lmp: Liggghts, mat: ContactMaterial, x: float, y: float = 0.0) -> None:
    lmp.commands([f"create_atoms {mat.particle_type} single {x!r} {y!r} 0.0 units box"])


def _set_spheres(lmp: Liggghts, mat: ContactMaterial, diameter: float = DIAMETER) -> None:
    lmp.commands(
        [
            f"set atom * diameter {diameter!r} density {mat.density!r}",
            "velocity all set 0.0 0.0 0.0 units box",
        ]
    )


# --------------------------------------------------------------------------- restitution


def run_restitution(
    material=None,
    reduced: bool = False,
    log_dir=None,
    diameter: float = DIAMETER,
    impact_velocity: float = 0.02,
):
    """Head-on collision of two equal spheres; e = -(relative velocity after / before).

    ``diameter`` (m) of both spheres, ``impact_velocity`` (m/s) their closing speed.
    Reference: the model's e for this m_eff (``hysteretic``: sqrt(1/E_r), Eq. 6, for
    any size and speed; ``linear``: the damped oscillator, exact for the reference pair
    only).  Tolerance 2%: LIGGGHTS' velocity Verlet feeds the dashpot a half-step-old
    velocity, an O(dt) error that also depends on where in a step the contact starts:
    seen 0.2-0.65% at 1000 steps per contact, 0.5-1.6% at 400 (reduced); the hysteretic
    spring is exact to 1e-4.
    """
    mat = _material(material)
    reduced = _reduced(reduced)
    radius, v0 = 0.5 * diameter, 0.5 * impact_velocity
    meff = 0.5 * mat.mass(diameter)
    t_model = mat.contact_duration(meff)
    undamped = math.pi * math.sqrt(meff / mat.normal_stiffness)
    steps_per_contact = 400 if reduced else 1000
    dt = (t_model if math.isfinite(t_model) else undamped) / steps_per_contact
    with _system(mat, "restitution", log_dir) as lmp:
        gap = 5.5 * v0 * dt  # they touch after 5.5 steps
        _add_sphere(lmp, mat, -radius - gap)
        _add_sphere(lmp, mat, radius + gap)
        _set_spheres(lmp, mat, diameter)
        lmp.commands(
            [f"set atom 1 vx {v0!r}", f"set atom 2 vx {-v0!r}", "fix integrate all nve/sphere"]
        )
        lmp.timestep = dt
        lmp.setup()
        order = np.argsort(lmp.ids())
        v_before = lmp.velocities()[order, 0].copy()
        in_contact, max_overlap, started, separated = 0, 0.0, False, False
        for _ in range(10 * steps_per_contact):
            lmp.run(1)
            f = lmp.forces()[:, 0]
            if np.any(f != 0.0):
                started = True
                in_contact += 1
                x = lmp.positions()[order, 0]
                max_overlap = max(max_overlap, diameter - (x[1] - x[0]))
            elif started:
                separated = True
                break
        order = np.argsort(lmp.ids())
        v_after = lmp.velocities()[order, 0].copy()
        log = str(lmp.log_path)
    e = (v_after[1] - v_after[0]) / (v_before[0] - v_before[1])
    duration = in_contact * dt
    if math.isfinite(t_model):
        duration_error = abs(duration - t_model) / t_model if separated else 1.0
    else:  # overdamped dashpot: the model says they never separate
        duration_error = 0.0 if not separated else 1.0
        t_model = None
    return _result(
        "restitution",
        e,
        mat.restitution_for(meff),
        0.02,
        _parameters(mat, diameter_m=diameter, impact_velocity_m_s=2 * v0, timestep_s=dt),
        {
            "contact_duration_s": duration,
            "contact_duration_model_s": t_model,
            "contact_duration_rel_error": duration_error,
            "contact_duration_undamped_linear_s": undamped,
            "max_overlap_m": max_overlap,
            "steps_in_contact": in_contact,
            "separated": separated,
            "log": log,
        },
        conditions={"contact_duration_within_2pct": duration_error <= 0.02},
    )


# --------------------------------------------------------------------------- stiffness


def run_stiffness(material=None, reduced: bool = False, log_dir=None):
    """Normal force against overlap, loading then unloading, no time integration.

    Reference: K^n (Table 1) for the loading slope; tolerance 1% (the law is linear,
    so LIGGGHTS should hit it to round-off).  The unloading slope should be E_r K^n
    (``hysteretic``, Eq. 6) or K^n (``linear``).
    """
    mat = _material(material)
    reduced = _reduced(reduced)
    radius = 0.5 * DIAMETER
    n = 3 if reduced else 6
    d0 = 0.002 * DIAMETER
    loading = d0 * np.arange(1, n + 1)
    unloading = loading[-1] - d0 * 0.005 * np.arange(1, n + 1)  # stays on the unloading line
    forces_load, forces_unload = [], []
    with _system(mat, "stiffness", log_dir) as lmp:
        _add_sphere(lmp, mat, 0.0)
        _add_sphere(lmp, mat, DIAMETER + 0.01 * radius)
        _set_spheres(lmp, mat)
        lmp.timestep = 1e-10
        lmp.setup()
        for overlaps, out in ((loading, forces_load), (unloading, forces_unload)):
            for delta in overlaps:
                order = np.argsort(lmp.ids())
                lmp.positions()[order[1], 0] = DIAMETER - delta
                lmp.run(1)
                order = np.argsort(lmp.ids())
                out.append(-lmp.forces()[order[0], 0])  # repulsion pushes sphere 1 to -x
        log = str(lmp.log_path)
    k_load = np.polyfit(loading, forces_load, 1)[0]
    k_unload = np.polyfit(unloading, forces_unload, 1)[0]
    k_unload_ref = mat.normal_stiffness * mat.unloading_ratio
    unload_error = abs(k_unload - k_unload_ref) / k_unload_ref
    return _result(
        "stiffness",
        k_load,
        mat.normal_stiffness,
        0.01,
        _parameters(mat, overlaps_m=loading.tolist()),
        {
            "loading_forces_N": forces_load,
            "unloading_stiffness_N_m": k_unload,
            "unloading_stiffness_reference_N_m": k_unload_ref,
            "unloading_rel_error": unload_error,
            "log": log,
        },
        conditions={"unloading_stiffness_within_1pct": unload_error <= 0.01},
    )


# --------------------------------------------------------------------------- sliding


def run_sliding(material=None, reduced: bool = False, log_dir=None):
    """A contact at fixed overlap sheared at constant relative velocity.

    The tangential spring K^s u t must cap at mu F_n (Eq. 7).  Tolerance 1%: the
    Coulomb cap is applied exactly by LIGGGHTS, so only round-off remains.
    """
    mat = _material(material)
    reduced = _reduced(reduced)
    delta = 0.005 * DIAMETER
    fn = mat.normal_stiffness * delta
    cap = mat.friction * fn
    kt = mat.effective_shear_stiffness
    dt = 1e-10
    steps_to_cap = 25 if reduced else 100
    u = cap / (kt * steps_to_cap * dt)
    ft = []
    with _system(mat, "sliding", log_dir) as lmp:
        _add_sphere(lmp, mat, 0.0)
        _add_sphere(lmp, mat, DIAMETER - delta)
        _set_spheres(lmp, mat)
        order = np.argsort(lmp.ids())
        lmp.velocities()[order[1], 1] = u  # no integrator: it slides, positions stay
        lmp.timestep = dt
        lmp.setup()
        for _ in range(3 * steps_to_cap):
            lmp.run(1)
            order = np.argsort(lmp.ids())
            ft.append(lmp.forces()[order[0], 1])  # friction drags sphere 1 along +y
        fn_measured = -lmp.forces()[order[0], 0]
        log = str(lmp.log_path)
    ft = np.array(ft)
    k = steps_to_cap // 4
    slope = np.polyfit(u * dt * np.arange(1, k + 1), ft[:k], 1)[0]
    plateau = float(np.mean(ft[-steps_to_cap // 2 :]))
    return _result(
        "sliding",
        plateau,
        cap,
        0.01,
        _parameters(mat, normal_overlap_m=delta, sliding_velocity_m_s=u, timestep_s=dt),
        {
            "normal_force_N": fn_measured,
            "normal_force_reference_N": fn,
            "tangential_stiffness_N_m": slope,
            "tangential_stiffness_reference_N_m": kt,
            "tangential_stiffness_paper_N_m": mat.shear_stiffness,
            "friction_ratio": plateau / fn_measured,
            "log": log,
        },
        conditions={"tangential_stiffness_within_1pct": abs(slope - kt) <= 0.01 * kt},
    )


# --------------------------------------------------------------------------- rolling


def run_rolling(material=None, reduced: bool = False, log_dir=None):
    """A contact at fixed overlap rolled without slip (omega_1 = -omega_2).

    The rolling moment K^m dtheta must cap at mu_r R* F_n (Eq. 8 mapping in
    ``coupler.materials``).  Tolerance 1%: the cap is applied exactly by LIGGGHTS.
    """
    mat = _material(material)
    reduced = _reduced(reduced)
    delta = 0.005 * DIAMETER
    reff = 0.25 * DIAMETER
    fn = mat.normal_stiffness * delta
    cap = mat.rolling_moment_limit(fn, reff)
    kr = mat.rolling_stiffness(reff)
    dt = 1e-10
    steps_to_cap = 25 if reduced else 100
    omega = cap / (kr * 2 * steps_to_cap * dt) if kr > 0 else 1.0e3
    moments = []
    with _system(mat, "rolling", log_dir) as lmp:
        _add_sphere(lmp, mat, 0.0)
        _add_sphere(lmp, mat, DIAMETER - delta)
        _set_spheres(lmp, mat)
        order = np.argsort(lmp.ids())
        lmp.angular_velocities()[order[0], 2] = omega
        lmp.angular_velocities()[order[1], 2] = -omega
        lmp.timestep = dt
        lmp.setup()
        for _ in range(3 * steps_to_cap):
            lmp.run(1)
            order = np.argsort(lmp.ids())
            moments.append(-lmp.torques()[order[0], 2])  # resists the rotation of sphere 1
        tangential = lmp.forces()[order[0], 1]
        log = str(lmp.log_path)
    moments = np.array(moments)
    k = max(steps_to_cap // 4, 2)
    slope = np.polyfit(2 * omega * dt * np.arange(1, k + 1), moments[:k], 1)[0]
    plateau = float(np.mean(moments[-steps_to_cap // 2 :]))
    return _result(
        "rolling",
        plateau,
        cap,
        0.01,
        _parameters(
            mat,
            normal_overlap_m=delta,
            effective_radius_m=reff,
            relative_angular_velocity_rad_s=2 * omega,
            timestep_s=dt,
        ),
        {
            "rolling_stiffness_N_m_per_rad": slope,
            "rolling_stiffness_reference": kr,
            "tangential_force_N": tangential,
            "rolling_friction": mat.rolling_friction,
            "log": log,
        },
        absolute=(cap == 0),
        conditions={"rolling_stiffness_within_1pct": kr == 0 or abs(slope - kr) <= 0.01 * kr},
    )


# --------------------------------------------------------------------------- frictionless wall


def run_wall_friction(material=None, reduced: bool = False, log_dir=None):
    """A sphere pressed onto a frictionless mesh platen (own atom type) and slid along it.

    Reference: no tangential force; measured |F_t| / F_n, tolerance 1e-9 (the wall
    pair has friction exactly 0).  The normal force against K^n delta goes in ``details``.
    The platen spans the periodic z extent, as the project's platens do.
    """
    mat = _material(material)
    reduced = _reduced(reduced)
    radius = 0.5 * DIAMETER
    delta = 0.005 * DIAMETER
    half_y = 61e-6  # LIGGGHTS wants a mesh spanning >= 1e-4 m, and the box must hold it
    steps = 50 if reduced else 200
    ft, fn = [], []
    tmp = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp(prefix="demlbm_wall_"))
    with _system(mat, "wall_friction", tmp, half_box=(4e-6, half_y, 2e-6), boundary="f f p") as lmp:
        stl = write_platen_stl(
            tmp / "platen.stl", "x", radius - delta, (-60e-6, 60e-6), (-2e-6, 2e-6)
        )
        lmp.add_mesh_wall("platen", stl, mat)
        _add_sphere(lmp, mat, 0.0)
        _set_spheres(lmp, mat)
        lmp.velocities()[0, 1] = 0.05
        lmp.timestep = 1e-10
        lmp.setup()
        for _ in range(steps):
            lmp.run(1)
            f = lmp.forces()[0]
            fn.append(-f[0])
            ft.append(math.hypot(f[1], f[2]))
        wall_force, _ = lmp.wall_force("platen")
        log = str(lmp.log_path)
    if log_dir is None:
        shutil.rmtree(tmp, ignore_errors=True)
    fn_ref = mat.normal_stiffness * delta
    ratio = max(ft) / fn[-1]
    return _result(
        "wall_friction",
        ratio,
        0.0,
        1e-9,
        _parameters(
            mat, normal_overlap_m=delta, sliding_velocity_m_s=0.05, wall_friction=mat.wall_friction
        ),
        {
            "metric": "max |F_t| / F_n",
            "normal_force_N": fn[-1],
            "normal_force_reference_N": fn_ref,
            "normal_force_rel_error": abs(fn[-1] - fn_ref) / fn_ref,
            "max_tangential_force_N": max(ft),
            "wall_force_N": wall_force.tolist(),
            "log": log,
        },
        absolute=True,
        conditions={"normal_force_within_1pct": abs(fn[-1] - fn_ref) <= 0.01 * fn_ref},
    )


CASES = {
    "restitution": run_restitution,
    "stiffness": run_stiffness,
    "sliding": run_sliding,
    "rolling": run_rolling,
    "wall_friction": run_wall_friction,
}
"""Contact checks by name for ``demlbm validate`` (default material model)."""

__all__ = [
    "CASES",
    "DIAMETER",
    "run_restitution",
    "run_stiffness",
    "run_sliding",
    "run_rolling",
    "run_wall_friction",
    "ContactModel",
    "RollingModel",
]
