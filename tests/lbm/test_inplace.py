"""The in-place (AA pattern) scheme against the two-grid pull scheme: same steps to rounding
(periodic lattices, and with moving platens that cross nodes), exact layout round trips,
bit-identical restarts."""

import numpy as np
import pytest

import lbm.inplace
from lbm.inplace import InPlacePopulations
from lbm.lattice import Q
from lbm.solver import FluidSolver, PlatenState
from lbm.units import UnitConverter

UNITS = UnitConverter.from_tau(dx=0.123e-6, nu=1.12e-6, rho=1000.0, tau=0.8)
DX = UNITS.dx
# 1100 cells along x: more than one row block (lbm.kernels.rows.S) per row; 7 along y, so
# that the spheres of _periodic (radius up to 2.4) do not reach their own periodic image
SHAPE = (1100, 7, 4)
#: largest |difference| allowed between the schemes, relative to the largest value compared
#: (populations, forces, pore pressures, mass; momentum: relative to sum |rho u|): a few
#: roundings of the storage type (the two schemes compile the same cell code into different
#: loops). Measured: at most 3.1e-15 (fp64) and 2.0e-7 (fp32)
ROUNDING = {"fp64": 1e-13, "fp32": 1e-5}


def _periodic(scheme, precision, spheres=True):
    rng = np.random.default_rng(7)
    s = FluidSolver(SHAPE, UNITS, walls=False, precision=precision, scheme=scheme,
                    collision="trt" if precision == "fp32" else "bgk")
    nx, ny, nz = SHAPE
    rho = 1.0 + 1e-3 * rng.standard_normal((nz, ny, nx))
    vel = UNITS.velocity_to_si(1e-3 * rng.standard_normal((nz, ny, nx, 3)))
    s.set_equilibrium(rho, vel)
    if spheres:
        centres = np.array([[3.2, 2.1, 1.7], [550.0, 3.9, 2.2], [1098.6, 0.4, 3.5]])
        s.set_particles(centres * DX, UNITS.velocity_to_si(1e-3 * rng.standard_normal((3, 3))),
                        UNITS.angular_velocity_to_si(1e-3 * rng.standard_normal((3, 3))),
                        np.array([2.4, 2.0, 1.6]) * DX)
    s.set_body_force(UNITS.force_to_si(np.array([2e-6, -1e-6, 5e-7])) / DX**3)
    return s


@pytest.mark.parametrize("precision", ["fp64", "fp32"])
@pytest.mark.parametrize("spheres", [False, True])
def test_in_place_steps_equal_the_pull_steps(precision, spheres):
    aa, pull = (_periodic(scheme, precision, spheres) for scheme in ("aa", "pull"))
    assert aa.scheme == "aa" and pull.scheme == "pull"
    for steps in (1, 2, 2):     # odd and even step counts
        aa.step(steps)
        pull.step(steps)
        f_aa, f_pull = aa.state()["f"], pull.state()["f"]
        scale = np.abs(f_pull).max()
        assert np.abs(f_aa.astype(np.float64) - f_pull).max() <= ROUNDING[precision] * scale
        if spheres:
            fa, fp = aa.particle_forces_si(), pull.particle_forces_si()
            assert np.abs(fa - fp).max() <= ROUNDING[precision] * np.abs(fp).max()
        rho = pull.density_lu()[..., None]
        momentum_l1 = np.abs(rho * pull.units.velocity_to_lu(pull.velocity_si())).sum()
        np.testing.assert_allclose(aa.fluid_momentum_lu(), pull.fluid_momentum_lu(),
                                   rtol=0, atol=ROUNDING[precision] * momentum_l1)


@pytest.mark.parametrize("precision", ["fp64", "fp32"])
def test_the_particle_free_kernel_equals_the_general_one_bit_for_bit(precision, monkeypatch):
    """Without particles the solver steps :func:`lbm.kernels.inplace.inplace_fluid_step`,
    compiled under another machine scheduler (lbm.kernels.FLUID_SCHEDULER): instruction
    order alone, so the same floating-point results as :func:`inplace_step` with ``psm``
    False, to the bit."""
    fluid = _periodic("aa", precision, spheres=False)
    general = _periodic("aa", precision, spheres=False)
    fluid.step(3)

    def general_step(buf, stride, nz, ny, nx, odd, tau, omega_m, *args):
        lbm.inplace.inplace_step(buf, stride, nz, ny, nx, odd, tau, omega_m, False, *args)

    monkeypatch.setattr(lbm.inplace, "inplace_fluid_step", general_step)
    general.step(3)
    np.testing.assert_array_equal(fluid.state()["f"], general.state()["f"])
    assert np.abs(fluid.state()["f"]).max() > 0.0


@pytest.mark.parametrize("streamed", [False, True])
def test_layouts_round_trip_exactly(streamed):
    rng = np.random.default_rng(1)
    store = InPlacePopulations((3, 4, 5), np.float64)
    f = rng.standard_normal((Q, 3, 4, 5))
    store.assign(f, streamed=streamed)
    assert store.streamed is streamed
    np.testing.assert_array_equal(store.array(), f)


def test_in_place_restart_continues_bit_identically_after_an_odd_step():
    a = _periodic("aa", "fp64")
    a.step(3)
    saved = a.state()
    assert bool(saved["f_streamed"])
    a.step(4)
    b = _periodic("aa", "fp64")
    b.load_state(saved)
    b.step(4)
    np.testing.assert_array_equal(a.state()["f"], b.state()["f"])
    np.testing.assert_array_equal(a.particle_forces_si(), b.particle_forces_si())


def _with_platens(scheme, precision, walls):
    rng = np.random.default_rng(11)
    s = FluidSolver((20, 18, 5), UNITS, walls=walls, precision=precision, scheme=scheme,
                    collision="trt" if precision == "fp32" else "bgk")
    s.set_equilibrium(1.0 + 1e-3 * rng.standard_normal((5, 18, 20)), np.zeros(3))
    # x platens move in, y platens out, at 0.04 lattice units: several node crossings
    v = UNITS.velocity_to_si(np.array([0.04, -0.04, -0.04, 0.04]))
    s.set_platens(PlatenState(position=np.array([2.6, 17.3, 3.4, 14.6]) * DX, velocity=v))
    centres = np.array([[6.0, 6.0, 2.0], [10.3, 9.5, 1.2], [13.9, 12.8, 3.9]])
    s.set_particles(centres * DX, UNITS.velocity_to_si(1e-2 * rng.standard_normal((3, 3))),
                    UNITS.angular_velocity_to_si(1e-2 * rng.standard_normal((3, 3))),
                    np.array([2.2, 2.6, 2.0]) * DX)
    return s


@pytest.mark.parametrize("precision", ["fp64", "fp32"])
@pytest.mark.parametrize("walls", ["xy", "y"])
def test_in_place_platens_equal_the_pull_platens(precision, walls):
    aa, pull = (_with_platens(scheme, precision, walls) for scheme in ("aa", "pull"))
    rect0 = pull._rect.copy()
    tol = ROUNDING[precision]
    for steps in (1, 14, 15):   # odd and even counts; the platens cross nodes on the way
        aa.step(steps)
        pull.step(steps)
        np.testing.assert_array_equal(aa._rect, pull._rect)
        f_aa, f_pull = aa.state()["f"], pull.state()["f"]
        fluid = (slice(None),) + pull.fluid_cells()
        scale = np.abs(f_pull).max()
        assert np.abs(f_aa[fluid].astype(np.float64) - f_pull[fluid]).max() <= tol * scale
        for name in ("particle_forces_si", "platen_forces_si", "platen_pore_pressures_si"):
            a, b = getattr(aa, name)(), getattr(pull, name)()
            known = np.isfinite(b)      # no x platens with walls "y": their pore pressure is NaN
            assert np.array_equal(np.isfinite(a), known), name
            assert np.abs(a[known] - b[known]).max() <= tol * np.abs(b[known]).max(), name
        assert abs(aa.fluid_mass_lu() - pull.fluid_mass_lu()) <= tol * pull.fluid_mass_lu()
    assert not np.array_equal(pull._rect, rect0)     # the platens did cross nodes


def test_default_scheme_and_bad_scheme():
    assert FluidSolver((8, 8, 4), UNITS).scheme == "aa"
    assert FluidSolver((8, 8, 4), UNITS, scheme="pull").scheme == "pull"
    with pytest.raises(ValueError, match="scheme"):
        FluidSolver((8, 8, 4), UNITS, walls=False, scheme="esoteric")


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_buffers_start_on_a_cache_line(dtype):
    """Invariant: the in-place buffer, every direction array in it, the kernels' row buffer and
    every row in it, the pull scheme's and the solids' arrays, and arrays of any size from
    ``empty_on_line`` and ``full_on_line`` start on a 64-byte line (numpy starts large
    arrays 16 bytes in)."""
    from numba import njit

    from lbm.kernels.intrinsics import LINE_BYTES
    from lbm.kernels.rows import NROW, S, row_buffer
    from lbm.kernels.stores import empty_on_line, full_on_line

    pops = InPlacePopulations((8, 6, 40), dtype)
    item = np.dtype(dtype).itemsize
    assert pops.buf.ctypes.data % LINE_BYTES == 0
    assert pops.buf.size == Q * pops.stride and (pops.stride * item) % LINE_BYTES == 0
    for n in (1, 7, 1000, 40_000):  # small ones from the heap at varying offsets, large by mmap
        part = empty_on_line(n, np.dtype(dtype))
        assert part.ctypes.data % LINE_BYTES == 0 and part.size == n and part.dtype == dtype
        whole = full_on_line((n, 3), dtype, 2)
        assert whole.ctypes.data % LINE_BYTES == 0 and whole.shape == (n, 3)
        assert whole.dtype == dtype and whole.flags.c_contiguous and (whole == 2).all()
    ob = njit(lambda like: row_buffer(like))(pops.buf)
    assert ob.dtype == dtype and ob.size == NROW * S
    assert ob.ctypes.data % LINE_BYTES == 0 and (S * item) % LINE_BYTES == 0
    precision = "fp64" if dtype == np.float64 else "fp32"
    pull = FluidSolver(SHAPE, UNITS, walls=False, precision=precision, scheme="pull")
    for a in (pull._f, pull._g, pull._eps, pull._ids):
        assert a.ctypes.data % LINE_BYTES == 0 and a.flags.c_contiguous
    assert pull._f.dtype == dtype and not pull._f.any() and (pull._ids == -1).all()
