"""``coupler.checkpoint.restore_platens`` on a checkpoint written by an older demlbm (pure
logic; the real kill-and-restart runs are in tests/coupler/coupled_cli.py)."""

import pytest

from coupler.checkpoint import _PLATEN_FIELDS, restore_platens
from coupler.platens import NAMES


def test_a_checkpoint_without_the_ramp_state_is_refused_with_the_fix():
    """The platen attrs of a checkpoint from before the velocity ramp (no ``target_speed``,
    ``ramp_start``, ``ramp_time``): a clear error naming what is missing and what to do,
    before the controller is touched (a default of 0 would stop the axial platens)."""
    old = [k for k in _PLATEN_FIELDS if k not in ("target_speed", "ramp_start", "ramp_time")]
    attrs = {f"{n}_{k}": 0.0 for n in NAMES for k in old}
    with pytest.raises(ValueError, match="left_target_speed.*older demlbm.*without --restart"):
        restore_platens(None, attrs)
