"""The particle-free kernels run compiled under another LLVM machine scheduler
(:data:`lbm.kernels.FLUID_SCHEDULER`). A scheduler orders instructions and changes no
arithmetic, so the results are the same as a build under LLVM's default scheduler, to the
bit (the in-place kernel: ``tests/lbm/test_inplace.py``)."""

import numpy as np
import pytest
from numba import njit

from lbm.kernels import OPT
from lbm.kernels.bgk import bgk_kernel, bgk_step
from lbm.lattice import Q

#: 1100 cells along x: more than one row block (lbm.kernels.rows.S) per row
SHAPE = (Q, 4, 7, 1100)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_pull_bgk_step_equals_a_build_under_the_default_scheduler(dtype):
    rng = np.random.default_rng(11)
    f = (1e-3 * rng.standard_normal(SHAPE)).astype(dtype)
    box = np.array([0, SHAPE[3], 0, SHAPE[2]])
    default_build = njit(parallel=True, **OPT)(bgk_kernel.py_func)    # not cached
    g_scheduled, g_default = np.empty_like(f), np.empty_like(f)
    bgk_step(f, g_scheduled, 1.25, 1.1, box, 1.0, np.zeros(SHAPE[1]))
    default_build(f, g_default, 1.25, 1.1, box, 1.0, np.zeros(SHAPE[1]))
    np.testing.assert_array_equal(g_scheduled, g_default)
    assert np.abs(g_scheduled - f).max() > 0.0
