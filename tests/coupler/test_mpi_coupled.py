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

import os

import numpy as np
import pytest

from lbm.launch import MPIRUN
from tests.coupler.conftest import copy_specimen
from tests.coupler.coupled_cli import check_kill_and_restart, run_biaxial, series
from tests.coupler.test_coupled_runs import coupled_config

pytestmark = [pytest.mark.slow, pytest.mark.mpi,
              pytest.mark.skipif(MPIRUN is None, reason="mpirun not found on PATH")]


def test_two_rank_coupled_run_matches_the_serial_run(prepared, tmp_path):
    from coupler.undrained import run_undrained_biaxial

    base = prepared[0]
    serial = coupled_config(base, run={"output_dir": str(tmp_path / "serial")})
    parallel = coupled_config(base, run={"output_dir": str(tmp_path / "parallel")})
    for cfg in (serial, parallel):
        copy_specimen(base, cfg)
    reference = run_undrained_biaxial(serial)
    summary = run_biaxial(parallel, tmp_path / "parallel.toml", 2)
    one, two = series(reference["output"]), series(summary["output"])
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
    check_kill_and_restart(prepared[0], tmp_path, ranks=2)


@pytest.mark.skipif(os.environ.get("HDF5_USE_FILE_LOCKING", "").upper() == "FALSE",
                    reason="HDF5 file locking is off: another process cannot hold the file")
def test_an_error_on_rank_0_alone_ends_both_ranks(prepared, tmp_path):
    """Rank 0 alone writes the result file; when it cannot (here another process holds the
    file open, so HDF5 cannot lock it) its error must end rank 1 too, which would otherwise
    wait in its next collective call for ever (it did, until a 120 s timeout, before
    ``coupler.cli`` aborted every rank). Measured: both ranks gone 4 s after the start."""
    import subprocess
    import time

    import h5py

    from coupler.undrained import result_path
    from lbm.launch import ROOT
    from tests.coupler.coupled_cli import biaxial_command

    config = coupled_config(prepared[0], run={"output_dir": str(tmp_path)})
    copy_specimen(prepared[0], config)
    out = result_path(config, config.fluid.compressibility)
    h5py.File(out, "w").close()
    cmd, env = biaxial_command(config, tmp_path / "locked.toml", 2)
    with h5py.File(out, "r"):
        start = time.monotonic()
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                              timeout=600)
    assert proc.returncode != 0
    assert "unable to lock file" in proc.stderr, proc.stderr[-2000:]
    assert time.monotonic() - start < 300


def test_sigusr1_stops_both_ranks_at_one_step_and_a_gap_is_refused_on_rank_0(prepared,
                                                                           tmp_path):
    """SIGUSR1 to mpirun (which passes it on as it is) after the first checkpoint: both
    ranks stop at the same LBM step (the signal reduced over the ranks), write one
    checkpoint there, and the job exits 138 with one message. Then the result file is cut
    back to no sample (the checkpoint knows of the first, at zero strain): the restart's
    check of the rows (``reopen_result``, rank 0 only) refuses it, and its error, caught on
    rank 0 alone, ends rank 1 too."""
    import re
    import signal
    import subprocess

    import h5py

    from coupler.checkpoint import checkpoint_dir, read_checkpoint
    from coupler.undrained import result_path
    from lbm.launch import ROOT
    from tests.coupler.coupled_cli import biaxial_command, kill_after_first_checkpoint

    config = coupled_config(prepared[0], run={"output_dir": str(tmp_path)})
    copy_specimen(prepared[0], config)
    code, err = kill_after_first_checkpoint(config, tmp_path / "run.toml", 2, signal.SIGUSR1)
    assert code == 128 + signal.SIGUSR1, err[-2000:]
    stops = re.findall(r"stopped by SIGUSR1 at LBM step (\d+)", err)
    assert len(stops) == 1, err[-2000:]
    out = result_path(config, config.fluid.compressibility)
    *_, dem_file = read_checkpoint(checkpoint_dir(out))
    assert dem_file.name == f"dem.{stops[0]}.restart"

    with h5py.File(out, "a") as h5:
        for ds in h5["timeseries"].values():
            ds.resize((0,))
    cmd, env = biaxial_command(config, tmp_path / "run.toml", 2, "--restart")
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "holds 0 samples, its checkpoint expects 1" in proc.stderr
