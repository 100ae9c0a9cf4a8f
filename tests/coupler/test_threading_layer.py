"""The threading layer the ``demlbm`` command runs its kernels on
(:mod:`coupler.threading_layer`). Pure logic of the choice here; the layer a real coupled
run reports is checked in :func:`tests.coupler.coupled_cli.check_kill_and_restart`."""

from __future__ import annotations

import importlib
import os

import numba
import pytest

from coupler.threading_layer import PRIORITY_VARIABLE, prefer_openmp


def expected_layers() -> tuple[str, ...]:
    """The layers numba may take with OpenMP first: OpenMP when its runtime loads, else one
    of the fallbacks."""
    try:
        importlib.import_module("numba.np.ufunc.omppool")
    except ImportError:
        return ("tbb", "workqueue")
    return ("omp",)


def test_openmp_is_put_first_when_the_user_chose_no_order(monkeypatch):
    # the order the environment and numba had is restored after the test (tests/conftest.py)
    monkeypatch.delenv(PRIORITY_VARIABLE, raising=False)
    monkeypatch.setattr(numba.config, "THREADING_LAYER_PRIORITY", ["tbb", "omp", "workqueue"])
    prefer_openmp()
    assert numba.config.THREADING_LAYER_PRIORITY == ["omp", "tbb", "workqueue"]
    assert os.environ[PRIORITY_VARIABLE] == "omp tbb workqueue"  # inherited by MPI ranks


@pytest.mark.parametrize("order", ["tbb omp workqueue", "workqueue tbb omp"])
def test_a_users_own_order_is_kept(monkeypatch, order):
    monkeypatch.setenv(PRIORITY_VARIABLE, order)
    monkeypatch.setattr(numba.config, "THREADING_LAYER_PRIORITY", order.split())
    prefer_openmp()
    assert numba.config.THREADING_LAYER_PRIORITY == order.split()
    assert os.environ[PRIORITY_VARIABLE] == order
