"""Launching a Python module or script on N MPI ranks (tests and benchmarks).

One place for the Open MPI options every launch here needs: ``--allow-run-as-root`` when
running as root (CI containers), ``--oversubscribe`` (more ranks than free cores on the
2-core development machine), ranks yielding instead of busy-polling while they wait (a
spinning rank steals the core of a working one on a shared node), and ``threads`` numba
threads per rank.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MPIRUN = shutil.which("mpirun")


def parallel_command(ranks: int, python_args: list[str], threads: int | None = None,
                     mpi_options: tuple[str, ...] = ()) -> tuple[list[str], dict]:
    """(command, environment) running ``python python_args...`` on ``ranks`` ranks.

    One rank runs without ``mpirun`` (a plain process, as a user runs it serially).
    ``threads``: ``NUMBA_NUM_THREADS``/``OMP_NUM_THREADS`` per rank; None keeps the caller's
    environment on one rank and sets 1 per rank on several (the ranks share the cores).
    The repository root is put first on ``PYTHONPATH`` so the ranks import this checkout.
    """
    if ranks < 1:
        raise ValueError(f"ranks must be >= 1, got {ranks}")
    cmd = []
    if ranks > 1:
        if MPIRUN is None:
            raise FileNotFoundError("mpirun not found on PATH (install Open MPI: make setup)")
        cmd.append(MPIRUN)
        if hasattr(os, "geteuid") and os.geteuid() == 0:
            cmd.append("--allow-run-as-root")
        cmd += ["--oversubscribe", *mpi_options, "-np", str(ranks)]
        threads = 1 if threads is None else threads
    cmd += [sys.executable, *python_args]
    env = dict(os.environ,
               OMPI_MCA_rmaps_base_oversubscribe="1",
               OMPI_MCA_mpi_yield_when_idle=os.environ.get("OMPI_MCA_mpi_yield_when_idle", "1"),
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    if threads is not None:
        env.update(NUMBA_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads))
    return cmd, env
