"""The B-value test's steady-state criterion (pure logic, ``coupler.bvalue.is_steady``)."""

import numpy as np

from coupler.bvalue import STEADY_WINDOWS, is_steady


def relaxing_windows(n, tau_windows=2.0, end=1.0, overshoot=0.3):
    """(mean, std) of ``n`` windows of a response that relaxes to ``end`` with time constant
    ``tau_windows`` window lengths after an overshoot (the demo's B-value response)."""
    out = []
    for k in range(n):
        t = np.linspace(k, k + 1, 200)
        s = end + overshoot * np.exp(-t / tau_windows) * np.cos(3.0 * t) ** (k == 0)
        out.append((float(s.mean()), float(s.std())))
    return out


def test_two_agreeing_windows_after_an_unsteady_one_are_not_steady():
    """The demo's case: the first window (the rise, std 13% of d sigma) happened to have a
    mean within 1% of the second's; that must not end the test."""
    windows = [(1.738, 0.32), (1.724, 0.004)]
    assert not is_steady(windows, 0.025)


def test_agreeing_means_are_not_steady_while_a_window_is_not_flat():
    """Three or more windows whose means agree to the tolerance, but one of the last three
    still oscillates (std 13% of d sigma, the demo's first window): not steady until three
    flat ones follow it."""
    tol = 0.025
    windows = [(1.738, 0.32), (1.738, 0.004), (1.738, 0.004)]
    assert not is_steady(windows, tol)
    windows += [(1.738, 0.004)]
    assert is_steady(windows, tol)
    assert not is_steady(windows[:2] + [(1.738, 0.05)] + windows[2:3], tol)


def test_a_relaxing_response_is_steady_only_once_its_drift_is_below_the_tolerance():
    """Exponential relaxation (tau = 2 windows): when it is first steady, its last mean is
    within r / (1 - r) = 1.54 tolerances of the end value (the geometric tail of the changes,
    r = exp(-1/2) per window), bound 1.6."""
    tol = 0.01
    windows = relaxing_windows(30)
    first = next(k for k in range(1, 31) if is_steady(windows[:k], tol))
    assert first >= STEADY_WINDOWS
    assert abs(windows[first - 1][0] - 1.0) < 1.6 * tol
    assert not any(is_steady(windows[:k], tol) for k in range(1, first))


def test_a_flat_response_is_steady_after_the_required_windows():
    """A constant signal: steady at the ``STEADY_WINDOWS``-th window, not before."""
    windows = [(2.0, 0.0)] * STEADY_WINDOWS
    assert is_steady(windows, 1e-3)
    assert not is_steady(windows[:-1], 1e-3)
