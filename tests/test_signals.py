"""The stop signals' context (:mod:`jacquard_cl_gen.signals`): a signal whose raise Python drops."""

import os
import signal

import pytest

from jacquard_cl_gen.signals import Interrupted, StopSignals, check_stop


class SignalsItselfWhenCollected:
    """Sends SIGTERM to this process from ``__del__``: the handler runs there (``os.kill`` runs
    the handlers of a signal to its own process before it returns), so its exception is one
    Python prints as unraisable and drops, as in a data loader's shutdown at the end of an epoch."""

    def __del__(self):
        os.kill(os.getpid(), signal.SIGTERM)


def test_a_signal_dropped_in_a_finaliser_is_raised_by_check_stop():
    with StopSignals() as stop:
        SignalsItselfWhenCollected()  # collected at once: the handler's raise is dropped
        assert stop.fired == signal.SIGTERM
        with pytest.raises(Interrupted) as raised:
            check_stop()
        assert raised.value.signum == signal.SIGTERM
    check_stop()  # outside any StopSignals: nothing to raise


def test_check_stop_raises_nothing_before_a_signal():
    with StopSignals() as stop:
        check_stop()
        assert not stop.fired
