"""Progress bars on stderr, silenced globally by ``jcl-gen -q``."""
import sys

from tqdm import tqdm

# No monitor thread: a process-directed signal may be delivered to any thread that does not block
# it, and while the build starts its workers (builder/pool.py) the stop signals are blocked in the
# main thread and ignored: one delivered to tqdm's monitor thread then would be lost.
tqdm.monitor_interval = 0

_quiet = False


def set_quiet(quiet: bool) -> None:
    global _quiet
    _quiet = bool(quiet)


def is_quiet() -> bool:
    return _quiet


def progress(iterable=None, *, desc: str, total=None, unit: str = "it", leave: bool = True):
    """A tqdm bar on stderr, disabled when quiet."""
    return tqdm(iterable, desc=desc, total=total, unit=unit, leave=leave,
                file=sys.stderr, disable=_quiet, dynamic_ncols=True)


def echo(message: str) -> None:
    """A status line on stderr, unless quiet."""
    if not _quiet:
        print(message, file=sys.stderr)
