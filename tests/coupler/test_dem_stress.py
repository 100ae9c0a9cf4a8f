"""Stress measures (pure, analytic cases): Eqs. 9-10 against wall forces, Eqs. 27-28,
the inertial number and the shear-band field."""

from __future__ import annotations

import numpy as np
import pytest

from coupler.stress import (
    Contacts,
    average_stress,
    deviatoric_strain_rate_grid,
    inertial_number,
    p_q,
    particle_reynolds,
    particle_stresses,
    platen_velocity_for,
    principal,
    seepage_stress,
)


def _two_spheres_between_walls(force: float):
    """Two unit-radius spheres side by side in x, squeezed by walls at x = 0 and x = 4 with
    force ``force``; everything in equilibrium."""
    pos = np.array([[1.0, 1.0, 0.0], [3.0, 1.0, 0.0]])
    radii = np.ones(2)
    contacts = Contacts(
        pair_index=np.array([[0, 1]]), pair_force=np.array([[-force, 0.0]]),
        pair_point=np.array([[2.0, 1.0]]),
        wall_index=np.array([0, 1]), wall_force=np.array([[force, 0.0], [-force, 0.0]]),
        wall_point=np.array([[0.0, 1.0], [4.0, 1.0]]), wall_platen=np.array([0, 1]))
    return pos, radii, contacts


def test_average_contact_stress_equals_wall_force_over_area():
    force, height, thickness = 3.0, 2.0, 2.5
    pos, radii, contacts = _two_spheres_between_walls(force)
    sigma = average_stress(particle_stresses(pos, radii, contacts), radii,
                           volume=4.0 * height * thickness)
    # wall stress: F / (height x thickness), compression positive; nothing in y
    assert sigma[0, 0] == pytest.approx(force / (height * thickness), rel=1e-14)
    assert abs(sigma[1, 1]) < 1e-14 and abs(sigma[0, 1]) < 1e-14


def test_particle_stress_of_a_squeezed_sphere_is_compressive():
    pos, radii, contacts = _two_spheres_between_walls(1.0)
    sigma_p = particle_stresses(pos, radii, contacts)
    # two opposite forces 1 N at 1 m from the centre: sigma_xx = 2 / (4/3 pi)
    np.testing.assert_allclose(sigma_p[:, 0, 0], 2.0 / (4.0 / 3.0 * np.pi), rtol=1e-14)


def test_principal_stresses_p_and_q_of_a_rotated_tensor():
    s1, s2, angle = 5.0, 1.0, 0.3
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    tensor = rot @ np.diag([s1, s2]) @ rot.T
    values, theta = principal(tensor)
    np.testing.assert_allclose(values, [s1, s2], rtol=1e-14)
    assert theta == pytest.approx(angle, rel=1e-12)
    p, q = p_q(tensor)
    assert (p, q) == (pytest.approx(3.0), pytest.approx(2.0))


def test_platen_velocity_gives_the_requested_inertial_number():
    d, rho, p, height, target = 1.0e-6, 2650.0, 50.0, 1.0e-4, 1e-3
    v = platen_velocity_for(target, d, rho, p, height)
    shear_rate = 4.0 * v / height  # constant area: eps_yy = 2 V/H = -eps_xx
    assert inertial_number(shear_rate, d, rho, p) == pytest.approx(target, rel=1e-12)
    v = platen_velocity_for(target, d, rho, p, height, sides_at_rest=True)
    shear_rate = 2.0 * v / height  # drained start: eps_yy = 2 V/H, eps_xx = 0
    assert inertial_number(shear_rate, d, rho, p) == pytest.approx(target, rel=1e-12)


def test_particle_reynolds_is_the_largest_speed_times_diameter_over_viscosity():
    velocities = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 1.0]])   # speeds 5 and 1 m/s
    assert particle_reynolds(velocities, np.array([0.5, 2.0]), 2.0) == 2.5   # 5 x 1 / 2
    assert particle_reynolds(None, None, 1e-6) == 0.0


def test_deviatoric_strain_rate_of_simple_shear_is_the_shear_rate():
    rng = np.random.default_rng(0)
    pos = rng.uniform(0.0, 1.0, size=(4000, 2))
    rate = 2.5
    vel = np.stack([rate * pos[:, 1], np.zeros(len(pos))], axis=1)
    _, _, field = deviatoric_strain_rate_grid(pos, vel, (0.0, 1.0, 0.0, 1.0), cell=0.1)
    # interior cells (edges use one-sided differences of bin means); binning noise ~5 %
    np.testing.assert_allclose(field[2:-2, 2:-2], rate, rtol=0.1)


def test_seepage_stress_of_a_pressure_gradient_is_its_first_moment():
    # particles on a grid in a pore pressure p(y) = g |y| (higher at both axial ends): each
    # feels F = -V_p grad p = -V_p g sign(y) e_y, so sigma_h,yy = (1/V) sum V_p g |y| and
    # sigma_h,xx = 0; a uniform pressure (no force) gives no moment. Exact to round-off.
    xs, ys = np.meshgrid(np.linspace(-4.5, 4.5, 10), np.linspace(-4.5, 4.5, 10))
    positions = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1) * 1e-6
    vp, g, volume = 1e-18, 3e6, 1e-15
    forces = np.zeros_like(positions)
    forces[:, 1] = -vp * g * np.sign(positions[:, 1])
    sigma = seepage_stress(positions, forces, volume)
    expected = vp * g * np.abs(positions[:, 1]).sum() / volume
    assert sigma[1, 1] == pytest.approx(expected, rel=1e-12)
    assert abs(sigma[0, 0]) < 1e-12 * expected and abs(sigma[0, 1]) < 1e-12 * expected
    assert np.all(seepage_stress(positions, np.zeros_like(forces), volume) == 0.0)
