"""Stopping a coupled run on SIGINT, SIGTERM or SIGUSR1 with a checkpoint, so that nothing
is lost.

A batch system ends a job with SIGTERM (Slurm: at the time limit or on ``scancel``, then
SIGKILL some time later) and can warn it ahead with another signal (``sbatch
--signal=USR1@300``); a user presses Ctrl-C (SIGINT). Under ``mpirun`` prefer SIGUSR1:
Open MPI passes it on to the ranks as it is, while on SIGTERM or SIGINT it kills the ranks
itself, with SIGKILL after ``odls_base_sigkill_timeout`` (1 s by default), which a large
checkpoint does not fit in. While :class:`StopRequests` is installed the first such signal
is only recorded; the run's loop asks
:meth:`StopRequests.pending` after every LBM step, writes a checkpoint at that step and
raises :class:`RunInterrupted`, which ``demlbm`` reports with the command that continues
the run. On several MPI ranks the ranks may receive the signal at different steps, so
:meth:`~StopRequests.pending` reduces over them and every rank stops at the same step.
After the first, Ctrl-C takes its usual action at once (the checkpoint being written is
atomic, :mod:`coupler.checkpoint`, so the previous one is kept); SIGTERM and SIGUSR1 are
only recorded again.
"""

from __future__ import annotations

import signal

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGUSR1)


class RunInterrupted(Exception):
    """A run stopped on a signal after writing its checkpoint; ``signum`` the signal."""

    def __init__(self, message: str, signum: int):
        super().__init__(message)
        self.signum = signum


class StopRequests:
    """Context manager recording SIGINT, SIGTERM and SIGUSR1 (see the module docstring).

    ``comm`` is the MPI communicator of a run on several ranks, or None.
    """

    def __init__(self, comm=None):
        self.comm = comm
        self.signum = 0
        self._previous: dict[int, object] = {}

    def __enter__(self) -> StopRequests:
        for signum in STOP_SIGNALS:
            self._previous[signum] = signal.signal(signum, self._record)
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)

    def _record(self, signum: int, frame) -> None:
        self.signum = self.signum or signum
        # a second Ctrl-C acts at once; SIGTERM and SIGUSR1 may come twice (a batch system
        # signals every process of a job, and mpirun passes them on), so they stay recorded
        signal.signal(signal.SIGINT, self._previous[signal.SIGINT])

    def pending(self) -> int:
        """The signal number that asks this run to stop (0: none), the same on every rank."""
        if self.comm is None:
            return self.signum
        from mpi4py import MPI

        return self.comm.allreduce(self.signum, op=MPI.MAX)
