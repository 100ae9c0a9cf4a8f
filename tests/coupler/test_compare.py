"""``coupler.compare`` (pure logic): the two pore pressures of Fig. 10 share their zero."""

from types import SimpleNamespace

import numpy as np

from coupler.compare import coupled_label, cv_pore_pressure, pore_pressure_rise


def test_dem_lbm_pore_pressure_is_compared_as_a_rise_from_the_initial_pore_pressure():
    # a coupled run whose fluid went in at u0 = 170 Pa ([coupling] initial_pore_pressure) and
    # a DEM-CV run at sigma_c = 50 Pa whose side stress fell by 20 Pa: both read +20 Pa
    coupled = SimpleNamespace(timeseries={"pore_pressure": np.array([170.0, 181.0, 190.0])})
    cv = SimpleNamespace(attrs={"confining_stress": 50.0},
                         timeseries={"wall_sxx": np.array([50.0, 38.0, 30.0])})
    np.testing.assert_array_equal(pore_pressure_rise(coupled), [0.0, 11.0, 20.0])
    assert pore_pressure_rise(coupled)[-1] == cv_pore_pressure(cv)[-1]


def test_a_coupled_curve_is_labelled_by_its_b_value_where_one_was_measured():
    """The paper labels its curves by Skempton's B; a run without a B-value test of its
    specimen (summary ``B`` stored as "none") keeps its compressibility alone."""
    measured = SimpleNamespace(summary={"B": np.float64(0.9541)})
    assert coupled_label(9.65e-7, measured) == "DEM-LBM beta=9.65e-07, B=0.954"
    for summary in ({"B": "none"}, {}):
        assert coupled_label(2.4e-5, SimpleNamespace(summary=summary)) == "DEM-LBM beta=2.4e-05"
