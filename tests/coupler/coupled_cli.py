"""Coupled runs through the command line, as a user runs them: ``demlbm biaxial CONFIG
--mode coupled`` on 1 rank or under ``mpirun -np N``, and a run killed (SIGKILL) as soon as
its first checkpoint is complete.  Shared by the restart and the MPI tests."""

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

ROOT = Path(__file__).resolve().parents[2]
MPIRUN = shutil.which("mpirun")


def write_toml(config, path):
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


def series(path):
    with h5py.File(path, "r") as h5:
        return {k: h5["timeseries"][k][...] for k in ("axial_strain", "p", "q",
                                                      "pore_pressure", "fluid_mass_change_rel")}


def biaxial_command(config, toml, ranks: int, *options) -> tuple[list[str], dict]:
    """Command and environment of ``demlbm biaxial TOML --mode coupled --json`` on ``ranks``
    ranks (``mpirun -np ranks`` when more than one)."""
    write_toml(config, toml)
    cmd = []
    if ranks > 1:
        cmd.append(MPIRUN)
        if hasattr(os, "geteuid") and os.geteuid() == 0:
            cmd.append("--allow-run-as-root")
        cmd += ["--oversubscribe", "-np", str(ranks)]
    cmd += [sys.executable, "-m", "coupler.cli", "biaxial", str(toml), "--mode", "coupled",
            "--json", *options]
    env = dict(os.environ, OMPI_MCA_mpi_yield_when_idle="1",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    if ranks > 1:
        env["NUMBA_NUM_THREADS"] = "1"
    return cmd, env


def run_biaxial(config, toml, ranks: int, *options) -> dict:
    """The coupled run of ``config`` on ``ranks`` ranks; its summary (printed by rank 0)."""
    cmd, env = biaxial_command(config, toml, ranks, *options)
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


def kill_after_first_checkpoint(config, toml, ranks: int) -> None:
    """Start the run of ``config`` and kill it (SIGKILL to its process group) as soon as its
    first checkpoint is complete (the state file is renamed into place last)."""
    from coupler.checkpoint import STATE_FILE, checkpoint_dir
    from coupler.undrained import result_path

    state = checkpoint_dir(result_path(config, config.fluid.compressibility))
    cmd, env = biaxial_command(config, toml, ranks)
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 900
    while not (state / STATE_FILE).is_file():
        assert proc.poll() is None, "the run ended before its first checkpoint"
        assert time.monotonic() < deadline, "no checkpoint within 900 s"
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def check_kill_and_restart(base, tmp_path, ranks: int) -> None:
    """The coupled run of the prepared specimen of ``base`` killed after its first checkpoint
    and continued with ``--restart`` (same ``ranks``) ends after the same LBM steps within
    1e-3 (relative) of the uninterrupted run in p', q and the pore pressure."""
    import pytest

    from tests.coupler.test_coupled_runs import _copy_specimen, coupled_config

    whole = coupled_config(base, run={"output_dir": str(tmp_path / "whole")})
    killed = coupled_config(base, run={"output_dir": str(tmp_path / "killed")})
    for cfg in (whole, killed):
        _copy_specimen(base, cfg)
    reference = run_biaxial(whole, tmp_path / "whole.toml", ranks)
    kill_after_first_checkpoint(killed, tmp_path / "killed.toml", ranks)
    resumed = run_biaxial(killed, tmp_path / "resumed.toml", ranks, "--restart")
    assert resumed["lbm_steps"] == reference["lbm_steps"]
    for key in ("p_final", "q_final", "pore_pressure_final"):
        assert resumed[key] == pytest.approx(reference[key], rel=1e-3, abs=1e-9), key
