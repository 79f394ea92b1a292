"""Reading input files safely: regular files only, each kind of file with a size limit.

A FIFO given as ``RGB.png`` blocks ``open()`` until a writer comes (a build that hangs);
``/dev/zero`` linked as ``grasps.txt`` reads without end (memory until the kernel kills the
process). Every input file the tool reads (the scene files, metadata, recipes, background
images) goes through :func:`read_regular_file`, which looks at what the path is before
reading it and never reads more than the limit of its kind.
"""
from __future__ import annotations

import os
import stat

from ..errors import SourceError

MiB = 1 << 20
#: Largest file of each kind read, in bytes; far above the real files (a Jacquard RGB.png is
#: ~1-2 MiB, a float32 1024² TIFF 4 MiB, a grasps.txt rarely over 100 kB, ShapeNetSem's
#: metadata.csv ~4 MiB), small enough that a wrong file fails at once instead of filling memory.
SIZE_LIMITS = {
    "RGB image": 64 * MiB,
    "depth image": 64 * MiB,
    "mask": 64 * MiB,
    "grasps file": 16 * MiB,
    "metadata": 512 * MiB,
    "taxonomy": 64 * MiB,
    "recipe": 4 * MiB,
    "background image": 256 * MiB,
}
DEFAULT_LIMIT = 64 * MiB

_O_FLAGS = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0) \
    | getattr(os, "O_BINARY", 0)


def file_kind(mode: int) -> str:
    """What a ``st_mode`` is, in words: ``"a regular file"``, ``"a folder"``, ``"a FIFO (named pipe)"``..."""
    for test, name in ((stat.S_ISREG, "a regular file"), (stat.S_ISDIR, "a folder"),
                       (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def not_regular(path) -> str | None:
    """Why ``path`` (links followed) is not a regular file: ``"missing"`` or ``"a folder"``,
    ``"a FIFO (named pipe)"``...; ``None`` for a regular file."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return "missing"
    except OSError as exc:
        return f"unreadable ({exc.strerror or exc})"
    return None if stat.S_ISREG(mode) else file_kind(mode)


def _size_text(n: int) -> str:
    return f"{n / MiB:.1f} MiB" if n >= MiB else f"{n} bytes"


def check_regular(path, what: str, error=SourceError, limit: int | None = None) -> os.stat_result:
    """``os.stat`` of ``path`` (links followed) after checking that it is a regular file within limit.

    Parameters
    ----------
    path : str or os.PathLike
    what : str
        What the file holds, for the message and the limit (a key of :data:`SIZE_LIMITS`).
    error : type
        The :class:`~jacquard_cl_gen.errors.JclError` subclass to raise.
    limit : int, optional
        Size limit in bytes; default ``SIZE_LIMITS.get(what, DEFAULT_LIMIT)``.

    Raises
    ------
    error
        ``"<path>: cannot read <what>: <reason>"``, ``"<path>: <what> is a folder, not a regular
        file"`` or ``"<path>: <what> is 80.0 MiB, over the 64.0 MiB limit for a <what>"``.
    """
    try:
        info = os.stat(path)
    except OSError as exc:
        raise error(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    _check_stat(path, what, info, error, limit)
    return info


def _check_stat(path, what, info, error, limit):
    if not stat.S_ISREG(info.st_mode):
        raise error(f"{path}: {what} is {file_kind(info.st_mode)}, not a regular file")
    limit = SIZE_LIMITS.get(what, DEFAULT_LIMIT) if limit is None else int(limit)
    if info.st_size > limit:
        raise error(f"{path}: {what} is {_size_text(info.st_size)}, over the "
                    f"{_size_text(limit)} limit for a {what}")


def read_regular_file(path, what: str, error=SourceError, limit: int | None = None) -> bytes:
    """The content of a regular file of at most ``limit`` bytes; see :func:`check_regular`.

    The path is checked before it is opened (opening some devices has effects) and the open
    file again (the path may have changed in between); the open never blocks (``O_NONBLOCK``:
    a FIFO is refused, not waited on), and at most ``limit + 1`` bytes are read, so a file
    that grows while it is read is refused too.
    """
    limit = SIZE_LIMITS.get(what, DEFAULT_LIMIT) if limit is None else int(limit)
    check_regular(path, what, error, limit)
    try:
        fd = os.open(path, _O_FLAGS)
    except OSError as exc:
        raise error(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        _check_stat(path, what, info, error, limit)
        with os.fdopen(fd, "rb", closefd=True) as handle:
            fd = None
            # read(n) allocates n bytes up front: ask for the size fstat gave (+1 to see growth)
            data = handle.read(info.st_size + 1)
            if len(data) > info.st_size:   # grown since fstat: read on, never past the limit
                data += handle.read(limit + 1 - len(data))
    except OSError as exc:
        raise error(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    finally:
        if fd is not None:
            os.close(fd)
    if len(data) > limit:
        raise error(f"{path}: {what} grew past the {_size_text(limit)} limit while being read")
    return data


def read_regular_text(path, what: str, error=SourceError, limit: int | None = None,
                      encoding: str = "utf-8") -> str:
    """:func:`read_regular_file` decoded as text; a decoding error names the line."""
    data = read_regular_file(path, what, error, limit)
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        name = "UTF-8" if encoding.lower().startswith("utf-8") else encoding
        raise error(f"{path}:{line}: {what} is not {name} text "
                    f"(byte {data[exc.start]:#04x})") from None


__all__ = ["SIZE_LIMITS", "DEFAULT_LIMIT", "file_kind", "check_regular", "read_regular_file",
           "read_regular_text"]
