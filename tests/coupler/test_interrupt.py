"""``coupler.interrupt``: the first SIGINT, SIGTERM or SIGUSR1 is recorded for the run's
loop; after it a Ctrl-C takes the action installed before, a repeated SIGTERM or SIGUSR1 is
recorded again (pure logic, signals sent to this process)."""

from __future__ import annotations

import os
import signal

import pytest

from coupler.interrupt import STOP_SIGNALS, StopRequests


@pytest.mark.parametrize("first", STOP_SIGNALS)
def test_the_first_signal_is_recorded_and_a_second_ctrl_c_acts_at_once(first):
    seen = []
    before = signal.signal(signal.SIGINT, lambda signum, frame: seen.append(signum))
    try:
        with StopRequests() as stop:
            assert stop.pending() == 0
            os.kill(os.getpid(), first)
            assert stop.pending() == first and seen == []
            os.kill(os.getpid(), signal.SIGINT)
            assert seen == [signal.SIGINT]             # the handler from before ran
            assert stop.pending() == first             # the first one is kept
    finally:
        signal.signal(signal.SIGINT, before)


def test_a_repeated_sigterm_or_sigusr1_is_only_recorded():
    with StopRequests() as stop:
        for signum in (signal.SIGTERM, signal.SIGUSR1, signal.SIGTERM):
            os.kill(os.getpid(), signum)               # the default action would end pytest
        assert stop.pending() == signal.SIGTERM


def test_leaving_puts_every_handler_back():
    before = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    with StopRequests() as stop:
        assert all(signal.getsignal(s) == stop._record for s in STOP_SIGNALS)
    assert {s: signal.getsignal(s) for s in STOP_SIGNALS} == before
    with StopRequests():
        os.kill(os.getpid(), signal.SIGTERM)
    assert {s: signal.getsignal(s) for s in STOP_SIGNALS} == before
