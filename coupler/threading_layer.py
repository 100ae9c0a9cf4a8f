"""Which of numba's threading layers the ``demlbm`` command runs its kernels on.

numba takes the first layer of ``NUMBA_THREADING_LAYER_PRIORITY`` it can load, when the
first parallel kernel starts; its own order puts TBB first. TBB is on every machine with
LIGGGHTS, since LIGGGHTS' VTK depends on it. Measured with TBB (docs/status.md, Threading
layer): a coupled run that shared its 2 cores with other work for 40 s stayed 4.5x slower
after that work had gone, and once it did not exit; with OpenMP it went back to its speed
and was the fastest layer when alone. So the command puts OpenMP first (``libgomp1``,
installed by ``make setup``), and falls back to TBB, then numba's own workqueue, when
OpenMP cannot be loaded.
"""

from __future__ import annotations

import os
import sys

PRIORITY_VARIABLE = "NUMBA_THREADING_LAYER_PRIORITY"
PREFERRED_ORDER = ("omp", "tbb", "workqueue")


def prefer_openmp() -> None:
    """Put OpenMP first in numba's layer order, for this process and the ones it starts
    (MPI ranks). A user's own ``NUMBA_THREADING_LAYER`` (which numba takes before any order)
    or ``NUMBA_THREADING_LAYER_PRIORITY`` in the environment is kept; an order set in a
    ``.numba_config.yaml`` is not. Has no effect once a parallel kernel has run in this
    process."""
    if PRIORITY_VARIABLE in os.environ:
        return
    os.environ[PRIORITY_VARIABLE] = " ".join(PREFERRED_ORDER)
    numba = sys.modules.get("numba")
    if numba is not None:  # already imported: its config was read from the old environment
        numba.config.THREADING_LAYER_PRIORITY = list(PREFERRED_ORDER)


def running_layer() -> str:
    """The layer this process's parallel kernels run on ("omp", "tbb" or "workqueue");
    "none" before the first parallel kernel has run."""
    import numba

    try:
        return numba.threading_layer()
    except ValueError:
        return "none"
