"""The lattice decomposed over MPI ranks (lbm.parallel) equals the serial lattice.

Launches ``mpirun`` on ``tests/lbm/mpi_lattice_check.py`` (32 x 32 x 8, 200 steps, perturbed
Taylor-Green flow; five PSM spheres straddling block faces, the periodic boundaries and a
block corner). Bounds, checked by the script on rank 0 (see its docstring):

* populations bit-identical with y-only decompositions (every owned cell does the serial
  arithmetic), fluid only or with spheres, fp64 BGK and fp32 TRT + body force;
* with x decomposed too (2 x 2) and spheres: within 1e-13 of the largest population (fluid
  cells of rows cut by an x face take the kernel's BGK row path instead of the PSM one, a
  1-ulp fast-math difference; measured ~3e-15 relative); fluid only: bit-identical;
* particle forces and torques within 1e-13 (exact centres) / 1e-11 (generic centres) of the
  largest, global mass within 1e-13 relative, momentum within 1e-11 of sum |rho u|.

Timing (warm numba cache, loaded 2-core machine): about 8 s for 2 ranks, 15-20 s for 4.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = Path(__file__).with_name("mpi_lattice_check.py")
MPIRUN = shutil.which("mpirun")


def _launch(ranks, *args, timeout=150):
    cmd = [MPIRUN]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.append("--allow-run-as-root")
    cmd += ["--oversubscribe", "-np", str(ranks), sys.executable, str(SCRIPT), *args]
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1",
               OMPI_MCA_rmaps_base_oversubscribe="1",
               OMPI_MCA_mpi_yield_when_idle="1",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=timeout)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    assert lines, f"no report from {' '.join(cmd)} (exit {proc.returncode}):\n" \
                  f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    report = json.loads(lines[-1])
    bad = [c for c in report["cases"] if not c["ok"]]
    assert not bad and proc.returncode == 0, json.dumps(bad or report, indent=1)
    return report


pytestmark = [pytest.mark.mpi,
              pytest.mark.skipif(MPIRUN is None, reason="mpirun not found on PATH "
                                 "(install Open MPI to run the decomposition tests)")]


@pytest.fixture(scope="module", autouse=True)
def warm_numba_cache():
    """Compile (or load) every kernel the script uses once, in this process, so that the 2-4
    MPI processes load them from the numba cache instead of compiling them concurrently on
    the shared cores (a kernel edit elsewhere invalidates the cache)."""
    import numpy as np

    from lbm.solver import FluidSolver
    from lbm.units import UnitConverter

    units = UnitConverter.from_tau(dx=2.0**-20, nu=1.0e-6, rho=1000.0, tau=0.8)
    for prec, coll, spheres in (("fp64", "bgk", False), ("fp64", "bgk", True),
                                ("fp32", "trt", True)):
        s = FluidSolver((8, 8, 4), units, precision=prec, collision=coll, walls=False)
        s.set_equilibrium(np.ones((4, 8, 8)), np.zeros((4, 8, 8, 3)))
        if spheres:
            s.set_particles([[4 * units.dx] * 3], [[0.0] * 3], [[0.0] * 3], [2 * units.dx])
        s.set_body_force(np.full(3, 1e-9) if coll == "trt" else np.zeros(3))
        s.step(1)
        s.velocity_si()


def test_two_ranks_along_y_are_bit_identical_to_serial():
    report = _launch(2)
    for case in report["cases"]:
        assert case["dims"] == [1, 2]
        assert case["populations_bitwise_equal"], case


def test_four_ranks_along_y_and_two_by_two_match_serial():
    report = _launch(4, "--dims", "1x4", "--cases", "psm")
    report["cases"] += _launch(4, "--dims", "2x2", "--cases", "fluid,psm")["cases"]
    for case in report["cases"]:
        if case["dims"] == [1, 4] or not case["spheres"]:
            assert case["populations_bitwise_equal"], case
        else:   # x cut: 1-ulp row-path differences only, never in solid cells
            first = case["first_step"]     # after one step, before the differences spread
            assert first["differing_cells_in_split_rows"] == first["differing_cells"], case
            assert first["differing_cells_solid"] == 0, case


def test_platens_across_ranks_are_refused_clearly():
    from lbm.parallel import ParallelFluid
    from lbm.units import UnitConverter

    units = UnitConverter.from_tau(dx=1e-6, nu=1e-6, rho=1000.0, tau=0.8)
    with pytest.raises(NotImplementedError, match="platens"):
        ParallelFluid((16, 16, 4), units, walls=True)


def test_blocks_cover_the_axis_once_and_default_split_is_along_y():
    from lbm.parallel import block_range, default_dims

    for n, p in ((825, 7), (32, 4), (10, 3)):
        ranges = [block_range(n, p, i) for i in range(p)]
        assert ranges[0][0] == 0 and ranges[-1][1] == n
        assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:], strict=False))
        assert max(b - a for a, b in ranges) - min(b - a for a, b in ranges) <= 1
    assert default_dims(4, (825, 825, 13)) == (1, 4)
    assert default_dims(4, (32, 16, 8)) == (2, 2)
