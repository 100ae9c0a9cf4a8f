"""The coupled undrained biaxial test on 2 MPI ranks against the same run on one.

``mpirun -np 2 demlbm biaxial CONFIG --mode coupled`` on the 64-particle specimen of
``conftest.py`` (real LIGGGHTS on both ranks, processor grid 1 x 2 x 1, lattice in two y
blocks) to 0.2% axial strain, compared sample by sample with the serial run.

What differs, and the bounds: the lattice is bit-identical given the same particles
(``tests/lbm/test_parallel.py``), and particle forces are rank sums (round-off). LIGGGHTS
reads the serially written specimen with the same contact history on both ranks once
``Liggghts.symmetrise_contact_history`` has repaired the sign of the hysteretic history
(without it: p' 61.0 Pa on 2 ranks, 50.0 on 1 at zero strain, 22 of 106 contacts on their
loading branch). Measured here, every sample from zero strain to 0.2% (282 LBM steps): p'
identical, q within 1.8e-16 of the largest p', pore pressure within 3.4e-17 of its largest
value. Bound: 1e-6 of those scales (round-off growth of a granular packing over a longer
run or another MPI build), and the fluid mass between the platens conserved to 1e-12.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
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
    """The test config as a TOML file for the command line (JSON spells the strings, numbers,
    booleans and lists of these tables as TOML does)."""
    lines = []
    for name, table in dataclasses.asdict(config).items():
        if not isinstance(table, dict):
            continue
        lines.append(f"[{name}]")
        lines += [f"{key} = {json.dumps(value)}" for key, value in table.items()
                  if value is not None]
    path.write_text("\n".join(lines) + "\n")


def _series(path):
    with h5py.File(path, "r") as h5:
        return {k: h5["timeseries"][k][...] for k in ("axial_strain", "p", "q",
                                                      "pore_pressure", "fluid_mass_change_rel")}


def _two_rank_command(config, toml, *options) -> tuple[list[str], dict]:
    """Command and environment of ``mpirun -np 2 demlbm biaxial TOML --mode coupled --json``."""
    _write_toml(config, toml)
    cmd = [MPIRUN]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.append("--allow-run-as-root")
    cmd += ["--oversubscribe", "-np", "2", sys.executable, "-m", "coupler.cli", "biaxial",
            str(toml), "--mode", "coupled", "--json", *options]
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMPI_MCA_mpi_yield_when_idle="1",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    return cmd, env


def _two_rank_biaxial(config, toml, *options) -> dict:
    """The 2-rank coupled run of ``config``; its summary (printed by rank 0 only)."""
    cmd, env = _two_rank_command(config, toml, *options)
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


def _kill_after_first_checkpoint(config, toml) -> None:
    """Start the 2-rank run of ``config`` and kill it (SIGKILL to its process group) as soon
    as its first checkpoint is complete (the state file is renamed into place last)."""
    from coupler.checkpoint import STATE_FILE, checkpoint_dir
    from coupler.undrained import result_path

    state = checkpoint_dir(result_path(config, config.fluid.compressibility))
    cmd, env = _two_rank_command(config, toml)
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 900
    while not (state / STATE_FILE).is_file():
        assert proc.poll() is None, "the run ended before its first checkpoint"
        assert time.monotonic() < deadline, "no checkpoint within 900 s"
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def test_two_rank_coupled_run_matches_the_serial_run(prepared, tmp_path):
    from coupler.undrained import run_undrained_biaxial

    base = prepared[0]
    serial = coupled_config(base, run={"output_dir": str(tmp_path / "serial")})
    parallel = coupled_config(base, run={"output_dir": str(tmp_path / "parallel")})
    for cfg in (serial, parallel):
        _copy_specimen(base, cfg)
    reference = run_undrained_biaxial(serial)
    summary = _two_rank_biaxial(parallel, tmp_path / "parallel.toml")
    one, two = _series(reference["output"]), _series(summary["output"])
    assert len(one["p"]) == len(two["p"]) >= 4
    np.testing.assert_allclose(two["axial_strain"], one["axial_strain"], rtol=1e-3)
    scale_u, scale_p = np.abs(one["pore_pressure"]).max(), one["p"].max()
    for key, scale in (("pore_pressure", scale_u), ("p", scale_p), ("q", scale_p)):
        assert np.abs(two[key] - one[key]).max() < 1e-6 * scale, key
    assert np.abs(two["fluid_mass_change_rel"]).max() < 1e-12


def test_two_rank_restart_matches_the_uninterrupted_two_rank_run(prepared, tmp_path):
    """Kill-and-restart on 2 ranks: the run killed after its first checkpoint (LBM step 100)
    and continued with ``--restart`` on 2 ranks ends where the uninterrupted 2-rank run ends.

    The lattice (global state) and the platen controller restart bit for bit; LIGGGHTS reads
    its restart file written on 2 ranks on the same 2 ranks (contact history repaired as
    for the specimen), with the platens re-created (their contact history and the neighbour
    order rebuilt), as in the serial restart test. Measured (282 LBM steps, killed at 100):
    final p' 2.1e-4, q 8.2e-5, pore pressure 3.0e-4 relative; larger than the serial
    restart's 1e-6 on p' and the pore pressure, not yet explained. Bound: 1e-3 relative,
    the serial restart test's."""
    base = prepared[0]
    whole = coupled_config(base, run={"output_dir": str(tmp_path / "whole")})
    killed = coupled_config(base, run={"output_dir": str(tmp_path / "killed")})
    for cfg in (whole, killed):
        _copy_specimen(base, cfg)
    reference = _two_rank_biaxial(whole, tmp_path / "whole.toml")
    _kill_after_first_checkpoint(killed, tmp_path / "killed.toml")
    resumed = _two_rank_biaxial(killed, tmp_path / "resumed.toml", "--restart")
    assert resumed["lbm_steps"] == reference["lbm_steps"]
    for key in ("p_final", "q_final", "pore_pressure_final"):
        assert resumed[key] == pytest.approx(reference[key], rel=1e-3, abs=1e-9), key
