"""Pure logic of the coupling: the DEM/LBM time-step plan (Section 2.3) and Skempton's B."""

import math

import numpy as np
import pytest

from coupler.coupling import StepTimer, TimeStepPlan
from coupler.skempton import lattice_fluid_fraction, skempton_b, slab_porosity


@pytest.mark.parametrize("lbm_dt, dem_max, substeps", [
    (2.25e-9, 1.17e-8, 1),      # Table 1 at tau = 1: the LBM step is the smaller one
    (1.0e-7, 1.0e-8, 10),       # exact multiple
    (1.0e-7, 0.3e-7, 4),        # 3.33 -> 4 substeps
])
def test_time_step_plan_uses_integer_substeps_not_above_safe_step(lbm_dt, dem_max, substeps):
    plan = TimeStepPlan.plan(lbm_dt, dem_max)
    assert plan.substeps == substeps
    assert plan.dem_dt <= dem_max * (1 + 1e-12)
    assert math.isclose(plan.dem_dt * plan.substeps, lbm_dt, rel_tol=1e-15)


def test_time_step_plan_rejects_non_positive_steps():
    with pytest.raises(ValueError, match="positive"):
        TimeStepPlan.plan(0.0, 1e-8)


def test_step_rate_is_unknown_before_the_first_step_then_steps_over_seconds():
    """The progress bar's rate: none before any step is timed (it once showed 1e12 steps/s),
    then steps per second of wall clock, exactly."""
    timer = StepTimer()
    assert timer.steps_per_second() is None
    timer.steps, timer.total = 10, 2.0
    assert timer.steps_per_second() == 5.0


def test_skempton_b_matches_paper_table2_theory_column():
    """The paper's theory column (Table 2) is Skempton's B with n = 0.15 and one C_s.

    Inverting each row for C_s gives 6.0e-5 to 7.2e-5 1/Pa (the first row is 0.998 only
    to its 3 digits); C_s = 6.3e-5 1/Pa reproduces all five rows within 1e-3, about the
    paper's rounding."""
    c_s = 6.3e-5
    paper = {9.65e-7: 0.998, 2.70e-6: 0.994, 7.39e-6: 0.982, 1.50e-5: 0.965, 2.40e-5: 0.946}
    for beta, b in paper.items():
        assert skempton_b(0.15, beta, c_s) == pytest.approx(b, abs=1e-3)


def test_skempton_b_tends_to_one_for_incompressible_fluid():
    assert skempton_b(0.3, 1e-15, 1e-4) == pytest.approx(1.0, abs=1e-10)


def test_slab_porosity_of_one_sphere_in_its_cube():
    """A sphere of radius a in a cube of side 2a leaves 1 - pi/6 of it to the fluid."""
    a = 1e-6
    assert slab_porosity(np.array([a]), (2 * a) ** 2, 2 * a) == pytest.approx(1 - np.pi / 6)


def test_lattice_fluid_fraction_counts_cells_by_their_density_change():
    """Half the cells covered; covered cells compress half as much -> fraction 0.75."""
    before = np.ones((2, 2, 2))
    solid = np.zeros((2, 2, 2))
    solid[0] = 1.0
    after = before + np.where(solid > 0, 0.5e-3, 1e-3)
    assert lattice_fluid_fraction(before, after, solid) == pytest.approx(0.75)


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.25, 0.7)])
@pytest.mark.parametrize("axial_strain", [0.0, 0.002, 0.01, 0.1234])
def test_lattice_nodes_sit_at_the_same_place_in_the_specimen_for_any_final_strain(
        axial_strain, offset):
    # a whole number of cells plus [fluid] grid_offset from the left platen to the lattice's
    # lower corner, and room for the side platens' travel at constant area: x1 - x0 grows
    # to width / (1 - strain)
    from coupler.config import config_from_dict
    from coupler.fluid import BEHIND_PLATEN_CELLS, lattice_box

    config = config_from_dict({"fluid": {"grid_offset": list(offset)}})
    dx = config.fluid.dx
    walls = (0.37e-6, 10.51e-6, 0.12e-6, 11.03e-6)
    (nx, ny, nz), (ox, oy, oz) = lattice_box(config, walls, axial_strain)
    cells_left = (walls[0] - ox) / dx - offset[0]
    assert cells_left == pytest.approx(round(cells_left), abs=1e-6)
    assert (walls[2] - oy) / dx == pytest.approx(BEHIND_PLATEN_CELLS + offset[1], abs=1e-6)
    spread = 0.5 * (walls[1] - walls[0]) * (1.0 / (1.0 - axial_strain) - 1.0)
    assert ox <= walls[0] - spread - BEHIND_PLATEN_CELLS * dx + 1e-6 * dx
    assert ox + nx * dx >= walls[1] + spread + BEHIND_PLATEN_CELLS * dx - 1e-6 * dx
    assert cells_left < BEHIND_PLATEN_CELLS + spread / dx + 1.0 + 1e-6
    assert oz == 0.0 and oy + ny * dx >= walls[3] + BEHIND_PLATEN_CELLS * dx - 1e-6 * dx


@pytest.mark.parametrize("distance, warned", [(0.0, False), (1e-2, False), (0.02, True)])
def test_a_remap_distance_beyond_the_measured_ones_is_warned_about(distance, warned):
    """``check_parameters`` warns, naming the key, when ``[coupling] remap_distance``
    exceeds 1e-2 cells, the largest distance whose effect on a coupled run was measured."""
    from coupler.config import config_from_dict
    from coupler.fluid import check_parameters, fluid_units

    config = config_from_dict({"coupling": {"remap_distance": distance}})
    notes = check_parameters(config, fluid_units(config), config.timestep, 1e-6)
    assert any("[coupling] remap_distance" in n for n in notes) == warned


@pytest.mark.parametrize("tau", [0.6, 1.5])
def test_the_under_resolution_warning_names_the_runs_tau(tau):
    """Table 1's dx gives 5.77 cells per smallest diameter: ``check_parameters`` warns that
    the drag is under-resolved and names this run's tau, on which that error depends
    (6.5% low at tau 0.6, 49% at tau 1.5, docs/lbm.md)."""
    from coupler.config import config_from_dict
    from coupler.fluid import check_parameters, fluid_units

    config = config_from_dict({"fluid": {"tau": tau}})
    notes = check_parameters(config, fluid_units(config), config.timestep, 1e-6)
    (note,) = [n for n in notes if "cells per smallest diameter" in n]
    assert f"this run: {tau:.3f}" in note
