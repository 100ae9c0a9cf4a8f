"""``coupler.undrained.ConfiningMonitor`` (pure logic; the real coupled runs report it in
tests/coupler/test_coupled_runs.py and carry it across a restart in coupled_cli.py)."""

import json

import pytest

from coupler.undrained import ConfiningMonitor


class SidePlatens:
    """The two side platens' total stresses (Pa) of one step."""

    def __init__(self, left, right):
        self.values = {"left": left, "right": right}

    def stress(self, name, include_external=False):
        assert include_external   # the total stress: particles + fluid
        return self.values[name]


def test_the_worst_interval_mean_counts_not_a_single_step():
    """A one-step spike of 4 sigma_c on both sides in an interval of 10 steps at the target
    moves that interval's mean by 0.4 sigma_c; a sustained 10% offset of the pair in the
    next interval gives 0.1. The worst is the larger interval mean, 0.4, not the spike."""
    m = ConfiningMonitor(target=50.0, sigma_c=50.0)
    m.close_interval()                       # the first sample: no steps yet
    assert m.worst == m.asymmetry == 0.0
    m.add(SidePlatens(-150.0, -150.0))
    for _ in range(9):
        m.add(SidePlatens(50.0, 50.0))
    m.close_interval()
    assert m.worst == pytest.approx(0.4, rel=1e-12)
    for _ in range(5):
        m.add(SidePlatens(55.0, 55.0))
    m.close_interval()
    assert m.worst == pytest.approx(0.4, rel=1e-12)


def test_the_pair_mean_is_held_while_the_sides_differ():
    """Left 45 and right 55 Pa: the pair's mean is the target (worst 0), the sides differ by
    0.2 sigma_c (asymmetry), which the symmetric pair cannot remove."""
    m = ConfiningMonitor(target=50.0, sigma_c=50.0)
    for _ in range(4):
        m.add(SidePlatens(45.0, 55.0))
    m.close_interval()
    assert m.worst == pytest.approx(0.0, abs=1e-14)
    assert m.asymmetry == pytest.approx(0.2, rel=1e-12)


def test_a_checkpointed_monitor_continues_its_interval():
    """The state survives a JSON checkpoint mid-interval, after a closed interval: the
    restarted monitor keeps the closed interval's worst and asymmetry (0.3 sigma_c apart,
    40 / 55 Pa) and ends the open one with the same means as the uninterrupted one (a pair
    mean 8% low, sides 0.16 apart, smaller than the closed interval's 0.3)."""
    whole = ConfiningMonitor(target=50.0, sigma_c=50.0)
    first = ConfiningMonitor(target=50.0, sigma_c=50.0)
    for m in (whole, first):
        m.add(SidePlatens(40.0, 55.0))
        m.close_interval()
        m.add(SidePlatens(40.0, 50.0))
    resumed = ConfiningMonitor(50.0, 50.0, **json.loads(json.dumps(first.state())))
    for m in (whole, resumed):
        m.add(SidePlatens(44.0, 50.0))
        m.close_interval()
    assert resumed.worst == whole.worst == pytest.approx(0.08, rel=1e-12)
    assert resumed.asymmetry == whole.asymmetry == pytest.approx(0.3, rel=1e-12)
