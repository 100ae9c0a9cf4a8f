"""Fixtures for every test."""

import os

import numba
import pytest

from coupler.threading_layer import PRIORITY_VARIABLE


@pytest.fixture(autouse=True)
def _threading_layer_order_restored(monkeypatch):
    """Each test leaves numba's threading-layer order as it found it, in the environment
    and in numba's config: an in-process ``demlbm`` call (:func:`coupler.cli.main`) puts
    OpenMP first, which would otherwise pass to the later tests and the processes they
    start."""
    monkeypatch.setattr(numba.config, "THREADING_LAYER_PRIORITY",
                        list(numba.config.THREADING_LAYER_PRIORITY))
    saved = os.environ.get(PRIORITY_VARIABLE)
    monkeypatch.setenv(PRIORITY_VARIABLE, saved or "unset")  # restored (or removed) after
    if saved is None:
        monkeypatch.delenv(PRIORITY_VARIABLE)
