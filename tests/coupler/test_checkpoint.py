"""``coupler.checkpoint``: a checkpoint written by an older demlbm, and the order in which a
checkpoint's files are written (pure logic, with stand-ins for LIGGGHTS and the lattice; the
real kill-and-restart runs are in tests/coupler/coupled_cli.py)."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from coupler.checkpoint import (
    _PLATEN_FIELDS,
    CheckpointError,
    read_checkpoint,
    restore_platens,
    write_checkpoint,
)
from coupler.platens import NAMES


def test_a_checkpoint_without_the_ramp_state_is_refused_with_the_fix():
    """The platen attrs of a checkpoint from before the velocity ramp (no ``target_speed``,
    ``ramp_start``, ``ramp_time``): a clear error naming what is missing and what to do,
    before the controller is touched (a default of 0 would stop the axial platens)."""
    old = [k for k in _PLATEN_FIELDS if k not in ("target_speed", "ramp_start", "ramp_time")]
    attrs = {f"{n}_{k}": 0.0 for n in NAMES for k in old}
    with pytest.raises(CheckpointError, match="left_target_speed.*older demlbm.*remove it"):
        restore_platens(None, attrs)


class _FakeLiggghts:
    """Stands in for LIGGGHTS' ``write_restart`` (file logic only)."""

    rank = 0

    def command(self, text):
        verb, path = text.split()
        assert verb == "write_restart"
        Path(path).write_text("restart")


class _FakeSolver:
    def __init__(self, step_count, fail=False):
        self.step_count, self.fail = step_count, fail

    def state(self):
        if self.fail:   # a run killed after LIGGGHTS wrote its file, before state.h5
            raise KeyboardInterrupt
        return {"f": np.full(3, float(self.step_count))}


def _platens():
    platen = SimpleNamespace(mode="velocity", **{k: 0.0 for k in _PLATEN_FIELDS})
    return SimpleNamespace(platens={n: platen for n in NAMES}, time=0.0, steps=0, width0=1.0,
                           height0=1.0, area0=1.0)


def _write(directory, step, fail=False):
    write_checkpoint(directory, _FakeLiggghts(), _FakeSolver(step, fail), _platens(),
                     {"samples": step}, {"last_forces": np.full((2, 3), float(step))})


def test_a_checkpoint_keeps_one_matching_pair_of_files_even_if_killed_while_writing(tmp_path):
    _write(tmp_path, 100)
    _write(tmp_path, 200)
    lattice, _, progress, dem_file = read_checkpoint(tmp_path)
    assert dem_file.name == "dem.200.restart" and lattice["f"][0] == 200.0
    assert progress["samples"] == 200 and progress["arrays"]["last_forces"][0, 0] == 200.0
    assert sorted(p.name for p in tmp_path.glob("dem.*")) == ["dem.200.restart"]
    with pytest.raises(KeyboardInterrupt):
        _write(tmp_path, 300, fail=True)
    lattice, _, progress, dem_file = read_checkpoint(tmp_path)   # still the step-200 pair
    assert dem_file.name == "dem.200.restart" and lattice["f"][0] == 200.0
    dem_file.unlink()
    with pytest.raises(CheckpointError, match="lacks its LIGGGHTS file dem.200.restart; remove"):
        read_checkpoint(tmp_path)
