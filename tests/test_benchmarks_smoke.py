"""Smoke test of ``demlbm bench lbm``: the harness runs on a tiny grid and reports every key.

Asserts nothing about time (performance.md: tests never assert on time); the peer (lbmpy, an
optional extra) and fp32 are skipped so that even a cold numba cache stays under 30 s.
"""

import json

from benchmarks.lbm_bench import main

TOP_KEYS = {"bandwidth_gb_s", "cells", "threads", "shape", "kernels", "mapping_fraction_of_step"}
KERNEL_KEYS = {"name", "precision", "mlups", "bytes_per_update", "roofline_fraction",
               "peer_mlups", "peer_ratio"}


def test_bench_lbm_json_has_the_report_keys(capsys):
    code = main(["--json", "--shape", "16", "--no-peer", "--precisions", "fp64",
                 "--steps", "1", "--repetitions", "1",
                 "--bandwidth-bytes", "8000000", "--mapping-shape", "48x48x16",
                 "--mapping-spheres", "20"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0
    assert TOP_KEYS <= report.keys()
    assert report["shape"] == [16, 16, 16] and report["cells"] == 16**3
    names = {(k["name"], k["precision"]) for k in report["kernels"]}
    assert names == {("bgk", "fp64"), ("psm", "fp64")}
    for k in report["kernels"]:
        assert KERNEL_KEYS <= k.keys()
        assert k["bytes_per_update"] == {"fp64": 240, "fp32": 120}[k["precision"]] + (
            16 if k["name"] == "psm" else 0)
