"""The coupled undrained biaxial test on 2 MPI ranks against the same run on one.

``mpirun -np 2 demlbm biaxial CONFIG --mode coupled`` on the 64-particle specimen of
``conftest.py`` (real LIGGGHTS on both ranks, processor grid 1 x 2 x 1, lattice in two y
blocks) to 0.2% axial strain, compared sample by sample with the serial run.

What differs, and the bounds: the lattice is bit-identical given the same particles
(``tests/lbm/test_parallel.py``), and particle forces are rank sums (round-off). LIGGGHTS
does not restart the serially written specimen identically on two processors: a contact
cut by the processor boundary comes back without its hysteretic history on one side
(measured on the 100-particle specimen at step 0: p' 53.0 Pa on 2 ranks, 50.0 Pa on 1),
so the skeleton starts different (the first sample, at zero strain, is not compared; demo
case: p' 59.4 Pa on 2 ranks, 50.1 Pa on 1) and the runs converge under shear. Bounds from
the second sample on: pore pressure within 5% of its largest value, p' and q within 5% of
the largest p' (demo case, 0.1-0.4% strain: 2.4%, 0.7% and 2.3%); the fluid mass between
the platens is conserved to 1e-12.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from tests.coupler.test_coupled_runs import _copy_specimen, coupled_config

ROOT = Path(__file__).resolve().parents[2]
MPIRUN = shutil.which("mpirun")

pytestmark = [pytest.mark.slow, pytest.mark.mpi,
              pytest.mark.skipif(MPIRUN is None, reason="mpirun not found on PATH")]


def _write_toml(config, path):
    """The test config as a TOML file for the command line."""
    import dataclasses

    lines = []
    for name, table in dataclasses.asdict(config).items():
        if not isinstance(table, dict):
            continue
        lines.append(f"[{name}]")
        for key, value in table.items():
            if value is None:
                continue
            lines.append(f"{key} = {value!r}".replace("'", '"').replace("True", "true")
                         .replace("False", "false"))
    path.write_text("\n".join(lines) + "\n")


def _series(path):
    with h5py.File(path, "r") as h5:
        return {k: h5["timeseries"][k][...] for k in ("axial_strain", "p", "q",
                                                      "pore_pressure", "fluid_mass_change_rel")}


def test_two_rank_coupled_run_matches_the_serial_run(prepared, tmp_path):
    from coupler.undrained import run_undrained_biaxial

    base = prepared[0]
    serial = coupled_config(base, run={"output_dir": str(tmp_path / "serial")})
    parallel = coupled_config(base, run={"output_dir": str(tmp_path / "parallel")})
    for cfg in (serial, parallel):
        _copy_specimen(base, cfg)
    reference = run_undrained_biaxial(serial)
    toml = tmp_path / "parallel.toml"
    _write_toml(parallel, toml)
    cmd = [MPIRUN]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.append("--allow-run-as-root")
    cmd += ["--oversubscribe", "-np", "2", sys.executable, "-m", "coupler.cli", "biaxial",
            str(toml), "--mode", "coupled"]
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMPI_MCA_mpi_yield_when_idle="1",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    one, two = _series(reference["output"]), _series(tmp_path / "parallel" /
                                                     Path(reference["output"]).name)
    assert len(one["p"]) == len(two["p"]) >= 4
    np.testing.assert_allclose(two["axial_strain"], one["axial_strain"], rtol=1e-3)
    scale_u, scale_p = np.abs(one["pore_pressure"]).max(), one["p"].max()
    for key, scale in (("pore_pressure", scale_u), ("p", scale_p), ("q", scale_p)):
        assert np.abs(two[key][1:] - one[key][1:]).max() < 0.05 * scale, key
    assert np.abs(two["fluid_mass_change_rel"]).max() < 1e-12
