"""Validation cases: ``run_<case>(reduced=False, **options) -> ValidationResult``.

``CASES`` maps the names used by ``demlbm validate CASE`` to the case functions.
"""

from lbm.validation.channel import run_couette, run_poiseuille
from lbm.validation.compression import run_compression
from lbm.validation.drag import run_drag
from lbm.validation.momentum import run_momentum
from lbm.validation.result import ValidationResult
from lbm.validation.taylor_green import run_taylor_green
from lbm.validation.torque import run_torque

CASES = {
    "poiseuille": run_poiseuille,
    "couette": run_couette,
    "taylor-green": run_taylor_green,
    "drag": run_drag,
    "torque": run_torque,
    "compression": run_compression,
    "momentum": run_momentum,
}

__all__ = ["CASES", "ValidationResult"]
