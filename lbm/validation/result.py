"""The result record every validation case returns."""

import os
from dataclasses import asdict, dataclass, field

import numpy as np


def reduced_from_env(reduced):
    """``reduced`` or the CI switch ``DEMLBM_REDUCED=1``."""
    return bool(reduced) or os.environ.get("DEMLBM_REDUCED", "") == "1"


def _plain(v):
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return _plain(v.tolist())
    if isinstance(v, (np.floating, float)):
        return float(v)
    if isinstance(v, (np.integer, int, bool, np.bool_)):
        return v.item() if hasattr(v, "item") else v
    return v


@dataclass
class ValidationResult:
    """Outcome of one validation case.

    ``rel_error = |measured - reference| / |reference|`` unless the case says otherwise in
    ``details['metric']``; ``passed = rel_error <= tolerance`` (plus any extra conditions
    the case lists in ``details``).
    """

    case: str
    measured: float
    reference: float
    rel_error: float
    tolerance: float
    passed: bool
    parameters: dict = field(default_factory=dict)
    details: dict = field(default_factory=dict)

    def to_dict(self):
        """JSON-serialisable dict (plain floats, ints, bools, strings and lists)."""
        return _plain(asdict(self))
