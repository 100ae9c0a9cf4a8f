"""Checkpoints of a coupled run: LIGGGHTS restart file + lattice and controller state in HDF5.

A checkpoint is a directory ``<output>/<run>.checkpoint/`` holding

* ``dem.<LBM step>.restart``: LIGGGHTS ``write_restart`` (particles, velocities, contact
  history);
* ``state.h5``: ``/lattice/<name>`` every array of :meth:`lbm.solver.FluidSolver.state`,
  ``/platens`` attrs (per platen: position, speed, mode, target stress, external and
  particle force, the servo's integral, the velocity ramp's target speed, start and
  duration; the platen controller's clock and step count; initial width, height, area),
  ``/progress`` attrs (the loop's own counters: samples written, next snapshot, ...; and
  ``dem_file``, the name of its LIGGGHTS file) and ``/arrays`` (the loop's arrays, such as
  the last step's particle forces).

The LIGGGHTS file is written under a new name, then ``state.h5`` under a temporary name
and renamed onto the old one (atomic), and only then the older LIGGGHTS file is removed:
a run killed at any moment of a checkpoint keeps a matching pair, the new one or the
previous one. What a restart cannot restore exactly: the history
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

STATE_FILE = "state.h5"


class CheckpointError(ValueError):
    """A checkpoint that cannot be continued (incomplete, or from an older demlbm); the
    message names the fix."""

_PLATEN_FIELDS = ("position", "speed", "target_stress", "external_force", "force", "integral",
                  "target_speed", "ramp_start", "ramp_time")


def checkpoint_dir(output: Path) -> Path:
    """Checkpoint directory of a run whose result file is ``output`` (an .h5 path)."""
    return output.with_suffix(".checkpoint")


def write_checkpoint(directory: Path, lmp, solver, platens: Platens, progress: dict,
                     arrays: dict[str, np.ndarray]) -> None:
    """Write a checkpoint atomically (see the module docstring); ``arrays`` are the loop's
    arrays (read back by :func:`read_checkpoint` as ``progress["arrays"]``). On several MPI
    ranks this is collective: LIGGGHTS writes its restart file from rank 0, the lattice
    state is gathered there (a global state, :meth:`lbm.parallel.ParallelFluid.state`) and
    rank 0 writes it."""
    directory.mkdir(parents=True, exist_ok=True)
    dem_file = f"dem.{solver.step_count}.restart"
    lmp.command(f"write_restart {directory / dem_file}")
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
        h5.create_group("progress").attrs["json"] = json.dumps({**progress,
                                                                "dem_file": dem_file})
        loop_arrays = h5.create_group("arrays")
        for key, value in arrays.items():
            loop_arrays.create_dataset(key, data=value)
    os.replace(tmp_state, directory / STATE_FILE)
    for old in directory.glob("dem.*.restart"):
        if old.name != dem_file:
            old.unlink()


def read_checkpoint(directory: Path) -> tuple[dict, dict, dict, Path]:
    """(lattice state, platen attrs, progress, LIGGGHTS restart file) of a checkpoint;
    FileNotFoundError with the fix. ``progress["arrays"]`` holds the loop's arrays."""
    state_file = directory / STATE_FILE
    if not state_file.is_file():
        raise FileNotFoundError(f"no checkpoint in {directory}; run without --restart to "
                                "start from the prepared specimen")
    with h5py.File(state_file, "r") as h5:
        lattice = {k: np.array(v) for k, v in h5["lattice"].items()}
        platen_attrs = dict(h5["platens"].attrs)
        progress = json.loads(h5["progress"].attrs["json"])
        if "dem_file" not in progress or "arrays" not in h5:
            raise CheckpointError(f"the checkpoint in {directory} was written by an older "
                                  f"demlbm; remove {directory} and run without --restart")
        progress["arrays"] = {k: np.array(v) for k, v in h5["arrays"].items()}
    dem_file = directory / progress["dem_file"]
    if not dem_file.is_file():
        raise CheckpointError(f"the checkpoint in {directory} lacks its LIGGGHTS file "
                              f"{dem_file.name}; remove {directory} and run without --restart "
                              "to start from the prepared specimen")
    return lattice, platen_attrs, progress, dem_file


def restore_platens(platens: Platens, attrs: dict) -> None:
    """Put the controller back in its checkpointed state (positions are LIGGGHTS' own after
    the walls are re-created at them; speeds, modes and targets come from here)."""
    missing = [f"{n}_{k}" for n in NAMES for k in _PLATEN_FIELDS if f"{n}_{k}" not in attrs]
    if missing:
        raise CheckpointError(f"the checkpoint lacks the platen state "
                              f"{', '.join(missing[:3])} ...: it was written by an older "
                              "demlbm; remove it and run again without --restart")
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
