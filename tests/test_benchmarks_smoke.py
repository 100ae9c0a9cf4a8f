"""Smoke tests of ``demlbm bench lbm`` (the harness runs on a tiny grid and reports every key)
and ``demlbm bench coupled`` (two short coupled runs of the demo specimen).

Asserts nothing about time (performance.md: tests never assert on time); the harness runs
without the peer (lbmpy, an optional extra) and fp32 so that even a cold numba cache stays
under 30 s. One test checks the force the two-particle peer kernel writes; it needs lbmpy and
is skipped without it.
"""

import json

import pytest

from benchmarks.lbm_bench import main
from lbm.launch import MPIRUN, ROOT

TOP_KEYS = {"bandwidth_gb_s", "cells", "threads", "shape", "kernels", "mapping_fraction_of_step"}
KERNEL_KEYS = {"name", "precision", "mlups", "bytes_per_update", "roofline_fraction",
               "peer_mlups", "peer_ratio"}


def test_bench_lbm_json_has_the_report_keys(capsys):
    code = main(["--json", "--shape", "16", "--no-peer", "--precisions", "fp64",
                 "--steps", "1", "--repetitions", "2",
                 "--bandwidth-bytes", "8000000", "--mapping-shape", "48x48x16",
                 "--mapping-spheres", "20"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0
    assert TOP_KEYS <= report.keys()
    assert report["shape"] == [16, 16, 16] and report["cells"] == 16**3
    assert report["machine_start"]["simd"] in ("avx512f", "avx2", "none")
    assert report["machine_start"]["llvm_cpu"]
    names = {(k["name"], k["precision"]) for k in report["kernels"]}
    assert names == {("bgk", "fp64"), ("psm", "fp64"), ("bgk_pull", "fp64"), ("psm_pull", "fp64")}
    for k in report["kernels"]:
        assert KERNEL_KEYS <= k.keys()
        assert k["scheme"] == ("pull" if k["name"].endswith("_pull") else "aa")
        assert k["bytes_per_update"] == {"fp64": 240, "fp32": 120}[k["precision"]] + (
            16 if k["name"].startswith("psm") else 0)
        assert len(k["mlups_per_repetition"]) == 2
        assert max(k["mlups_per_repetition"]) == pytest.approx(k["mlups"], rel=1e-12)


def test_peer_ratio_per_repetition_pairs_each_repetition_with_the_peers_next_one():
    # pure logic of the report (lbmpy is an optional extra): pair i = ours[i] / peer[i]
    from benchmarks.lbm_bench import _peer_entry

    peers = {"peer": {"mlups": 50.0, "mlups_with_ghost_copy": 45.0,
                      "mlups_per_repetition": [40.0, 50.0, 25.0]}}
    mine = {"mlups": 120.0, "mlups_per_repetition": [100.0, 120.0, 50.0]}
    out = _peer_entry("bgk", "fp64", peers, 30.0, mine)
    assert out["peer_ratio"] == pytest.approx(2.4)
    assert out["peer_ratio_per_repetition"] == pytest.approx([2.5, 2.4, 2.0])
    stopped = _peer_entry("psm", "fp64", peers, 30.0, {"mlups": 100.0,
                                                        "mlups_per_repetition": [100.0]})
    assert stopped["peer_ratio_per_repetition"] == pytest.approx([2.5])


def test_psm_entries_compare_with_both_peers_and_count_their_bytes():
    # pure logic: the second PSM peer (two particles per cell, force written) gets its own
    # fields; its bytes per update are 240 B of pdfs + B, Bs (2), u_s (6) read + F (6) written
    from benchmarks.lbm_bench import _peer_entry
    from benchmarks.lbmpy_peer import solid_bytes

    assert sum(solid_bytes("psm", "fp64").values()) == 4 * 8
    assert sum(solid_bytes("psm2", "fp64").values()) == (1 + 2 + 6 + 6) * 8
    assert sum(solid_bytes("psm2", "fp32").values()) == (1 + 2 + 6 + 6) * 4
    assert solid_bytes("srt", "fp64") == {}
    light = {"mlups": 40.0, "mlups_with_ghost_copy": 36.0, "mlups_per_repetition": [40.0, 30.0]}
    two = {"mlups": 16.0, "mlups_with_ghost_copy": 15.0, "mlups_per_repetition": [16.0, 10.0]}
    mine = {"mlups": 60.0, "mlups_per_repetition": [60.0, 50.0]}
    out = _peer_entry("psm", "fp64", {"peer": light, "peer_two": two}, 30.0, mine)
    assert out["peer_ratio"] == pytest.approx(1.5)
    assert out["peer_two_ratio"] == pytest.approx(3.75)
    assert out["peer_two_ratio_per_repetition"] == pytest.approx([3.75, 5.0])
    assert out["peer_bytes_per_update"] == 240 + 32
    assert out["peer_two_bytes_per_update"] == 240 + 120
    assert out["peer_two_name"] == "lbmpy psm2"
    assert "peer_two_mlups" not in _peer_entry("bgk", "fp64", {"peer": light}, 30.0, mine)


COUPLED_RUN_KEYS = {"ranks", "seconds_per_step", "lbm_steps_per_s", "step_time_split",
                    "lattice_time_split", "halo_fraction_of_step", "speedup", "efficiency"}


@pytest.mark.mpi
@pytest.mark.skipif(MPIRUN is None, reason="mpirun not found on PATH")
def test_bench_coupled_json_reports_both_rank_counts(tmp_path, capsys):
    # the demo specimen, 0.02% strain on 1 and 2 ranks: the harness, not the timing
    from benchmarks.coupled_scaling import main as bench_coupled

    code = bench_coupled(["--json", "--ranks", "1,2", "--strain", "2e-4",
                          "--workdir", str(tmp_path)])
    report = json.loads(capsys.readouterr().out)
    assert code == 0
    assert (report["precision"], report["scheme"]) == ("fp64", "aa")  # the demo config's
    assert [r["ranks"] for r in report["runs"]] == [1, 2]
    for run in report["runs"]:
        assert COUPLED_RUN_KEYS <= run.keys()
        assert run["lbm_steps"] > 0
    assert "halo" in report["runs"][1]["lattice_time_split"]


def test_bench_coupled_rejects_a_strain_beyond_the_config():
    from benchmarks.coupled_scaling import bench_config

    with pytest.raises(SystemExit, match="--strain"):
        bench_config(str(ROOT / "examples" / "demo.toml"), 1.0)


def test_dram_fraction_counts_the_copys_write_allocate():
    from benchmarks.roofline import dram_fraction

    # 100 MLUPS x 240 B = 24 GB/s against a copy counted at 36 GB/s that moved 54 GB/s
    assert abs(dram_fraction(100.0, 240, 36.0) - 24.0 / 54.0) < 1e-12
    assert dram_fraction(None, 240, 36.0) is None


def test_two_particle_peer_writes_the_force_of_eq_23_per_particle():
    # the bench's second PSM peer must do the per-cell work it is said to: a fluid at rest
    # (rho = 1, u = 0) around two solids moving at U_1, U_2 with weights B_1, B_2 gets the
    # force B_s rho (u - U_s) on each after one step (Eq. 23, our sign), to rounding.
    # Runs only with the bench extra (lbmpy), which CI does not install.
    pytest.importorskip("lbmpy")
    import numpy as np

    from benchmarks import lbmpy_peer

    kernel, _ = lbmpy_peer.build_kernel("psm2", "fp64", threads=1)
    f = lbmpy_peer.allocate("psm2", "fp64", (4, 4, 4))
    u1, u2 = np.array([1e-3, 0.0, 0.0]), np.array([0.0, -2e-3, 5e-4])
    f["B"][..., 0], f["Bs"][..., 0], f["Bs"][..., 1] = 0.7, 0.5, 0.2
    f["us"][..., :3], f["us"][..., 3:] = u1, u2
    lbmpy_peer.periodic_ghost_copy(f["src"])
    kernel(src=f["src"], dst=f["dst"], omega=1.0 / 0.8,
           **{k: v for k, v in f.items() if k not in ("src", "dst")})
    force = f["F"][1:-1, 1:-1, 1:-1].reshape(-1, 6)
    np.testing.assert_allclose(force[:, :3], np.broadcast_to(-0.5 * u1, (64, 3)), atol=1e-15)
    np.testing.assert_allclose(force[:, 3:], np.broadcast_to(-0.2 * u2, (64, 3)), atol=1e-15)
