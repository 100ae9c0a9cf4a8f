"""Coupled runs through the command line, as a user runs them: ``demlbm biaxial CONFIG
--mode coupled`` on 1 rank or under ``mpirun -np N``, and a run killed (SIGKILL, or another
signal) as soon as its first checkpoint is complete.  Shared by the restart and the MPI tests."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time

import h5py

from coupler.config import write_config
from lbm.launch import ROOT, parallel_command


def series(path):
    with h5py.File(path, "r") as h5:
        return {k: h5["timeseries"][k][...] for k in ("axial_strain", "p", "q",
                                                      "pore_pressure", "fluid_mass_change_rel")}


def biaxial_command(config, toml, ranks: int, *options) -> tuple[list[str], dict]:
    """Command and environment of ``demlbm biaxial TOML --mode coupled --json`` on ``ranks``
    ranks (``mpirun -np ranks`` when more than one)."""
    write_config(config, toml)
    return parallel_command(ranks, ["-m", "coupler.cli", "biaxial", str(toml), "--mode",
                                    "coupled", "--json", *options])


def run_biaxial(config, toml, ranks: int, *options) -> dict:
    """The coupled run of ``config`` on ``ranks`` ranks; its summary (printed by rank 0)."""
    cmd, env = biaxial_command(config, toml, ranks, *options)
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


def kill_after_first_checkpoint(config, toml, ranks: int,
                                sig: int = signal.SIGKILL) -> tuple[int, str]:
    """Start the run of ``config`` and send it ``sig`` as soon as its first checkpoint is
    complete (the state file is renamed into place last): SIGKILL (the default) to its
    process group, any other signal to the process started (mpirun on several ranks), as a
    user or a batch system sends it. Its exit status and standard error once it has
    ended."""
    from coupler.checkpoint import STATE_FILE, checkpoint_dir
    from coupler.undrained import result_path

    state = checkpoint_dir(result_path(config, config.fluid.compressibility))
    cmd, env = biaxial_command(config, toml, ranks)
    with open(toml.with_suffix(".stderr"), "w+") as err:
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                                stderr=err, start_new_session=True)
        deadline = time.monotonic() + 900
        while not (state / STATE_FILE).is_file():
            assert proc.poll() is None, "the run ended before its first checkpoint"
            assert time.monotonic() < deadline, "no checkpoint within 900 s"
            time.sleep(0.02)
        if sig == signal.SIGKILL:
            os.killpg(proc.pid, sig)
        else:
            os.kill(proc.pid, sig)
        proc.wait(timeout=300)
        err.seek(0)
        return proc.returncode, err.read()


def check_kill_and_restart(base, tmp_path, ranks: int) -> None:
    """The coupled run of the prepared specimen of ``base`` killed after its first checkpoint
    and continued with ``--restart`` (same ``ranks``) ends after the same LBM steps within
    1e-3 (relative) of the uninterrupted run in p', q, the pore pressure and the side pair's
    largest departure from sigma_c (measured 1.1e-5 to 1.7e-5 serially, and 1.7e-4 on a
    departure of 0.30), and within 5e-4 of sigma_c in the pair's largest left-right
    difference (kept in the checkpoint like the departure; measured 1.3e-4 of sigma_c on a
    value of 0.022: a restart is not bit-identical, and on a value that small a relative
    bound would ask for far more than on the others). The first
    checkpoint falls inside the axial platens' loading ramp (about 230 LBM steps; checkpoint
    every 100), so the ramp's state restarts too. The run's kernels ran on OpenMP when its
    runtime loads (:mod:`coupler.threading_layer`)."""
    import numpy as np
    import pytest

    from tests.coupler.conftest import copy_specimen
    from tests.coupler.test_coupled_runs import coupled_config
    from tests.coupler.test_threading_layer import expected_layers

    whole = coupled_config(base, run={"output_dir": str(tmp_path / "whole")})
    killed = coupled_config(base, run={"output_dir": str(tmp_path / "killed")})
    for cfg in (whole, killed):
        copy_specimen(base, cfg)
    reference = run_biaxial(whole, tmp_path / "whole.toml", ranks)
    assert reference["threading_layer"] in expected_layers()
    kill_after_first_checkpoint(killed, tmp_path / "killed.toml", ranks)
    resumed = run_biaxial(killed, tmp_path / "resumed.toml", ranks, "--restart")
    assert resumed["lbm_steps"] == reference["lbm_steps"]
    for key in ("p_final", "q_final", "pore_pressure_final", "confining_stress_error_max",
                "reynolds_particle_max"):
        assert resumed[key] == pytest.approx(reference[key], rel=1e-3), key
    assert resumed["confining_stress_asymmetry_max"] == pytest.approx(   # in sigma_c
        reference["confining_stress_asymmetry_max"], abs=5e-4)
    # the result file continued: every sample once, snapshots and fluid fields each once,
    # and the seepage stress of every sample within 3e-3 (measured 1.1e-3 at the first
    # sample after the checkpoint, then 2e-4 to 6e-5: a sum of forces, more sensitive to the
    # rebuilt contact history than p' and q); 0 for both at the start, the fluid at rest
    with h5py.File(reference["output"], "r") as ref, h5py.File(resumed["output"], "r") as res:
        for group in ("snapshots", "fluid"):
            assert sorted(res[group]) == sorted(ref[group]), group
        np.testing.assert_allclose(res["timeseries"]["seepage_q"][...],
                                   ref["timeseries"]["seepage_q"][...], rtol=3e-3, atol=0.0)
        # the Reynolds number of the first sample after the checkpoint too (its velocities
        # are the checkpoint's; 0 there had the checkpoint not kept them)
        np.testing.assert_allclose(res["timeseries"]["reynolds_particle"][...],
                                   ref["timeseries"]["reynolds_particle"][...], rtol=3e-3)
