"""Collision and streaming kernels: conservation, fixed point, periodic streaming."""

import numpy as np
import pytest

from lbm.diagnostics import speed_limit_u2
from lbm.fields import moments, set_equilibrium
from lbm.kernels.bgk import bgk_step
from lbm.kernels.psm import psm_step
from lbm.lattice import E, Q, W

#: the instability check's speed limit of the calls below (Mach 0.3; none of them reaches it)
U2_LIMIT = speed_limit_u2(0.3)


def _whole(f):
    """The box ``x0, x1, y0, y1`` of every cell of populations ``f`` (Q, nz, ny, nx)."""
    return np.array([0, f.shape[3], 0, f.shape[2]])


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
    stats = np.zeros(f.shape[1])
    omega = 1.0 / 0.8
    bgk_step(f, g, omega, omega if omega_m is None else omega_m, _whole(f), U2_LIMIT, stats)
    for arr in (f, g):
        assert np.isfinite(arr).all()
    assert abs(g.sum() - f.sum()) < 1e-13
    np.testing.assert_allclose(np.einsum("qzyx,qa->a", g, E), np.einsum("qzyx,qa->a", f, E),
                               atol=1e-13)


def test_equilibrium_at_rest_is_a_fixed_point():
    f = np.zeros((Q, 3, 4, 5))              # shifted populations: zero = rest at rho 1
    g = np.ones_like(f)
    bgk_step(f, g, 1.0 / 0.7, 1.0 / 0.7, _whole(f), U2_LIMIT, np.zeros(3))
    assert np.abs(g).max() == 0.0


def test_uniform_flow_is_a_fixed_point_of_collide_and_stream():
    shape = (3, 4, 5)
    f = np.zeros((Q,) + shape)
    u = np.broadcast_to(np.array([0.03, -0.02, 0.01]), shape + (3,)).copy()
    set_equilibrium(f, np.full(shape, 1.02), u)
    g = np.zeros_like(f)
    bgk_step(f, g, 1.0 / 0.9, 1.0 / 0.9, _whole(f), U2_LIMIT, np.zeros(3))
    np.testing.assert_allclose(g, f, atol=1e-16)


def test_streaming_moves_each_population_along_its_velocity_periodically():
    # omega = 0: no collision, so one step is a pure periodic shift by e_i
    f = _random_state(seed=3)
    g = np.zeros_like(f)
    bgk_step(f, g, 0.0, 0.0, _whole(f), U2_LIMIT, np.zeros(f.shape[1]))
    for q in range(Q):
        ex, ey, ez = E[q]
        np.testing.assert_array_equal(g[q], np.roll(f[q], shift=(ez, ey, ex), axis=(0, 1, 2)))


def test_fp32_storage_of_shifted_populations_matches_fp64():
    # fp32 stores f - w (Lehmann 2022): the moments agree to ~1e-7 of the perturbation
    f64 = _random_state(shape=(6, 6, 6), seed=5)
    f32 = f64.astype(np.float32)
    g64, g32 = np.zeros_like(f64), np.zeros_like(f32)
    for _ in range(5):
        bgk_step(f64, g64, 1.2, 1.2, _whole(f64), U2_LIMIT, np.zeros(6))
        bgk_step(f32, g32, 1.2, 1.2, _whole(f32), U2_LIMIT, np.zeros(6))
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
    bgk_step(f, g1, 1.25, 1.25, _whole(f), U2_LIMIT, np.zeros(nz))
    psm_step(f, g2, 0.8, 1.25, eps, ids, empty, empty, empty, np.zeros(3),
             np.array([0, nx, 0, ny]), np.zeros((2, 1, 6)), U2_LIMIT, np.zeros(nz))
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
             np.array([0, nx, 0, ny]), acc, U2_LIMIT, np.zeros(nz))
    assert abs(g.sum() - f.sum()) < 1e-13
    dj = np.einsum("qzyx,qa->a", g, E) - np.einsum("qzyx,qa->a", f, E)
    np.testing.assert_allclose(dj, -acc.sum(axis=(0, 1))[:3], atol=1e-14)


# ---- the fused kernels against a plain numpy transcription of the paper's equations --------
# Grids of at least STREAM_MIN_BYTES take the non-temporal store path of the kernels, smaller
# ones the plain copy; nx = 117 puts the rows at every alignment to the 64-byte lines.


def _pull(f):
    """Periodic streaming: ``p_i(x) = f_i(x - e_i)``, float64."""
    return np.stack([np.roll(f[q].astype(np.float64), shift=(E[q, 2], E[q, 1], E[q, 0]),
                             axis=(0, 1, 2)) for q in range(Q)])


def _feq(drho, rho, u):
    """Shifted equilibrium (Eq. 15 minus w_i) for every direction, (Q, nz, ny, nx)."""
    eu = np.einsum("qa,zyxa->qzyx", E.astype(np.float64), u)
    usq = (u * u).sum(axis=-1)
    return W[:, None, None, None] * (drho + rho * (3.0 * eu + 4.5 * eu * eu - 1.5 * usq))


def _moments(p):
    drho = p.sum(axis=0)
    rho = 1.0 + drho
    return drho, rho, np.einsum("qa,qzyx->zyxa", E.astype(np.float64), p) / rho[..., None]


def _bgk_reference(f, omega):
    """Eq. 13 after streaming, in float64."""
    p = _pull(f)
    drho, rho, u = _moments(p)
    return p + omega * (_feq(drho, rho, u) - p)


def _psm_reference(f, tau, eps, ids, centres, vels, omegas, period):
    """Eqs. 20-24 after streaming, two solid slots, BGK fluid part, float64.

    Returns the post-collision populations and the (N, 6) force and torque on each particle.
    """
    from lbm.lattice import OPP

    p = _pull(f)
    drho, rho, u = _moments(p)
    e64 = eps.astype(np.float64)
    et = e64.sum(axis=0)
    bt = et * (tau - 0.5) / ((1.0 - et) + (tau - 0.5))          # Eq. 22
    feq = _feq(drho, rho, u)
    out = p + (1.0 - bt) / tau * (feq - p)                       # Eq. 21, fluid part
    nz, ny, nx = et.shape
    cell = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"),
                    axis=-1).transpose(2, 1, 0, 3).astype(np.float64)
    acc = np.zeros((len(centres), 6))
    for s in range(2):
        on = e64[s] > 0.0
        pid = np.where(on, ids[s], 0)
        r = cell - centres[pid]
        for a in range(3):
            if period[a] > 0.0:
                r[..., a] -= period[a] * np.rint(r[..., a] / period[a])
        us = vels[pid] + np.cross(omegas[pid], r)
        bs = np.where(on, bt * e64[s] / np.where(on, et, 1.0), 0.0)
        # Eq. 20: Omega^S_i = f_-i - f_i + feq_i(rho, U_s) - feq_-i(rho, u)
        out += bs * (p[OPP] - p + _feq(drho, rho, us) - feq[OPP])
        force = (bs * rho)[..., None] * (u - us)                 # Eq. 23, on the solid
        torque = np.cross(r, force)                              # Eq. 24
        for k in range(len(centres)):
            sel = on & (ids[s] == k)
            acc[k, :3] += force[sel].sum(axis=0)
            acc[k, 3:] += torque[sel].sum(axis=0)
    return out, acc


def _big_state(dtype, seed, nx=117):
    """A random state just above STREAM_MIN_BYTES of populations, rows of ``nx`` cells."""
    from lbm.kernels.stores import STREAM_MIN_BYTES

    ny = 40
    cells = STREAM_MIN_BYTES // (Q * np.dtype(dtype).itemsize) + 1
    return _random_state(shape=(-(-cells // (nx * ny)), ny, nx), seed=seed, dtype=dtype)


@pytest.mark.parametrize("size", ["small", "streamed", "streamed-long-rows"])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_bgk_step_equals_the_reference_equations(size, dtype):
    # fp64: fast-math reassociation only, measured max |g - ref| / max |ref| < 1e-15 (bound
    # 1e-13); fp32: float32 arithmetic, measured 2.3e-7 = 2 ulp (bound 1e-6 = 8 ulp).
    # Long rows (nx > rows.S) are processed in several blocks.
    if size == "small":
        f = _random_state(shape=(5, 6, 117), seed=21, dtype=dtype)
    else:
        f = _big_state(dtype, seed=21, nx=117 if size == "streamed" else 1100)
    g = np.zeros_like(f)
    bgk_step(f, g, 1.0 / 0.7, 1.0 / 0.7, _whole(f), U2_LIMIT, np.zeros(f.shape[1]))
    ref = _bgk_reference(f, 1.0 / 0.7)
    err = np.abs(g - ref).max() / np.abs(ref).max()
    assert err < (1e-13 if dtype == np.float64 else 1e-6)


def _solid_slots(shape, seed):
    """Random covering fractions of three particles in two slots, ``eps[0] + eps[1] <= 1``,
    fully covered, cut and empty cells, particles straddling the periodic x boundary."""
    rng = np.random.default_rng(seed)
    nz, ny, nx = shape
    eps = np.zeros((2,) + shape, np.float32)
    ids = np.full((2,) + shape, -1, np.int32)
    z, y, x = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    first = (y < ny // 2) & ((x < 20) | (x > nx - 15))
    eps[0][first] = rng.choice([1.0, 0.8, 0.35], size=first.sum())
    ids[0][first] = np.where(x[first] < 60, 0, 1)
    second = first & (eps[0] < 1.0) & (z % 2 == 0)
    eps[1][second] = (1.0 - eps[0][second]) * rng.uniform(0.1, 1.0, second.sum())
    ids[1][second] = 2
    centres = np.array([[3.0, 5.0, 1.0], [nx - 4.0, 6.0, 2.0], [4.0, 7.0, nz / 2]])
    vels = 1e-2 * rng.standard_normal((3, 3))
    omegas = 1e-4 * rng.standard_normal((3, 3))  # |omega x r| < ~0.02 up to r = nz / 2
    return eps, ids, centres, vels, omegas


@pytest.mark.parametrize("size", ["small", "streamed"])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_psm_step_equals_the_reference_equations(size, dtype):
    # populations as in the BGK test (measured 7e-16 fp64, 4.5e-7 = 4 ulp fp32); forces and
    # torques: round-off of the sums over ~1e5 cells, fp64 measured 1.3e-14 of the largest
    # component (bound 1e-11); fp32 (float32 solid velocities and run sums) measured 2e-7
    # (bound 1e-6)
    f = _random_state(shape=(4, 12, 117), seed=23, dtype=dtype) if size == "small" \
        else _big_state(dtype, seed=23)
    nz, ny, nx = f.shape[1:]
    eps, ids, centres, vels, omegas = _solid_slots((nz, ny, nx), seed=29)
    period = np.array([nx, ny, nz], dtype=np.float64)
    acc = np.zeros((3, 3, 6))
    g = np.zeros_like(f)
    psm_step(f, g, 0.8, 1.0 / 0.8, eps, ids, centres, vels, omegas, period,
             np.array([0, nx, 0, ny]), acc, U2_LIMIT, np.zeros(nz))
    ref, ref_acc = _psm_reference(f, 0.8, eps, ids, centres, vels, omegas, period)
    err = np.abs(g - ref).max() / np.abs(ref).max()
    assert err < (1e-13 if dtype == np.float64 else 1e-6)
    got = acc.sum(axis=0)
    bound = 1e-11 if dtype == np.float64 else 1e-6
    assert np.abs(got - ref_acc).max() < bound * np.abs(ref_acc).max()


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("collision", ["bgk", "psm"])
def test_unstable_cells_are_counted_from_the_pre_collision_moments_of_the_box_cells_only(
        collision, dtype):
    # Per z plane the kernel counts the cells of its box whose moments of the pulled
    # populations (Eqs. 11-12) have rho <= 0, u.u above the limit, or a NaN, and no other
    # cell: NaN in the populations that only cells outside the box pull (as the cells inside
    # a platen, or a block's ghost layers) is not counted. The limit sits in the middle of
    # the widest gap between the box cells' u.u near their median, so that rounding (fp64
    # reassociation, 1e-16; fp32 arithmetic, 1e-7) cannot move a cell across it: the counts
    # must be exact.
    f = _random_state(shape=(4, 12, 117), seed=31, dtype=dtype)
    nz, ny, nx = f.shape[1:]
    box = np.array([3, 100, 2, 9])
    f[:, :, 0, :] = np.nan         # pulled by the rows y = 11, 0, 1 only
    f[:, :, :, 116] = np.nan       # by the columns x = 115, 116, 0 only
    _, rho, u = _moments(_pull(f))
    inside = (slice(None), slice(box[2], box[3]), slice(box[0], box[1]))
    rho, u2 = rho[inside], (u[inside] ** 2).sum(axis=-1)
    ranked = np.sort(u2.ravel())
    middle = slice(len(ranked) // 3, 2 * len(ranked) // 3)
    k = middle.start + int(np.argmax(np.diff(ranked[middle])))
    limit = 0.5 * (ranked[k] + ranked[k + 1])
    stats = np.full(nz, -1.0)
    g = np.zeros_like(f)
    if collision == "bgk":
        bgk_step(f, g, 1.0 / 0.7, 1.0 / 0.7, box, limit, stats)
    else:
        eps, ids, centres, vels, omegas = _solid_slots((nz, ny, nx), seed=37)
        psm_step(f, g, 0.8, 1.0 / 0.8, eps, ids, centres, vels, omegas,
                 np.array([nx, ny, nz], float), box, np.zeros((3, 3, 6)), limit, stats)
    assert np.isfinite(rho).all() and not np.isfinite(g).all()
    expected = ((rho <= 0.0) | (u2 > limit)).sum(axis=(1, 2))
    assert 0 < expected.sum() < rho.size
    np.testing.assert_array_equal(stats, expected)


@pytest.mark.parametrize("collision", ["bgk", "psm"])
def test_fp32_collision_keeps_the_mass_without_bias(collision):
    # An fp32 step adds a mean (w0 + 6 w1 + 8 w7 - 1) omega drho per cell: the nearest
    # float32 weights gave +7.6e-9 drho per cell and step here; lattice.W_FP32 sums to 1,
    # measured -6e-10 (unbiased round-off of 65,536 random cells at rest). Bound 2e-9.
    from lbm.solver import FluidSolver
    from lbm.units import UnitConverter

    units = UnitConverter.from_tau(dx=0.123e-6, nu=1.12e-6, rho=1000.0, tau=0.9)
    nx, ny, nz = shape = (64, 64, 16)
    rng = np.random.default_rng(0)
    solver = FluidSolver(shape, units, walls=False, precision="fp32")
    drho = 1e-4 * (1.0 + 0.5 * rng.random((nz, ny, nx)))
    speed = 1e-4 * rng.standard_normal((nz, ny, nx, 3)) * units.dx / units.dt
    solver.set_equilibrium(1.0 + drho, speed)
    if collision == "psm":  # a sphere covering part of the box, at rest
        solver.set_particles(np.array([[32.0, 32.0, 8.0]]) * units.dx, np.zeros((1, 3)),
                             np.zeros((1, 3)), np.array([6.0 * units.dx]))
    mass0 = solver.density_lu().sum()
    steps = 10
    solver.step(steps)
    bias = (solver.density_lu().sum() - mass0) / (steps * nx * ny * nz * drho.mean())
    assert abs(bias) < 2e-9
