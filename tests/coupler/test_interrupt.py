"""``coupler.interrupt``: the first SIGINT/SIGTERM is recorded for the run's loop, a second
takes the action that was installed before (pure logic, signals sent to this process)."""

from __future__ import annotations

import os
import signal

from coupler.interrupt import StopRequests


def test_the_first_signal_is_recorded_and_a_second_acts_at_once():
    seen = []
    before = signal.signal(signal.SIGTERM, lambda signum, frame: seen.append(signum))
    try:
        with StopRequests() as stop:
            assert stop.pending() == 0
            os.kill(os.getpid(), signal.SIGTERM)
            assert stop.pending() == signal.SIGTERM and seen == []
            os.kill(os.getpid(), signal.SIGTERM)
            assert seen == [signal.SIGTERM]            # the handler from before ran
            assert stop.pending() == signal.SIGTERM    # the first one is kept
        os.kill(os.getpid(), signal.SIGTERM)           # restored on leaving
        assert seen == [signal.SIGTERM, signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, before)


def test_sigint_is_recorded_too_and_ctrl_c_restored_after():
    with StopRequests() as stop:
        os.kill(os.getpid(), signal.SIGINT)
        assert stop.pending() == signal.SIGINT
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
