"""The paper's contact law (Eqs. 3-8, 25-26, Table 1) in both LIGGGHTS material models.

Material tests check the formulas and the emitted LIGGGHTS input without running
LIGGGHTS; the contact tests run two 1 um spheres in the real library
(``coupler.contact_checks``) for BOTH models, each against the model's analytic value.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from coupler import contact_checks
from coupler.materials import (
    MATERIALS,
    ContactMaterial,
    ContactModel,
    RollingModel,
    critical_period,
    material,
    sphere_mass,
)

MODELS = sorted(MATERIALS)


# --------------------------------------------------------------------------- materials


def test_table1_values_are_the_defaults():
    mat = material()
    assert mat.model == ContactModel.HYSTERETIC
    assert (mat.normal_stiffness, mat.shear_stiffness) == (1.43e-2, 2.86e-3)
    assert (mat.restitution, mat.friction, mat.wall_friction) == (0.1, 0.5, 0.0)
    assert mat.density == 2650.0


def test_walton_braun_unloading_ratio_gives_restitution():
    """e = sqrt(1/E_r) (Eq. 6): Table 1's e = 0.1 means E_r = 100."""
    mat = material("hysteretic")
    assert mat.unloading_ratio == pytest.approx(100.0, rel=1e-12)
    assert mat.restitution_for(1e-16) == mat.restitution_for(1e-14) == 0.1
    assert material("linear").unloading_ratio == 1.0


def test_linear_damping_gives_restitution_of_reference_pair_only():
    """Damped oscillator: e = exp(-pi beta / omega_d) is 0.1 at the reference m_eff and
    depends on m_eff elsewhere (larger pairs are damped more)."""
    mat = material("linear")
    meff = mat.reference_effective_mass
    beta = 0.5 * mat.normal_damping
    omega_d = math.sqrt(mat.normal_stiffness / meff - beta**2)
    assert math.exp(-math.pi * beta / omega_d) == pytest.approx(0.1, rel=1e-12)
    small = 0.5 * mat.mass(0.71e-6)
    large = 0.5 * mat.mass(1.42e-6)
    assert mat.restitution_for(small) > 0.1 > mat.restitution_for(large)


def test_contact_duration_formulas():
    """Undamped linear contact pi sqrt(m/k); hysteretic: quarter periods at K^n and E_r K^n."""
    meff = 0.5 * sphere_mass(1e-6, 2650.0)
    tc = math.pi * math.sqrt(meff / 1.43e-2)
    assert material("hysteretic").contact_duration(meff) == pytest.approx(0.5 * tc * 1.1, rel=1e-12)
    assert material("linear").contact_duration(meff) > tc  # damping lengthens it


def test_critical_period_eqs_25_26():
    """T_min = 2 pi / sqrt(max k / min m); the hysteretic unloading spring is the stiffest."""
    m = sphere_mass(0.71e-6, 2650.0)
    assert critical_period(1.43, m) == pytest.approx(2 * math.pi * math.sqrt(m / 1.43), rel=1e-12)
    assert material("hysteretic").critical_period(0.71e-6) == pytest.approx(
        critical_period(1.43, m)
    )
    assert material("linear").critical_period(0.71e-6) == pytest.approx(critical_period(1.43e-2, m))
    with pytest.raises(ValueError):
        critical_period(0.0, m)


def test_rolling_mapping_epsd2():
    """K^m = k_t R*^2 and a cap mu_r R* |F_n| (Eq. 8 with tan(phi_m) = mu_r R*)."""
    reff = 0.25e-6
    assert material("linear").rolling_stiffness(reff) == pytest.approx(2.86e-3 * reff**2)
    assert material("hysteretic").rolling_stiffness(reff) == pytest.approx(1.43e-2 * reff**2)
    assert material().rolling_moment_limit(-2e-10, reff) == pytest.approx(0.1 * reff * 2e-10)
    assert material(rolling_model="off").rolling_moment_limit(2e-10, reff) == 0.0


@pytest.mark.parametrize("model", MODELS)
def test_commands_define_every_property_the_model_needs(model):
    cmds = "\n".join(material(model).commands())
    needed = {
        "hysteretic": [
            "edinburgh/stiffness",
            "LoadingStiffness",
            "UnloadingStiffness",
            "coefficientAdhesionStiffness",
            "pullOffForce",
            "surfaceEnergy",
            "coefficientRestitution",
            "overlapExponent",
            "adhesionExponent",
        ],
        "linear": ["hooke/stiffness", " kn ", " kt ", " gamman ", " gammat "],
    }[model]
    for name in needed + [
        "coefficientFriction",
        "coefficientRollingFriction",
        "rolling_friction epsd2",
        "peratomtypepair 2",
    ]:
        assert name in cmds, name
    assert "rolling_friction" not in material(model).wall_model()


def test_walls_have_their_own_type_and_no_friction():
    line = next(c for c in material().commands() if "coefficientFriction" in c)
    assert line.endswith("peratomtypepair 2 0.5 0.0 0.0 0.0")


def test_material_is_frozen_and_validated_with_field_names():
    mat = material()
    with pytest.raises(dataclasses.FrozenInstanceError):
        mat.friction = 0.3
    with pytest.raises(ValueError, match="normal_stiffness"):
        ContactMaterial(normal_stiffness=-1.0)
    with pytest.raises(ValueError, match="restitution"):
        ContactMaterial(restitution=1.0)
    with pytest.raises(ValueError, match="model"):
        ContactMaterial(model="hertz")
    with pytest.raises(ValueError, match="wall_type"):
        ContactMaterial(wall_type=1)
    with pytest.raises(TypeError, match="perhaps you meant 'friction'"):
        mat.with_changes(frictoin=0.3)
    with pytest.raises(ValueError, match="perhaps you meant 'linear'"):
        material("lineer")
    assert material("linear", friction=0.3).friction == 0.3
    assert ContactMaterial(rolling_model="epsd3").rolling_model is RollingModel.EPSD3


# --------------------------------------------------------------------------- contacts in LIGGGHTS


def _check(result):
    assert result.passed, (
        result.case,
        result.measured,
        result.reference,
        result.rel_error,
        result.tolerance,
        result.details,
    )
    return result


@pytest.mark.parametrize("model", MODELS)
def test_head_on_collision_restitution_matches_model(model):
    """e within 2% of the model's e (0.1): velocity Verlet at 1000 steps per contact is
    within 0.65% for the dashpot (its O(dt) error), 1e-4 for the hysteretic spring."""
    r = _check(contact_checks.run_restitution(material(model)))
    assert r.tolerance == 0.02


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("diameter,speed", [(0.71e-6, 0.02), (1.42e-6, 0.02), (1e-6, 0.005)])
def test_restitution_across_table1_sizes_and_speeds(model, diameter, speed):
    """Hysteretic: e = 0.1 for every size and speed (Eq. 6).  Linear: the dashpot's e
    follows m_eff (0.71 um pairs rebound more, 1.42 um pairs less), matching the damped
    oscillator within 2%: the reason ``hysteretic`` is the default."""
    mat = material(model)
    r = _check(contact_checks.run_restitution(mat, diameter=diameter, impact_velocity=speed))
    if model == "hysteretic":
        assert r.reference == 0.1
    elif diameter != 1e-6:
        assert abs(r.measured - 0.1) > 0.05


@pytest.mark.parametrize("model", MODELS)
def test_contact_duration_matches_model(model):
    """Contact lasts the model's duration within 1% (10 of 1000 steps cover the step
    quantisation); for the linear dashpot it exceeds pi sqrt(m_eff/K^n), for the
    hysteretic spring it is shorter (fast unloading)."""
    d = contact_checks.run_restitution(material(model)).details
    assert d["contact_duration_rel_error"] < 0.01
    longer = d["contact_duration_s"] > d["contact_duration_undamped_linear_s"]
    assert longer == (model == "linear")


@pytest.mark.parametrize("model", MODELS)
def test_normal_force_is_Kn_times_overlap(model):
    """Loading slope K^n within 1% (a linear law, so round-off in practice)."""
    _check(contact_checks.run_stiffness(material(model)))


@pytest.mark.parametrize("model", MODELS)
def test_unloading_stiffness_is_Er_Kn(model):
    """Eq. (6): unloading at E_r K^n (hysteretic, E_r = 100) or K^n (linear), within 1%."""
    d = contact_checks.run_stiffness(material(model)).details
    assert d["unloading_rel_error"] < 0.01


@pytest.mark.parametrize("model", MODELS)
def test_sliding_force_caps_at_mu_Fn(model):
    """Eq. (7): tangential force capped at mu F_n within 1%, initial slope = the model's K^s."""
    r = _check(contact_checks.run_sliding(material(model)))
    d = r.details
    assert d["tangential_stiffness_N_m"] == pytest.approx(
        d["tangential_stiffness_reference_N_m"], rel=0.01
    )


@pytest.mark.parametrize("model", MODELS)
def test_rolling_moment_caps_at_model_limit(model):
    """Eq. (8): rolling moment capped at mu_r R* F_n within 1%, slope K^m = k_t R*^2."""
    r = _check(contact_checks.run_rolling(material(model)))
    d = r.details
    assert d["rolling_stiffness_N_m_per_rad"] == pytest.approx(
        d["rolling_stiffness_reference"], rel=0.01
    )
    assert d["tangential_force_N"] == 0.0  # rolling without slip


@pytest.mark.parametrize("rolling", ["epsd3", "cdt", "off"])
def test_other_rolling_models_cap_at_their_limit(rolling):
    """epsd3 (spring c K^n mu_r^2 R*^2, dashpot off) and cdt (constant moment) cap at
    mu_r R* F_n within 1%; 'off' gives no moment at all."""
    _check(contact_checks.run_rolling(material("linear", rolling_model=rolling)))


@pytest.mark.parametrize("model", MODELS)
def test_frictionless_wall_exerts_no_tangential_force(model):
    """A sphere slid along a frictionless platen: |F_t| / F_n < 1e-9, F_n = K^n delta within 1%."""
    r = _check(contact_checks.run_wall_friction(material(model)))
    assert r.details["normal_force_rel_error"] < 0.01


def test_cases_for_the_cli_run_in_reduced_form():
    """Every CLI case runs with reduced=True and returns a passing, serialisable result."""
    for name, case in contact_checks.CASES.items():
        result = case(reduced=True)
        assert result.case == name
        assert result.passed, result.to_dict()
        assert isinstance(result.to_dict(), dict)


@pytest.mark.parametrize("model", MODELS)
def test_liggghts_input_templates_are_current(model):
    """liggghts_inputs/materials_<model>.in is what the dataclass emits (regenerate with
    coupler.materials.write_input_template(model, 'liggghts_inputs'))."""
    from pathlib import Path

    from coupler.materials import input_template

    path = Path(__file__).resolve().parents[2] / "liggghts_inputs" / f"materials_{model}.in"
    assert path.read_text() == input_template(model)
