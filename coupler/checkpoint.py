"""Checkpoints of a coupled run: LIGGGHTS restart file + lattice and controller state in HDF5.

A checkpoint is a directory ``<output>/<run>.checkpoint/`` holding

* ``dem.restart``: LIGGGHTS ``write_restart`` (particles, velocities, contact history);
* ``state.h5``: ``/lattice/<name>`` every array of :meth:`lbm.solver.FluidSolver.state`,
  ``/platens`` attrs (per platen: position, speed, mode, target stress, external and
  particle force, the servo's integral, the velocity ramp's target speed, start and
  duration; the platen controller's clock and step count; initial width, height, area) and
  ``/progress`` attrs (the loop's own counters: samples written, next snapshot, ...).

Both files are written to temporary names and renamed, so a run killed while writing a
checkpoint keeps the previous one. What a restart cannot restore exactly: the history
of particle-platen contacts (LIGGGHTS keeps mesh contact history in the wall fix, which
is re-created) and LIGGGHTS' neighbour-list order; the restarted run therefore matches
the uninterrupted one to round-off growth, not bit for bit (see the test).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np

from coupler.platens import NAMES, Platens

DEM_FILE = "dem.restart"
STATE_FILE = "state.h5"
_PLATEN_FIELDS = ("position", "speed", "target_stress", "external_force", "force", "integral",
                  "target_speed", "ramp_start", "ramp_time")


def checkpoint_dir(output: Path) -> Path:
    """Checkpoint directory of a run whose result file is ``output`` (an .h5 path)."""
    return output.with_suffix(".checkpoint")


def write_checkpoint(directory: Path, lmp, solver, platens: Platens, progress: dict) -> None:
    """Write a checkpoint atomically (see the module docstring). On several MPI ranks this is
    collective: LIGGGHTS writes its restart file from rank 0, the lattice state is gathered
    there (a global state, :meth:`lbm.parallel.ParallelFluid.state`) and rank 0 writes it."""
    directory.mkdir(parents=True, exist_ok=True)
    tmp_restart = directory / (DEM_FILE + ".tmp")
    lmp.command(f"write_restart {tmp_restart}")
    state = solver.state()
    if lmp.rank != 0:
        return
    tmp_state = directory / (STATE_FILE + ".tmp")
    with h5py.File(tmp_state, "w") as h5:
        lattice = h5.create_group("lattice")
        for key, value in state.items():
            lattice.create_dataset(key, data=value)
        g = h5.create_group("platens")
        for name in NAMES:
            p = platens.platens[name]
            g.attrs.update({f"{name}_{k}": getattr(p, k) for k in _PLATEN_FIELDS})
            g.attrs[f"{name}_mode"] = p.mode
        g.attrs.update(time=platens.time, steps=platens.steps, width0=platens.width0,
                       height0=platens.height0, area0=platens.area0)
        h5.create_group("progress").attrs["json"] = json.dumps(progress)
    os.replace(tmp_restart, directory / DEM_FILE)
    os.replace(tmp_state, directory / STATE_FILE)


def read_checkpoint(directory: Path) -> tuple[dict, dict, dict]:
    """(lattice state, platen attrs, progress) of a checkpoint; FileNotFoundError with the fix."""
    state_file = directory / STATE_FILE
    if not (state_file.is_file() and (directory / DEM_FILE).is_file()):
        raise FileNotFoundError(f"no checkpoint in {directory}; run without --restart to "
                                "start from the prepared specimen")
    with h5py.File(state_file, "r") as h5:
        lattice = {k: np.array(v) for k, v in h5["lattice"].items()}
        platen_attrs = dict(h5["platens"].attrs)
        progress = json.loads(h5["progress"].attrs["json"])
    return lattice, platen_attrs, progress


def restore_platens(platens: Platens, attrs: dict) -> None:
    """Put the controller back in its checkpointed state (positions are LIGGGHTS' own after
    the walls are re-created at them; speeds, modes and targets come from here)."""
    missing = [f"{n}_{k}" for n in NAMES for k in _PLATEN_FIELDS if f"{n}_{k}" not in attrs]
    if missing:
        raise ValueError(f"the checkpoint lacks the platen state {', '.join(missing[:3])} ...: "
                         "it was written by an older demlbm; run again without --restart")
    for name in NAMES:
        p = platens.platens[name]
        for k in _PLATEN_FIELDS:
            setattr(p, k, float(attrs[f"{name}_{k}"]))
        p.mode = str(attrs[f"{name}_mode"])
    platens.time = float(attrs["time"])
    platens.steps = int(attrs["steps"])
    platens.width0 = float(attrs["width0"])
    platens.height0 = float(attrs["height0"])
    platens.area0 = float(attrs["area0"])
    platens.send_velocities()
