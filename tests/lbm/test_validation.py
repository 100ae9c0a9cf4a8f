"""Validation cases (lbm.validation): the physics they prove, reduced for CI.

The full sizes are marked slow; CI runs them with DEMLBM_REDUCED=1 (reduced sizes).
"""

import json

import pytest

from lbm.validation import CASES, ValidationResult
from lbm.validation.drag import MAX_BOX_CELLS, box_cells, run_drag
from lbm.validation.momentum import run_momentum
from lbm.validation.taylor_green import run_taylor_green
from lbm.validation.torque import run_torque


def test_all_cases_are_registered_for_the_cli():
    assert set(CASES) == {"poiseuille", "couette", "taylor-green", "drag", "torque",
                          "compression", "momentum"}


def test_result_serialises_to_plain_json():
    r = run_momentum(reduced=True)
    assert isinstance(r, ValidationResult)
    text = json.dumps(r.to_dict())
    assert json.loads(text)["case"] == "momentum"


@pytest.mark.parametrize("precision", ["fp64", "fp32"])
def test_taylor_green_decays_at_two_nu_k_squared(precision):
    # validation.md: ~1% is fair at 64 cells per wavelength (measured 0.03%)
    r = run_taylor_green(reduced=True, precision=precision)
    assert r.rel_error < 0.01


def test_free_sphere_and_fluid_conserve_momentum():
    # PSM force = -(fluid momentum change) per step and the platens' impulse is booked,
    # so only round-off remains (measured 4e-15; 1e-9 allows long accumulations)
    r = run_momentum(reduced=True)
    assert r.passed, r.details


def test_drag_on_sphere_array_at_6_cells_per_diameter_within_10_percent():
    # Zick & Homsy phi = 0.125; 6 cells per diameter measured 6.5% low at tau = 0.6
    r = run_drag(reduced=True, solid_fraction=0.125, cells_per_diameter=6)
    assert r.rel_error < 0.10


@pytest.mark.parametrize("cells, message", [
    (0, "must be a positive finite number"), (-2, "must be a positive finite number"),
    (float("nan"), "must be a positive finite number"),
    (float("inf"), "must be a positive finite number"),
    (1e9, r"makes a box of \d+\^3 cells at solid_fraction 0.125; this case runs boxes "
          r"of 3\^3 to 256\^3"),
    (1.0, r"makes a box of 2\^3 cells"),
])
def test_drag_refuses_cells_per_diameter_it_cannot_run_naming_it(cells, message):
    # before: a 0-cell box, "negative dimensions", NaN/inf to int; now one clear message
    with pytest.raises(ValueError, match=message):
        run_drag(reduced=True, solid_fraction=0.125, cells_per_diameter=cells)


@pytest.mark.parametrize("phi", [0.0, -0.125, 0.3, 0.6, float("nan"), float("inf")])
def test_drag_refuses_solid_fractions_without_a_reference_value(phi):
    with pytest.raises(ValueError, match="solid_fraction must be one of"):
        run_drag(reduced=True, solid_fraction=phi)


def test_drag_box_is_at_most_max_box_cells():
    assert box_cells(0.125, 159.1) == MAX_BOX_CELLS < box_cells(0.125, 159.2)
    with pytest.raises(ValueError, match=r"box of 257\^3 cells"):
        run_drag(reduced=True, solid_fraction=0.125, cells_per_diameter=159.2)


def test_torque_on_rotating_sphere_matches_periodic_rotlet_correction():
    # 8 pi mu a^3 Omega / (1 - phi); a = 4 cells: measured 1.2%, tolerance 5% as for drag
    r = run_torque(reduced=True)
    assert r.rel_error < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("phi", [0.064, 0.125, 0.216])
def test_drag_on_sphere_array_at_12_cells_per_diameter_within_5_percent(phi):
    # measured 0.35%, 0.42%, 1.6% (tau 0.6); reduced runs use 8 cells (10% tolerance)
    r = run_drag(solid_fraction=phi)
    assert r.passed, r.to_dict()


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
def test_every_validation_case_passes(case):
    r = CASES[case]()
    assert r.passed, r.to_dict()


def test_compression_conserves_mass_in_the_two_grid_scheme_too():
    """The case of ``demlbm validate compression`` (in place by default) on the pull scheme
    that MPI runs use: mass to 1e-6, pressure rise within 2% of (V0/V - 1)/beta."""
    from lbm.validation.compression import run_compression

    r = run_compression(reduced=True, scheme="pull")
    assert r.passed, r.to_dict()
