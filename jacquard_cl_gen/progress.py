"""Progress bars and status lines on stderr: shown by the ``jcl-gen`` CLI, off in library calls.

A library stays quiet unless asked: ``build``, ``score_predictions``, ``train_run`` and the
rest print nothing by default. The CLI turns the output on for the command it runs (``jcl-gen
-q`` keeps it off); from Python, ``with show_progress():`` (or ``set_quiet(False)``) turns it on.
"""

import contextlib
import sys

from tqdm import tqdm

# No monitor thread: a process-directed signal may be delivered to any thread that does not block
# it, and while the build starts its workers (builder/pool.py) the stop signals are blocked in the
# main thread and ignored: one delivered to tqdm's monitor thread then would be lost.
tqdm.monitor_interval = 0

_quiet = True


def set_quiet(quiet: bool) -> None:
    """Turn progress bars and status lines off (True) or on (False) for this process."""
    global _quiet
    _quiet = bool(quiet)


def is_quiet() -> bool:
    return _quiet


@contextlib.contextmanager
def show_progress(enabled: bool = True):
    """Within the block, progress bars and status lines are shown (``enabled``) or not."""
    before = _quiet
    set_quiet(not enabled)
    try:
        yield
    finally:
        set_quiet(before)


def progress(iterable=None, *, desc: str, total=None, unit: str = "it", leave: bool = True):
    """A tqdm bar on stderr, disabled when quiet."""
    return tqdm(
        iterable,
        desc=desc,
        total=total,
        unit=unit,
        leave=leave,
        file=sys.stderr,
        disable=_quiet,
        dynamic_ncols=True,
    )


def echo(message: str) -> None:
    """A status line on stderr, unless quiet."""
    if not _quiet:
        print(message, file=sys.stderr)
