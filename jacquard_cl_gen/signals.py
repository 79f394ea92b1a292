"""The stop signals, defined once: what a terminal, a job scheduler or a container runtime sends.

``timeout``, systemd, Slurm, ``docker stop`` and Ctrl-C stop a job with SIGINT, SIGTERM or SIGHUP,
often to the whole process group. Python turns only SIGINT into an exception; the other two end
the process at once, with no cleanup (temporaries left, worker processes orphaned). Every long
command (build, sample, train) runs inside :class:`StopSignals`, so that all three unwind the
same way Ctrl-C does, and its worker processes start with them ignored
(:func:`ignore_in_worker`), so that a group signal reaches only the parent, which owns shutdown.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading

#: the signals a terminal, a job scheduler or a container runtime sends to stop a job
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Interrupted(KeyboardInterrupt):
    """Work stopped by SIGINT, SIGTERM or SIGHUP (after its cleanup); ``signum`` says which.

    The CLI exits ``128 + signum``, as a shell does.
    """

    def __init__(self, signum):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def ignore_in_worker() -> None:
    """In a worker process: ignore the stop signals (the parent stops its workers), then unblock
    them (a parent may start workers with them blocked, and the mask is inherited)."""
    for signum in STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


@contextlib.contextmanager
def starting_workers():
    """Context in which worker processes are started with the stop signals ignored.

    Ignored dispositions survive fork and exec (the signal mask does not: the child's is reset),
    and Python keeps an ignored SIGINT ignored, so a worker started here never takes a group
    signal, not even while it is still importing (where it would print a KeyboardInterrupt
    traceback). Blocked meanwhile, a signal for this process stays pending (Linux never drops a
    blocked signal) and reaches its own handler when the block ends. Threads started here keep
    the signals blocked for good, so they never take one meant for the main thread.

    multiprocessing's resource tracker is started first: starting it *unblocks* SIGINT and
    SIGTERM, which would discard a pending signal while the dispositions are "ignore". The mask
    is per thread: a stop signal delivered to another thread meanwhile would be ignored, so the
    caller starts no thread of its own before this (progress.py turns off tqdm's monitor thread).
    """
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    handlers = {}
    if threading.current_thread() is threading.main_thread():
        handlers = {signum: signal.signal(signum, signal.SIG_IGN) for signum in STOP_SIGNALS}
    try:
        yield
    finally:
        for signum, handler in handlers.items():
            signal.signal(signum, handler)
        # a signal that arrived meanwhile is delivered here, to this process only
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


class StopSignals:
    """SIGTERM and SIGHUP stop the work as Ctrl-C does, so that its cleanup runs.

    The first signal raises ``exception(signum)`` (default :class:`Interrupted`) in the main
    thread; later ones are ignored, so that they cannot cut the cleanup short. Inside
    :meth:`deferred` (final renames) a signal only takes effect once they are done. A handler
    that runs inside a finaliser or weakref callback has its exception printed and dropped by
    Python, so long loops also call :meth:`check` between steps.

    Parameters
    ----------
    exception : type, optional
        A subclass of :class:`Interrupted` to raise.
    """

    SIGNALS = STOP_SIGNALS

    def __init__(self, exception=Interrupted):
        self.exception = exception

    def __enter__(self):
        self.old, self.fired, self.pending, self.defer = {}, False, None, False
        if threading.current_thread() is threading.main_thread():
            for signum in self.SIGNALS:
                self.old[signum] = signal.signal(signum, self._handle)
        self.old_hook, sys.unraisablehook = sys.unraisablehook, self._unraisable
        return self

    def _unraisable(self, unraisable):
        # an Interrupted dropped in a finaliser: not printed, check() raises it again
        if not isinstance(unraisable.exc_value, Interrupted):
            self.old_hook(unraisable)

    def _handle(self, signum, frame):
        if self.defer:
            self.pending = self.pending or signum
            return
        if self.fired:
            return
        self.fired = signum
        raise self.exception(signum)

    def check(self):
        """Raise the exception if a signal fired (its first raise may have been dropped)."""
        if self.fired:
            raise self.exception(self.fired)

    @contextlib.contextmanager
    def deferred(self):
        """Hold a signal until the block is done (renames that must all happen or none)."""
        self.defer = True
        try:
            yield
        finally:
            self.defer = False
        if self.pending and not self.fired:
            self.fired = self.pending
            raise self.exception(self.pending)

    def __exit__(self, *exc):
        for signum, old in self.old.items():
            signal.signal(signum, old)
        sys.unraisablehook = self.old_hook
        return False


def check_stop() -> None:
    """Raise the stop exception of the :class:`StopSignals` in effect if a stop signal fired
    and its first raise was dropped; nothing otherwise (or outside any).

    For loops that do not hold the context object (the trainer's epochs and batches, under the
    CLI's or a sweep job's context): a signal that lands while a finaliser runs (a data
    loader's iterator shutting its worker processes down at the end of an epoch) has its
    exception printed and dropped by Python, and the work would go on to its end.
    """
    stop = getattr(signal.getsignal(signal.SIGINT), "__self__", None)
    if isinstance(stop, StopSignals):
        stop.check()


__all__ = [
    "STOP_SIGNALS",
    "Interrupted",
    "StopSignals",
    "check_stop",
    "ignore_in_worker",
    "starting_workers",
]
