"""Progress bars and status lines on stderr: shown by the ``jcl-gen`` CLI, off in library calls.

A library stays quiet unless asked: ``build``, ``score_predictions``, ``train_run`` and the
rest print nothing by default. The CLI turns the output on for the command it runs (``jcl-gen
-q`` keeps it off); from Python, ``with show_progress():`` (or ``set_quiet(False)``) turns it on.

Bars are drawn only on a terminal: written to a file or a pipe (a sweep's run log, a Slurm job's
output, CI) they would be carriage-return redraws, kilobytes per line that ``tail`` cannot show.
There the status lines alone remain, which the long loops print once per step (the trainer: one
line per epoch and per task test).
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


def _terminal(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):  # a replaced or closed stream
        return False


def progress(iterable=None, *, desc: str, total=None, unit: str = "it", leave: bool = True):
    """A tqdm bar on stderr, disabled when quiet or when stderr is not a terminal."""
    return tqdm(
        iterable,
        desc=desc,
        total=total,
        unit=unit,
        leave=leave,
        file=sys.stderr,
        disable=_quiet or not _terminal(sys.stderr),
        dynamic_ncols=True,
    )


def echo(message: str) -> None:
    """A status line on stderr, unless quiet."""
    if not _quiet:
        print(message, file=sys.stderr)
