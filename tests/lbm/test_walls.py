"""Platens: channel flows, undrained compression, node covering, corners, wall force."""

import numpy as np
import pytest

from lbm.inplace_walls import in_plane_offsets, perimeter_links
from lbm.lattice import OPP, E
from lbm.solver import FluidSolver, PlatenState
from lbm.units import UnitConverter
from lbm.validation import run_compression, run_couette, run_poiseuille
from lbm.walls import fluid_rectangle, perimeter_cells, pore_reference

UNITS = UnitConverter.from_tau(dx=0.123e-6, nu=1.12e-6, rho=1000.0, tau=1.0)


def test_poiseuille_profile_is_second_order_with_halfway_bounce_back():
    # He et al. 1997: halfway bounce-back is second order; tau 0.8 is not the magic value
    r = run_poiseuille(reduced=True)
    assert r.details["l2_error_32"] < 0.01
    assert 1.8 <= r.measured <= 2.2


def test_couette_profile_is_linear_with_moving_wall():
    # moving-wall bounce-back is exact for the linear profile: only the transient remains,
    # decayed to exp(-20) ~ 2e-9; 1e-6 leaves room for round-off
    r = run_couette(reduced=True)
    assert r.measured < 1e-6


def test_compression_conserves_mass_and_raises_pressure_by_volume_over_beta():
    r = run_compression(reduced=True)
    assert r.details["mass_rel_change"] < 1e-6
    assert r.details["mass_rel_change_rho_mean_times_volume"] < 1e-6
    assert r.rel_error < 0.02
    # the force on a platen over its area is the same pore pressure (2%)
    assert abs(r.details["xmin_wall_pressure_pa"] / r.measured - 1) < 0.02


def test_platens_crossing_cells_keep_the_fluid_mass():
    # 8% compression moves each platen across cell centres: covered cells are removed
    # and their mass booked, so the booked mass is conserved to round-off (1e-12); the
    # mean density follows V0/V within 0.5% of the rise (acoustic waves not averaged)
    solver = FluidSolver((20, 18, 3), UNITS, walls=True)
    dx = UNITS.dx
    solver.set_platens(PlatenState(position=np.array([1.3, 18.6, 1.45, 16.8]) * dx,
                                   velocity=np.zeros(4)))
    m0 = solver.fluid_mass_lu()
    v0 = solver.pore_volume_si()
    rect0 = solver.fluid_cells()
    v = UNITS.velocity_to_si(2e-3) * np.array([1.0, -1.0, 1.0, -1.0])
    solver.set_platens(PlatenState(position=solver.platen_positions_si(), velocity=v))
    solver.step(200)
    assert solver.fluid_cells() != rect0
    solver.set_platens(PlatenState(position=solver.platen_positions_si(), velocity=np.zeros(4)))
    solver.step(300)
    assert abs(solver.fluid_mass_lu() / m0 - 1) < 1e-12
    rise = solver.density_lu()[solver.fluid_cells()].mean() - 1
    assert rise == pytest.approx(v0 / solver.pore_volume_si() - 1, rel=5e-3)


def test_corner_cells_see_both_platens():
    # x-min and y-min moving in: the corner cell receives the mass of both platens,
    # so the mass books stay exact and the flow stays symmetric about the diagonal
    n = 16
    solver = FluidSolver((n, n, 3), UNITS, walls=True)
    dx = UNITS.dx
    solver.set_platens(PlatenState(position=np.array([1.2, n - 1.2, 1.2, n - 1.2]) * dx,
                                   velocity=UNITS.velocity_to_si(1e-3) * np.array([1, 0, 1, 0])))
    solver.step(50)
    rho = solver.density_lu()[1]
    np.testing.assert_allclose(rho, rho.T, rtol=0, atol=1e-13)


def test_fluid_rectangle_rejects_platens_at_the_box_edge():
    with pytest.raises(ValueError, match="platens"):
        fluid_rectangle([-0.3, 10.0, 2.0, 8.0], (12, 12, 3))
    with pytest.raises(ValueError, match="fewer than two fluid cells"):
        fluid_rectangle([5.1, 5.9, 2.0, 8.0], (12, 12, 3))


def test_a_box_too_small_for_platens_is_refused_at_construction():
    with pytest.raises(ValueError, match="platens along x need at least 4 cells"):
        FluidSolver((3, 8, 4), UNITS)
    FluidSolver((3, 8, 4), UNITS, walls="y")


def test_closing_platens_stop_the_step_before_it_changes_the_lattice():
    """Platens that would leave fewer than two fluid cells raise before the step: the
    populations, the step count and the platens are those before it (the error used to come
    after the kernels had stepped the populations)."""
    dx = UNITS.dx
    s = FluidSolver((16, 12, 4), UNITS)
    s.set_platens(PlatenState(position=np.array([5.55, 9.45, 1.2, 10.8]) * dx,
                              velocity=UNITS.velocity_to_si(np.array([0.1, -0.1, 0.0, 0.0]))))
    with pytest.raises(ValueError, match="fewer than two fluid cells"):
        for _ in range(20):
            before, count, where = s.state()["f"], s.step_count, s.platen_positions_si()
            s.step(1)
    assert count == 9                              # 1.0 - 2 x 0.1 x 9 cells of fluid left
    np.testing.assert_array_equal(s.state()["f"], before)
    assert s.step_count == count
    np.testing.assert_array_equal(s.platen_positions_si(), where)


def test_a_platen_faster_than_the_mach_limit_is_refused():
    s = FluidSolver((16, 12, 4), UNITS, mach_limit=0.1)
    fast = np.array([0.06, 0.0, 0.0, 0.0])          # cells per step; the limit is 0.1 c_s
    with pytest.raises(ValueError, match="0.06 cells per step, above the fluid's limit"):
        s.set_platens(PlatenState(position=np.array([1.2, 14.8, 1.2, 10.8]) * UNITS.dx,
                                  velocity=UNITS.velocity_to_si(fast)))
    s.set_platens(PlatenState(position=np.array([1.2, 14.8, 1.2, 10.8]) * UNITS.dx,
                              velocity=UNITS.velocity_to_si(fast / 2)))


@pytest.mark.parametrize("precision", ["fp64", "fp32"])
def test_refilled_cells_are_booked_as_stored(precision):
    """Platens moved out by two cells refill 2 columns and 2 rows: the fluid mass is kept
    to fp64 rounding (1e-14 relative) in both precisions; in fp32 the books had taken the
    density asked for, not the rounded populations stored (1.7e-12 relative here)."""
    rng = np.random.default_rng(1)
    s = FluidSolver((24, 22, 5), UNITS, precision=precision)
    s.set_equilibrium(1.0 + 0.01 * rng.standard_normal((5, 22, 24)), 0.0)
    s.set_platens(PlatenState(position=np.array([5.2, 19.1, 5.3, 17.2]) * UNITS.dx,
                              velocity=np.zeros(4)))
    s.step(3)
    mass = s.fluid_mass_lu()
    s.set_platens(PlatenState(position=np.array([3.2, 21.1, 3.3, 19.2]) * UNITS.dx,
                              velocity=np.zeros(4)))
    assert abs(s.fluid_mass_lu() / mass - 1.0) < 1e-14


def test_the_books_open_at_the_fluid_between_the_platens_in_either_order():
    """Before the first step the fluid mass is rho times the volume between the platens,
    corners counted once, whether the density is set before or after the platens."""
    platens = PlatenState(position=np.array([2.3, 17.6, 2.8, 17.1]) * UNITS.dx,
                          velocity=np.zeros(4))
    for platens_first in (True, False):
        s = FluidSolver((20, 20, 4), UNITS)
        if platens_first:
            s.set_platens(platens)
        s.set_equilibrium(1.01, 0.0)
        if not platens_first:
            s.set_platens(platens)
        volume_lu = s.pore_volume_si() / UNITS.dx**3
        assert s.fluid_mass_lu() == pytest.approx(1.01 * volume_lu, rel=1e-14)


PORE, SQUEEZED = 1.0 + 2.0**-13, 1.0 + 2.0**-10
"""Lattice densities (exact in binary) of the pore fluid and of the fluid inside the cells a
sphere covers fully (the squeezed fluid of a loading contact, docs/status.md)."""


def _squeezed_sphere_against(platen, platens_lu):
    """A 20 x 20 x 9 lattice with platens at ``platens_lu`` (cells), after one step at rest:
    a sphere of radius 4 cells whose centre lies 3.2 cells inside platen ``platen`` (0: x-min,
    1: x-max), the fluid at rest at ``PORE`` and ``SQUEEZED`` in the cells it covers fully.
    Returns the solver and the fully covered cells."""
    n, r = 20, 4.0
    dx = UNITS.dx
    solver = FluidSolver((n, n, 9), UNITS, walls=True)
    solver.set_platens(PlatenState(position=np.asarray(platens_lu) * dx, velocity=np.zeros(4)))
    wall = solver.platen_positions_si()[platen]
    inward = 1.0 if platen == 0 else -1.0
    centre = np.array([[wall + inward * 0.8 * r * dx, 0.5 * n * dx, 4.5 * dx]])
    solver.set_particles(centre, np.zeros((1, 3)), np.zeros((1, 3)), np.array([r * dx]))
    solver.step(1)
    covered = solver.solid_fraction() >= 1.0
    solver.set_equilibrium(np.where(covered, SQUEEZED, PORE), np.zeros(3))
    return solver, covered


def test_platen_pore_pressure_leaves_out_the_fluid_inside_particles():
    # a sphere overlapping the x-min platen (_squeezed_sphere_against). The pore pressure on
    # every platen is the pore fluid's p1 to round-off (1e-12), as the fully covered cells
    # weigh nothing; the momentum exchange passes their pressure to the x-min platen.
    solver, covered = _squeezed_sphere_against(0, [1.3, 18.3, 1.3, 18.3])
    assert covered[:, :, solver.fluid_cells()[2].start].any()
    solver.step(1)
    p1 = UNITS.density_lu_to_pressure_si(PORE)
    np.testing.assert_allclose(solver.platen_pore_pressures_si(), p1, rtol=1e-12)
    positions = solver.platen_positions_si()
    length_z = (positions[3] - positions[2]) * 9 * UNITS.dx
    exchange = -solver.platen_forces_si()[0, 0] / length_z
    assert exchange > 1.1 * p1


def test_a_refilled_column_holds_pore_fluid_not_the_fluid_inside_a_particle():
    # a sphere overlapping the x-max platen (_squeezed_sphere_against), the cells it covers
    # in part at a third density, PARTIAL; the platen then steps out across a cell centre.
    # The pore density next to the platen is the old boundary column's mean density weighted
    # by the fluid fraction 1 - eps (the fully covered cells weigh nothing); each refilled
    # cell takes its neighbour's density blended towards it by the neighbour's covering:
    # rho_ref + (1 - eps_n) (rho_n - rho_ref), to 1e-10 (the covering fractions are float32;
    # the blend itself is ~4e-4). Copied, the squeezed fluid became pore fluid (SQUEEZED
    # next to the covered cells, off by 8.5e-4). The fluid mass between the platens (strip
    # books) is kept to round-off.
    solver, covered = _squeezed_sphere_against(1, [1.3, 16.4, 1.3, 18.3])
    eps = np.minimum(solver.solid_fraction(), 1.0)
    partial = (eps > 0.0) & ~covered
    density = np.where(covered, SQUEEZED, np.where(partial, 1.0 + 2.0**-11, PORE))
    solver.set_equilibrium(density, np.zeros(3))
    _, rows, columns = solver.fluid_cells()
    old_column = columns.stop - 1
    assert covered[:, rows, old_column].any() and partial[:, rows, old_column].any()
    wet = 1.0 - eps[:, rows, old_column]
    reference = (wet * density[:, rows, old_column]).sum() / wet.sum()
    expected = reference + wet * (density[:, rows, old_column] - reference)
    m0 = solver.fluid_mass_lu()
    moved = solver.platen_positions_si() + np.array([0.0, 0.6, 0.0, 0.0]) * UNITS.dx
    solver.set_platens(PlatenState(position=moved, velocity=np.zeros(4)))
    assert solver.fluid_cells()[2].stop - 1 == old_column + 1
    refilled = solver.density_lu()[:, rows, old_column + 1]
    np.testing.assert_allclose(refilled, expected, rtol=0, atol=1e-10)
    assert abs(solver.fluid_mass_lu() / m0 - 1) < 1e-14


def test_the_pore_reference_weighs_by_fluid_fraction_and_is_nan_without_pore_fluid():
    # pure logic: platen 0's line holds densities 1.1 (fluid fraction 0.25) and 1.3 (0.75):
    # weighted mean 1.25; platen 1's line is covered (no pore fluid): NaN; platens 2 and 3
    # hold nothing either
    terms = np.zeros((4, 2, 1, 2))
    terms[0, :, 0, 0] = (0.25 * 0.1, 0.25)
    terms[0, :, 0, 1] = (0.75 * 0.3, 0.75)
    reference = pore_reference(terms)
    assert reference[0] == pytest.approx(1.25, rel=1e-15)
    assert np.isnan(reference[1:]).all()


@pytest.mark.parametrize("xwall", [True, False])
def test_perimeter_cells_are_each_perimeter_cell_of_the_window_once_row_by_row(xwall):
    # the platen passes update exactly these cells, in this order (which fixes the order of
    # the force and platen sums); pure logic against the definition, on random rectangles
    rng = np.random.default_rng(3)
    nx, ny = 14, 11
    for _ in range(40):
        i0, i1 = (sorted(rng.choice(np.arange(1, nx - 1), 2, replace=False)) if xwall
                  else (0, nx - 1))
        j0, j1 = sorted(rng.choice(np.arange(1, ny - 1), 2, replace=False))
        x0, y0 = rng.integers(0, nx // 2), rng.integers(0, ny // 2)
        window = np.array([x0, rng.integers(x0 + 1, nx + 1), y0, rng.integers(y0 + 1, ny + 1)])
        rect = np.array([i0, i1, j0, j1])
        expected = [(y, x) for y in range(j0, j1 + 1) for x in range(i0, i1 + 1)
                    if window[0] <= x < window[1] and window[2] <= y < window[3]
                    and (y in (j0, j1) or (xwall and x in (i0, i1)))]
        assert [tuple(c) for c in perimeter_cells(rect, xwall, window)] == expected


def test_in_plane_offsets_are_the_periodic_neighbours_of_each_cell():
    ny, nx = 6, 5
    cells = np.array([(y, x) for y in range(ny) for x in range(nx)], dtype=np.int64)
    offsets = in_plane_offsets(cells, ny, nx)
    for k, (y, x) in enumerate(cells):
        for q, e in enumerate(E):
            assert offsets[k, q] == ((y + e[1]) % ny) * nx + (x + e[0]) % nx


@pytest.mark.parametrize("xwall", [True, False])
def test_perimeter_links_are_the_slots_and_platen_links_of_each_cell(xwall):
    # pure logic against the definition: slot [0] is direction q at the cell, [1] direction
    # -q at the cell + e_-q (in-plane part; periodic in y and x); a link is walled when its
    # source x - e_q lies beyond a platen of the rectangle
    ny, nx, stride = 9, 8, 1000
    rect = np.array([2, 6, 1, 7]) if xwall else np.array([0, nx - 1, 1, 7])
    cells = perimeter_cells(rect, xwall, np.array([0, nx, 0, ny]))
    slots, walled = perimeter_links(cells, ny, nx, stride, rect, xwall)
    for k, (y, x) in enumerate(cells):
        for q, e in enumerate(E):
            o = OPP[q]
            assert slots[k, 0, q] == q * stride + y * nx + x
            assert slots[k, 1, q] == o * stride + ((y - e[1]) % ny) * nx + (x - e[0]) % nx
            xs, ys = x - e[0], y - e[1]
            beyond = (xwall and not rect[0] <= xs <= rect[1]) or not rect[2] <= ys <= rect[3]
            assert walled[k, q] == beyond
