"""FluidSolver interface: shapes, SI conversions, checkpoint, instability reports."""

import numpy as np
import pytest

from lbm.diagnostics import LatticeInstability
from lbm.solids import map_spheres
from lbm.solver import FluidSolver, PlatenState
from lbm.units import UnitConverter

UNITS = UnitConverter.from_tau(dx=0.123e-6, nu=1.12e-6, rho=1000.0, tau=1.0)
DX = UNITS.dx


def _solver(precision="fp64"):
    s = FluidSolver((14, 12, 6), UNITS, origin=(1e-6, -2e-6, 0.0), precision=precision)
    s.set_platens(PlatenState(position=np.array([1e-6 + 1.4 * DX, 1e-6 + 12.3 * DX,
                                                 -2e-6 + 1.2 * DX, -2e-6 + 10.6 * DX]),
                              velocity=UNITS.velocity_to_si(np.array([1e-3, -1e-3, 0, 5e-4]))))
    pos = np.array([[1e-6 + 7 * DX, -2e-6 + 6 * DX, 3 * DX]])
    s.set_particles(pos, UNITS.velocity_to_si(np.array([[0.01, 0.0, 0.0]])),
                    UNITS.angular_velocity_to_si(np.array([[0.0, 0.0, 0.002]])),
                    np.array([2.5 * DX]))
    return s


def test_solver_outputs_have_documented_shapes_and_si_units():
    s = _solver()
    s.step(3)
    assert s.step_count == 3
    assert s.particle_forces_si().shape == (1, 3)
    assert s.particle_torques_si().shape == (1, 3)
    assert s.platen_forces_si().shape == (4, 3)
    assert s.density_lu().shape == (6, 12, 14)
    assert s.velocity_si().shape == (6, 12, 14, 3)
    assert s.pressure_si().shape == (6, 12, 14)
    assert isinstance(s.fluid_mass_lu(), float) and isinstance(s.mean_pressure_si(), float)
    # a sphere moving in +x through fluid at rest is pushed back
    assert s.particle_forces_si()[0, 0] < 0.0
    assert set(s.time_split) == {"kernel", "mapping", "forces"}


def test_pore_pressure_and_the_pressure_inside_particles_weigh_cells_apart():
    """Density 1 + a (1 - eps) + b eps in every cell (a in the pores, b inside the sphere):
    weighted by 1 - eps the mean is a + (b - a) sum(eps (1 - eps)) / sum(1 - eps), weighted
    by eps it is a + (b - a) sum(eps^2) / sum(eps); both to 1e-9."""
    s = _solver()
    eps = s.solid_fraction()
    a, b = 2e-4, 7e-4
    s.set_equilibrium(1.0 + a * (1.0 - eps) + b * eps, np.zeros(3))
    inside = s.fluid_cells()
    e = eps[inside]
    pore = a + (b - a) * (e * (1 - e)).sum() / (1 - e).sum()
    solid = a + (b - a) * (e * e).sum() / e.sum()
    to_pa = UNITS.pressure_to_si(1.0 / 3.0)
    assert s.mean_pressure_si() == pytest.approx(pore * to_pa, rel=1e-9)
    assert s.mean_pressure_si(inside_particles=True) == pytest.approx(solid * to_pa, rel=1e-9)
    assert (e > 0.99).any() and (e < 0.01).any()


def test_no_covered_cell_gives_zero_pressure_inside_particles():
    s = FluidSolver((8, 8, 4), UNITS)
    s.set_equilibrium(1.0 + 1e-4, np.zeros(3))
    assert s.mean_pressure_si(inside_particles=True) == 0.0
    assert s.mean_pressure_si() == pytest.approx(UNITS.pressure_to_si(1e-4 / 3.0), rel=1e-9)


@pytest.mark.parametrize("precision", ["fp64", "fp32"])
def test_checkpoint_restart_continues_bit_identically(precision):
    a = _solver(precision)
    a.step(4)
    saved = a.state()
    a.step(5)
    b = _solver(precision)
    b.load_state(saved)
    b.step(5)
    np.testing.assert_array_equal(a.state()["f"], b.state()["f"])
    np.testing.assert_array_equal(a.particle_forces_si(), b.particle_forces_si())
    np.testing.assert_array_equal(a.platen_forces_si(), b.platen_forces_si())
    assert a.step_count == b.step_count == 9


@pytest.mark.parametrize("distance", [0.0, 0.05])
def test_a_kept_mapping_is_that_of_centres_within_the_remap_distance(distance):
    """:class:`lbm.solids.MappingReuse`: two spheres moving 0.013 and 0.008 cells per call,
    remap distance 0.05 cells: the solver maps again exactly when a centre has moved 0.05 or
    more from where it was last mapped (0: at every call), or when a radius or the number
    of particles changes. Between mappings, ``eps`` and ``ids`` are those of the last mapped
    centres, and the kernels take the current centres, velocities and angular
    velocities."""
    s = FluidSolver((24, 20, 12), UNITS, walls=False, remap_distance_lu=distance)
    start = np.array([[8.3, 10.1, 5.7], [16.2, 9.4, 6.1]])
    step = np.array([[0.013, 0.0, 0.0], [0.0, -0.004, 0.0069]])
    radii = np.array([3.2, 2.9])
    rng = np.random.default_rng(3)
    last = None
    calls = [(k, radii) for k in range(20)] + [(20, radii * [1.0, 1.01]), (21, radii[:1])]
    for k, r in calls:
        n = len(r)
        vel, omega = rng.standard_normal((n, 3)) * 1e-3, rng.standard_normal((n, 3)) * 1e-4
        s.set_particles((start[:n] + k * step[:n] + 0.5) * DX, UNITS.velocity_to_si(vel),
                        UNITS.angular_velocity_to_si(omega), r * DX)
        given = s._particles_lu[0]
        if (last is None or len(last) != n or k == 20
                or (np.linalg.norm(given - last, axis=1) >= distance).any()):
            last = given.copy()
        np.testing.assert_array_equal(s.mapping.centres, last)
        eps, ids = np.zeros_like(s._eps), np.zeros_like(s._ids)
        map_spheres(last[s._src], s._particles_lu[3][s._src], np.ones(3, bool), eps, ids)
        np.testing.assert_array_equal(s._eps, eps)
        np.testing.assert_array_equal(s._ids, ids)
        for kernel, yours in zip((s._centres, s._vels, s._omegas), s._particles_lu[:3],
                                 strict=True):
            np.testing.assert_array_equal(kernel, yours[s._src])
    # 20 calls at fixed radii: a mapping every 4 calls (0.013 x 4 >= 0.05), then 2 more
    assert s.mapping.mappings == (len(calls) if distance == 0.0 else 5 + 2)


def test_instability_names_step_cell_cause_and_fix():
    s = FluidSolver((8, 8, 4), UNITS, walls=False)
    s.set_equilibrium(1.0, np.zeros((4, 8, 8, 3)))
    corrupt = s.state()
    corrupt["f"][3, 2, 5, 6] = np.nan              # corrupt one population
    s.load_state(corrupt)
    with pytest.raises(LatticeInstability, match=r"step 1: NaN.*cell \(z, y, x\)=.*reduce"):
        s.step(1)


def test_mach_limit_is_enforced():
    s = FluidSolver((8, 8, 4), UNITS, walls=False, mach_limit=0.1)
    s.set_equilibrium(1.0, np.broadcast_to(UNITS.velocity_to_si(np.array([0.1, 0, 0])),
                                           (4, 8, 8, 3)))
    with pytest.raises(LatticeInstability, match="Mach number"):
        s.step(1)


def test_invalid_configuration_is_rejected_with_the_fix():
    with pytest.raises(ValueError, match="precision"):
        FluidSolver((8, 8, 4), UNITS, precision="fp16")
    for limit in (float("nan"), -0.3, 0.0, 1.5):
        with pytest.raises(ValueError, match=r"mach_limit .* must lie in \(0, 1\]"):
            FluidSolver((8, 8, 4), UNITS, mach_limit=limit)
    s = FluidSolver((8, 8, 4), UNITS, walls=False)
    s.mach_limit = float("nan")                   # as coupler.fluid sets it: checked at the step
    with pytest.raises(ValueError, match="mach_limit"):
        s.step(1)
    for force in (1.0, np.zeros(2), np.array([0.0, np.nan, 0.0])):
        with pytest.raises(ValueError, match="body force must be 3 finite numbers"):
            s.set_body_force(force)
    for density in (0.0, -1.0, np.nan):
        with pytest.raises(ValueError, match="density must be finite and positive"):
            s.set_equilibrium(density, 0.0)
    with pytest.raises(ValueError, match="x-min < x-max"):
        PlatenState(position=np.array([2.0, 1.0, 0.0, 1.0]), velocity=np.zeros(4))
    with pytest.raises(ValueError, match="position"):
        PlatenState(position=np.zeros(3), velocity=np.zeros(4))


def test_a_sphere_that_reaches_its_own_periodic_image_is_refused():
    """Periodic x and y: the radius plus half a cell diagonal must stay below half the box
    (lbm.solids.check_periodic_reach); z is not checked, nor an axis with platens."""
    at_rest = (np.full((1, 3), 5 * DX), np.zeros((1, 3)), np.zeros((1, 3)))
    s = FluidSolver((10, 24, 6), UNITS, walls=False)
    with pytest.raises(ValueError, match=r"own periodic image along x \(10 cells\).*platens"):
        s.set_particles(*at_rest, np.array([4.2 * DX]))         # 4.2 + 0.87 > 5
    s.set_particles(*at_rest, np.array([4.1 * DX]))             # 4.97 < 5 (and z: 6 cells)
    s = FluidSolver((24, 10, 6), UNITS, walls=False)
    with pytest.raises(ValueError, match="along y"):
        s.set_particles(*at_rest, np.array([4.2 * DX]))
    FluidSolver((10, 10, 6), UNITS, walls="xy").set_particles(*at_rest, np.array([4.5 * DX]))


@pytest.mark.parametrize("scheme", ["aa", "pull"])
def test_a_sphere_covering_whole_periodic_rows_gets_the_torque_of_its_shifted_copy(scheme):
    """A sphere more than nx - 1 cells across covers whole periodic rows, whose runs of
    cells go past the half period (lbm.kernels.rows._wrap_start). Invariant: the same
    sphere moved by half the box, with the same covering fractions rolled along, gets the
    same force and torque. Before the correction a spinning one read T_z -77.6 against
    -9.38 and a spurious force (the review of 2026-12-22). Tolerance: rounding, 1e-12 of
    |T|, 1e-12 |T| / R of the force."""
    units = UnitConverter.from_tau(dx=1.0, nu=1.0 / 6.0, rho=1.0, tau=1.0)
    results = []
    for cx in (4.5, 9.5):
        s = FluidSolver((10, 12, 12), units, walls=False, scheme=scheme)
        s.set_particles(np.array([[cx + 0.5, 6.5, 6.5]]), np.zeros((1, 3)),
                        np.array([[0.0, 0.0, 0.02]]), np.array([4.13]))
        assert (s.solid_fraction() > 0).all(axis=-1).sum() == 9   # rows covered end to end
        s.step(5)
        results.append((s.particle_forces_si()[0], s.particle_torques_si()[0]))
    (f0, t0), (f1, t1) = results
    scale = np.abs(t0).max()
    assert scale > 1.0
    np.testing.assert_allclose(t1, t0, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(f1, f0, rtol=0, atol=1e-12 * scale / 4.13)


def test_spheres_below_one_cell_or_of_infinite_radius_are_refused():
    """The mapped volume is off by 3.5% at a radius of 1 cell and by all of it at 0.5 on a
    node (lbm.solids.MIN_RADIUS_CELLS); an infinite radius had failed inside numba."""
    at_rest = (np.full((1, 3), 8 * DX), np.zeros((1, 3)), np.zeros((1, 3)))
    s = FluidSolver((16, 16, 16), UNITS)
    with pytest.raises(ValueError, match="below the 1 cell"):
        s.set_particles(*at_rest, np.array([0.9 * DX]))
    for radius, message in ((np.inf, "finite"), (np.nan, "finite"), (-DX, "positive")):
        with pytest.raises(ValueError, match=message):
            s.set_particles(*at_rest, np.array([radius]))
    s.set_particles(*at_rest, np.array([1.0 * DX]))


def test_the_instability_message_names_a_cell_the_platen_covered_in_that_step():
    """A cell next to the x-min platen moves towards it at Mach 0.6 and the platen covers it
    in the same step: the message names that cell, among the cells of the step (it had
    searched the rectangle after the platen moved and named its neighbour, at Mach 0.14)."""
    s = FluidSolver((16, 12, 4), UNITS, mach_limit=0.3)
    s.set_platens(PlatenState(position=np.array([2.45, 14.5, 1.2, 10.8]) * DX,
                              velocity=UNITS.velocity_to_si(np.array([0.1, 0.0, 0.0, 0.0]))))
    velocity = np.zeros((4, 12, 16, 3))
    velocity[2, 6, 2, 0] = UNITS.velocity_to_si(-0.6 * np.sqrt(1.0 / 3.0))
    s.set_equilibrium(1.0, velocity)
    with pytest.raises(LatticeInstability, match=r"at cell \(z, y, x\)=\(2, 6, 2\)"):
        s.step(1)
    assert s.fluid_edges()[0] == 3                 # the platen did cover it


def test_the_count_of_mappings_goes_on_across_a_restart():
    s = _solver()
    s.step(2)
    for _ in range(3):
        s.set_particles(*_particles_of(s))
    saved = s.state()
    t = _solver()
    t.load_state(saved)
    assert t.mapping.mappings == s.mapping.mappings == 4


def _particles_of(solver):
    """The SI particle arrays of ``solver`` as :meth:`set_particles` takes them."""
    centres, vels, omegas, radii = solver._particles_lu
    u = solver.units
    return (u.length_to_si(centres + 0.5) + solver.origin, u.velocity_to_si(vels),
            u.angular_velocity_to_si(omegas), u.length_to_si(radii))


def test_fully_periodic_solver_conserves_total_mass_with_moving_sphere():
    s = FluidSolver((12, 12, 12), UNITS, walls=False)
    m0 = s.fluid_mass_lu()
    pos = np.full((1, 3), 6 * DX)
    for k in range(10):
        s.set_particles(pos + k * 0.05 * DX, UNITS.velocity_to_si(np.array([[0.05, 0, 0]])),
                        np.zeros((1, 3)), np.array([3 * DX]))
        s.step(1)
    assert abs(s.fluid_mass_lu() / m0 - 1) < 1e-13


@pytest.mark.parametrize("scheme", ["aa", "pull"])
@pytest.mark.parametrize("walls", [False, True])
def test_results_do_not_depend_on_the_order_particles_are_given_in(scheme, walls):
    """The kernels take the particles in row order (lbm.solids.row_order) whatever order
    they come in: the fluid is bit-identical, the forces come back in the given order, and
    the checkpoint's map numbers the particles as given (14 spheres, 5% of the cells with
    two of them)."""
    rng = np.random.default_rng(3)
    n, shape = 14, (24, 20, 16)
    pos = rng.uniform(0.0, 1.0, (n, 3)) * np.array(shape) * DX
    radii = rng.uniform(2.0, 3.5, n) * DX
    vel = UNITS.velocity_to_si(rng.normal(0.0, 0.005, (n, 3)))
    spin = UNITS.angular_velocity_to_si(rng.normal(0.0, 0.001, (n, 3)))
    runs = []
    for order in (np.arange(n), rng.permutation(n)):
        s = FluidSolver(shape, UNITS, walls=walls, scheme=scheme)
        if walls:
            s.set_platens(PlatenState(position=np.array([1.4, 22.3, 1.2, 18.6]) * DX,
                                      velocity=UNITS.velocity_to_si(
                                          np.array([1e-3, -1e-3, 0.0, 5e-4]))))
        for _ in range(3):
            s.set_particles(pos[order], vel[order], spin[order], radii[order])
            s.step(2)
        force, torque = np.empty((n, 3)), np.empty((n, 3))
        force[order], torque[order] = s.particle_forces_si(), s.particle_torques_si()
        state = s.state()
        cells = (2, *shape[::-1])
        eps, ids = np.zeros(cells, np.float32), np.full(cells, -1, np.int32)
        map_spheres(state["centres"], state["radii"], s._period > 0, eps, ids)
        np.testing.assert_array_equal(state["eps"], eps)
        np.testing.assert_array_equal(state["ids"], ids)
        runs.append((state["f"], force, torque, np.where(ids >= 0, order[ids], -1)))
    assert (runs[0][3][1] >= 0).any()  # cells with a second particle
    for given, shuffled in zip(*runs, strict=True):
        np.testing.assert_array_equal(given, shuffled)
