"""Unit conversion: Table 1 numbers (validation.md) and exact round trips."""

import math

import numpy as np
import pytest

from lbm.units import UnitConverter

TABLE1 = dict(dx=0.123e-6, nu=1.12e-6, rho=1000.0)


def test_table1_tau_one_gives_paper_time_step_and_compressibility():
    u = UnitConverter.from_tau(tau=1.0, **TABLE1)
    # validation.md quotes 2.25e-9 s and 1.0e-6 1/Pa to 3 and 2 significant figures
    assert u.dt == pytest.approx(2.25e-9, rel=2e-3)
    assert u.beta == pytest.approx(1.0e-6, rel=1e-2)
    assert u.tau == pytest.approx(1.0, rel=1e-14)


def test_compressibility_and_tau_constructors_agree():
    a = UnitConverter.from_tau(tau=1.7, **TABLE1)
    b = UnitConverter.from_compressibility(beta=a.beta, **TABLE1)
    assert b.dt == pytest.approx(a.dt, rel=1e-14)
    assert b.tau == pytest.approx(1.7, rel=1e-14)


def test_table2_compressibility_range_maps_to_tau_one_to_three():
    lo = UnitConverter.from_compressibility(beta=9.65e-7, **TABLE1)
    hi = UnitConverter.from_compressibility(beta=2.40e-5, **TABLE1)
    assert 0.95 < lo.tau < 1.05 and 2.8 < hi.tau < 3.2


def test_lattice_viscosity_is_tau_minus_half_over_three():
    u = UnitConverter.from_tau(tau=0.8, **TABLE1)
    assert u.nu_lu == pytest.approx(0.1, rel=1e-14)
    assert u.cs == pytest.approx(u.dx / u.dt / math.sqrt(3.0), rel=1e-15)


@pytest.mark.parametrize("name", ["length", "time", "velocity", "angular_velocity", "density",
                                  "mass", "pressure", "stress", "force", "torque"])
def test_conversions_round_trip(name):
    u = UnitConverter.from_tau(tau=1.3, **TABLE1)
    x = np.array([1e-3, 2.5, -7.0])
    to_lu, to_si = getattr(u, f"{name}_to_lu"), getattr(u, f"{name}_to_si")
    np.testing.assert_allclose(to_si(to_lu(x)), x, rtol=1e-14)


def test_force_scale_is_density_dx4_over_dt2():
    u = UnitConverter.from_tau(tau=1.0, **TABLE1)
    assert u.force_to_si(1.0) == pytest.approx(u.rho * u.dx**4 / u.dt**2, rel=1e-14)
    assert u.torque_to_si(1.0) == pytest.approx(u.rho * u.dx**5 / u.dt**2, rel=1e-14)


def test_pressure_is_relative_to_reference_density():
    u = UnitConverter.from_tau(tau=1.0, **TABLE1)
    assert u.density_lu_to_pressure_si(1.0) == 0.0
    # d rho / rho = beta dp  (Eq. 19)
    assert u.density_lu_to_pressure_si(1.001) == pytest.approx(0.001 / u.beta, rel=1e-12)
    assert u.pressure_si_to_density_lu(123.0) == pytest.approx(1.0 + 123.0 * u.beta, rel=1e-14)


@pytest.mark.parametrize("tau", [0.5, 0.3, -1.0])
def test_tau_at_or_below_half_is_rejected_with_the_fix(tau):
    with pytest.raises(ValueError, match="tau"):
        UnitConverter.from_tau(tau=tau, **TABLE1)


def test_the_constructor_refuses_scales_that_round_tau_to_one_half():
    with pytest.raises(ValueError, match="tau = 0.5, not above 0.5"):
        UnitConverter(dx=1.0, nu=1e-18, rho=1.0, dt=1.0)


def test_nonpositive_inputs_are_rejected_by_name():
    with pytest.raises(ValueError, match="dx"):
        UnitConverter.from_tau(dx=0.0, nu=1e-6, rho=1000.0, tau=1.0)
    with pytest.raises(ValueError, match="beta"):
        UnitConverter.from_compressibility(dx=1e-6, nu=1e-6, rho=1000.0, beta=-1.0)
