"""The lattice decomposed over MPI ranks (lbm.parallel) equals the serial lattice.

Periodic lattice: launches ``mpirun`` on ``tests/lbm/mpi_lattice_check.py`` (32 x 32 x 8,
200 steps, perturbed Taylor-Green flow; five PSM spheres straddling block faces, the periodic
boundaries and a block corner). Bounds, checked by the script on rank 0 (see its docstring):

* populations bit-identical with y-only decompositions (every owned cell does the serial
  arithmetic), fluid only or with spheres, fp64 BGK and fp32 TRT + body force;
* with x decomposed too (2 x 2) and spheres: within 1e-13 of the largest population (fluid
  cells of rows cut by an x face take the kernel's BGK row path instead of the PSM one, a
  1-ulp fast-math difference; measured ~3e-15 relative); fluid only: bit-identical;
* particle forces and torques within 1e-13 (exact centres) / 1e-11 (generic centres) of the
  largest, global mass within 1e-13 relative, momentum within 1e-11 of sum |rho u|;
* the instability check's count of unstable cells, per plane summed over the ranks, in one
  more step whose Mach limit is the fluid's median speed, equals the serial one (to 2 cells
  where the populations differ by round-off): each rank counts its owned cells only, never
  a ghost cell.

Moving platens: ``tests/lbm/mpi_walls_check.py`` (30 x 36 x 6, 200 steps, four platens moving
and sliding across block faces, re-placed every 10 steps, five spheres; see its docstring):
populations bit-identical along y (1e-13 of the largest with x cut), fluid mass (strip books
summed over ranks) and pore pressure within 1e-13 relative, platen and particle forces within
1e-12 of the largest, the instability check's counts of the owned fluid cells summed over the
ranks as the serial ones (equal along y); a decomposed checkpoint (and a serial one)
continues bit-identically.
In place the same holds in fp32 (the coupled runs' ``[fluid] precision``).

Timing (warm numba cache, loaded 2-core machine): about 8 s for 2 ranks, 15-20 s for 4.
"""

import json
import subprocess
from pathlib import Path

import pytest

from lbm.launch import MPIRUN, ROOT, parallel_command

SCRIPT = Path(__file__).with_name("mpi_lattice_check.py")
WALLS_SCRIPT = Path(__file__).with_name("mpi_walls_check.py")


def _launch(ranks, *args, timeout=150, script=SCRIPT):
    cmd, env = parallel_command(ranks, [str(script), *args])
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

    from lbm.solver import FluidSolver, PlatenState
    from lbm.units import UnitConverter

    units = UnitConverter.from_tau(dx=2.0**-20, nu=1.0e-6, rho=1000.0, tau=0.8)
    for prec, coll, spheres in (("fp64", "bgk", False), ("fp64", "bgk", True),
                                ("fp32", "trt", True)):
        s = FluidSolver((8, 8, 4), units, precision=prec, collision=coll, walls=False,
                        scheme="pull")    # the kernels of ParallelFluid
        s.set_equilibrium(np.ones((4, 8, 8)), np.zeros((4, 8, 8, 3)))
        if spheres:
            s.set_particles([[4 * units.dx] * 3], [[0.0] * 3], [[0.0] * 3], [2 * units.dx])
        s.set_body_force(np.full(3, 1e-9) if coll == "trt" else np.zeros(3))
        s.step(1)
        s.velocity_si()
    w = FluidSolver((10, 10, 4), units, walls=True, scheme="pull")    # wall pass, node covering
    w.set_particles([[5 * units.dx] * 3], [[0.0] * 3], [[0.0] * 3], [2 * units.dx])
    w.step(1)
    w.set_platens(PlatenState(np.array([2.6, 7.4, 2.6, 7.4]) * units.dx, np.zeros(4)))
    w.step(1)


def test_two_ranks_along_y_are_bit_identical_to_serial():
    report = _launch(2)
    for case in report["cases"]:
        assert case["dims"] == [1, 2]
        assert case["populations_bitwise_equal"], case


def test_four_ranks_along_y_and_two_by_two_match_serial():
    report = _launch(4, "--dims", "1x4", "--cases", "psm")
    report["cases"] += _launch(4, "--dims", "2x2", "--cases", "fluid,psm,psm_generic")["cases"]
    for case in report["cases"]:
        if case["dims"] == [1, 4] or not case["spheres"]:
            assert case["populations_bitwise_equal"], case
        elif case["generic"]:
            # fp32, centres at irrational fractions: an image's local centre rounds, so solid
            # cells differ by float32 ulps too (measured: 184 of 1603 differing cells after
            # one step); _launch asserted its bounds: populations within 16 float32
            # epsilons of the largest (measured 3), forces within 64 (measured 7.6)
            continue
        else:   # x cut: 1-ulp row-path differences only, never in solid cells
            first = case["first_step"]     # after one step, before the differences spread
            assert first["differing_cells_in_split_rows"] == first["differing_cells"], case
            assert first["differing_cells_solid"] == 0, case


def test_moving_platens_on_two_ranks_are_bit_identical_to_serial():
    (case,) = _launch(2, script=WALLS_SCRIPT)["cases"]
    assert case["dims"] == [1, 2] and case["rect_final"] != case["rect_start"]
    assert case["populations_bitwise_equal"] and case["restart_bitwise_equal"], case


def test_moving_platens_on_four_ranks_match_serial():
    report = _launch(4, "--dims", "1x4,2x2", script=WALLS_SCRIPT)
    by_dims = {tuple(c["dims"]): c for c in report["cases"]}
    assert by_dims[1, 4]["populations_bitwise_equal"], by_dims[1, 4]
    assert by_dims[2, 2]["populations_max_abs_diff"] <= by_dims[2, 2]["bound_populations_abs"]


def test_in_place_platens_on_two_and_four_ranks_are_bit_identical_to_serial():
    """The in-place scheme (``scheme="aa"``) against the serial in-place solver; 202 steps, so
    the restart checkpoint (step 101) falls after an odd step, between its two exchanges'
    pair of steps."""
    for ranks in (2, 4):
        (case,) = _launch(ranks, "--scheme", "aa", "--steps", "202", script=WALLS_SCRIPT)["cases"]
        assert case["dims"] == [1, ranks] and case["rect_final"] != case["rect_start"]
        assert case["populations_bitwise_equal"] and case["restart_bitwise_equal"], case
        assert case["serial_restart_max_abs_diff"] == 0.0, case


def test_in_place_fp32_platens_on_two_ranks_are_bit_identical_to_serial():
    """The coupled runs' ``[fluid] precision = "fp32"`` on MPI: the same checks in float32."""
    (case,) = _launch(2, "--scheme", "aa", "--precision", "fp32", "--steps", "202",
                      script=WALLS_SCRIPT)["cases"]
    assert case["precision"] == "fp32" and case["rect_final"] != case["rect_start"]
    assert case["populations_bitwise_equal"] and case["restart_bitwise_equal"], case
    assert case["serial_restart_max_abs_diff"] == 0.0, case


def test_spheres_moving_under_a_kept_mapping_on_two_ranks_are_bit_identical_to_serial():
    """``remap_distance_lu`` (the coupled runs' ``[coupling] remap_distance``) on MPI: the
    spheres move at every step, with changing velocities, each rank keeps its mapping until
    a sphere has moved 0.02 cells, as the serial solver does, at the same steps; restarts
    bit-identical, from a checkpoint taken between two mappings."""
    (case,) = _launch(2, "--scheme", "aa", "--remap-distance", "0.02", "--steps", "202",
                      script=WALLS_SCRIPT)["cases"]
    assert case["populations_bitwise_equal"] and case["restart_bitwise_equal"], case
    assert case["serial_restart_max_abs_diff"] == 0.0, case
    assert case["mappings"] == case["mappings_serial"] and case["checkpoint_between_mappings"]
    assert 10 < case["mappings"] < 101, case  # re-mapped, but not at every step


def test_in_place_fluid_and_spheres_on_two_ranks_are_bit_identical_to_serial():
    report = _launch(2, "--scheme", "aa", "--steps", "201")
    for case in report["cases"]:
        assert case["dims"] == [1, 2] and case["populations_bitwise_equal"], case


def test_in_place_scheme_refuses_x_blocks():
    from mpi4py import MPI

    from lbm.parallel import ParallelFluid
    from lbm.units import UnitConverter

    units = UnitConverter.from_tau(dx=1e-6, nu=1e-6, rho=1000.0, tau=0.8)
    with pytest.raises(ValueError, match="decomposes y only"):
        ParallelFluid((16, 16, 4), units, comm=MPI.COMM_SELF, dims=(2, 1), scheme="aa")


def test_unknown_walls_are_refused_clearly():
    from lbm.parallel import ParallelFluid
    from lbm.units import UnitConverter

    units = UnitConverter.from_tau(dx=1e-6, nu=1e-6, rho=1000.0, tau=0.8)
    with pytest.raises(ValueError, match="walls must be"):
        ParallelFluid((16, 16, 4), units, walls="z")


def test_blocks_cover_the_axis_once_and_default_split_is_along_y():
    from lbm.parallel import block_range, default_dims

    for n, p in ((825, 7), (32, 4), (10, 3)):
        ranges = [block_range(n, p, i) for i in range(p)]
        assert ranges[0][0] == 0 and ranges[-1][1] == n
        assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:], strict=False))
        assert max(b - a for a, b in ranges) - min(b - a for a, b in ranges) <= 1
    assert default_dims(4, (825, 825, 13)) == (1, 4)
    assert default_dims(4, (32, 16, 8)) == (2, 2)
