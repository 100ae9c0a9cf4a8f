"""Collision and streaming kernels: conservation, fixed point, periodic streaming."""

import numpy as np
import pytest

from lbm.fields import moments, set_equilibrium
from lbm.kernels.bgk import bgk_step
from lbm.kernels.psm import psm_step
from lbm.lattice import E, Q, W


def _random_state(shape=(4, 5, 6), seed=0, dtype=np.float64):
    rng = np.random.default_rng(seed)
    nz, ny, nx = shape
    return (1e-3 * rng.standard_normal((Q, nz, ny, nx)) * W[:, None, None, None]).astype(dtype)


@pytest.mark.parametrize("omega_m", [None, 1.3])
def test_collision_conserves_mass_and_momentum(omega_m):
    # BGK (omega_m = omega) and TRT: the collision conserves rho and j cell by cell, and
    # streaming only moves populations, so the totals agree to round-off (1e-13 of ~100).
    f = _random_state()
    g = np.zeros_like(f)
    stats = np.zeros((f.shape[1], 3))
    omega = 1.0 / 0.8
    bgk_step(f, g, omega, omega if omega_m is None else omega_m, stats)
    for arr in (f, g):
        assert np.isfinite(arr).all()
    assert abs(g.sum() - f.sum()) < 1e-13
    np.testing.assert_allclose(np.einsum("qzyx,qa->a", g, E), np.einsum("qzyx,qa->a", f, E),
                               atol=1e-13)


def test_equilibrium_at_rest_is_a_fixed_point():
    f = np.zeros((Q, 3, 4, 5))              # shifted populations: zero = rest at rho 1
    g = np.ones_like(f)
    bgk_step(f, g, 1.0 / 0.7, 1.0 / 0.7, np.zeros((3, 3)))
    assert np.abs(g).max() == 0.0


def test_uniform_flow_is_a_fixed_point_of_collide_and_stream():
    shape = (3, 4, 5)
    f = np.zeros((Q,) + shape)
    u = np.broadcast_to(np.array([0.03, -0.02, 0.01]), shape + (3,)).copy()
    set_equilibrium(f, np.full(shape, 1.02), u)
    g = np.zeros_like(f)
    bgk_step(f, g, 1.0 / 0.9, 1.0 / 0.9, np.zeros((3, 3)))
    np.testing.assert_allclose(g, f, atol=1e-16)


def test_streaming_moves_each_population_along_its_velocity_periodically():
    # omega = 0: no collision, so one step is a pure periodic shift by e_i
    f = _random_state(seed=3)
    g = np.zeros_like(f)
    bgk_step(f, g, 0.0, 0.0, np.zeros((f.shape[1], 3)))
    for q in range(Q):
        ex, ey, ez = E[q]
        np.testing.assert_array_equal(g[q], np.roll(f[q], shift=(ez, ey, ex), axis=(0, 1, 2)))


def test_fp32_storage_of_shifted_populations_matches_fp64():
    # fp32 stores f - w (Lehmann 2022): the moments agree to ~1e-7 of the perturbation
    f64 = _random_state(shape=(6, 6, 6), seed=5)
    f32 = f64.astype(np.float32)
    g64, g32 = np.zeros_like(f64), np.zeros_like(f32)
    for _ in range(5):
        bgk_step(f64, g64, 1.2, 1.2, np.zeros((6, 3)))
        bgk_step(f32, g32, 1.2, 1.2, np.zeros((6, 3)))
        f64, g64, f32, g32 = g64, f64, g32, f32
    r64, u64 = moments(f64, np.zeros(3))
    r32, u32 = moments(f32, np.zeros(3))
    assert np.abs(r64 - r32).max() < 1e-9
    assert np.abs(u64 - u32).max() < 1e-9


def test_psm_without_solids_equals_bgk():
    f = _random_state(seed=7)
    nz, ny, nx = f.shape[1:]
    g1, g2 = np.zeros_like(f), np.zeros_like(f)
    eps = np.zeros((2, nz, ny, nx), np.float32)
    ids = np.full((2, nz, ny, nx), -1, np.int32)
    empty = np.zeros((1, 3))
    bgk_step(f, g1, 1.25, 1.25, np.zeros((nz, 3)))
    psm_step(f, g2, 0.8, 1.25, eps, ids, empty, empty, empty, np.zeros(3),
             np.array([0, nx, 0, ny]), np.zeros((2, 1, 6)), np.zeros((nz, 3)))
    np.testing.assert_array_equal(g1, g2)


def test_psm_collision_conserves_mass_and_gives_momentum_to_the_solid():
    # A solid cell exchanges momentum with the fluid but never mass (sum Omega^S = 0);
    # the momentum the fluid gains equals minus the force accumulated on the particle.
    f = _random_state(seed=11)
    nz, ny, nx = f.shape[1:]
    eps = np.zeros((2, nz, ny, nx), np.float32)
    ids = np.zeros((2, nz, ny, nx), np.int32)
    eps[0, 1:3, 1:4, 2:5] = 0.6
    eps[1, 2, 2, 3] = 0.3
    ids[1, 2, 2, 3] = 1
    centres = np.array([[3.0, 2.0, 1.5], [3.0, 2.0, 2.0]])
    vels = np.array([[0.01, 0.0, -0.02], [0.0, 0.03, 0.0]])
    omegas = np.array([[0.0, 0.0, 0.005], [0.001, 0.0, 0.0]])
    acc = np.zeros((2, 2, 6))
    g = np.zeros_like(f)
    psm_step(f, g, 0.9, 1 / 0.9, eps, ids, centres, vels, omegas, np.array([nx, ny, nz], float),
             np.array([0, nx, 0, ny]), acc, np.zeros((nz, 3)))
    assert abs(g.sum() - f.sum()) < 1e-13
    dj = np.einsum("qzyx,qa->a", g, E) - np.einsum("qzyx,qa->a", f, E)
    np.testing.assert_allclose(dj, -acc.sum(axis=(0, 1))[:3], atol=1e-14)
