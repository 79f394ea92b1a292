"""The ground floor of file safety: what a path is, bounded reads of regular files, one atomic write.

Reads. A FIFO given as ``RGB.png`` blocks ``open()`` until a writer comes (a build that hangs);
``/dev/zero`` linked as ``grasps.txt`` reads without end (memory until the kernel kills the
process). Every input file the tool reads (the scene files, metadata, recipes, background
images) goes through :func:`read_regular_file`, which looks at what the path is before
reading it and never reads more than the limit of its kind.

Writes. Every file the tool writes outside a build folder (scores, predictions, preview sheets,
result JSONs, reports, checkpoints) goes through :func:`atomic_write`: a temporary name beside
the target, fsync, rename. The rename replaces whatever is at the target's name, and as root
that may be ``/dev/null`` or a device node a colleague placed in a shared folder; so an output
only ever replaces a regular file (never a device, FIFO, socket, folder or symbolic link), and
the check is made both before writing and right before the rename.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import stat
from pathlib import Path
from typing import Callable

from .errors import JclError, SourceError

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

_O_FLAGS = (
    os.O_RDONLY
    | getattr(os, "O_NONBLOCK", 0)
    | getattr(os, "O_CLOEXEC", 0)
    | getattr(os, "O_BINARY", 0)
)
_O_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
#: a new file of ours: created here or not at all, never through a link
_O_CREATE = os.O_WRONLY | os.O_CREAT | os.O_EXCL | _O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)


def temporary_pattern(prefix: str = ".") -> re.Pattern:
    """The names :func:`temporary_name` gives with ``prefix``: ``<prefix><name>.tmp-<pid>-<random>``,
    the temporary of an output ``<name>`` written by process ``pid`` (``<prefix><name>.tmp-<pid>``:
    as earlier versions named it)."""
    return re.compile(
        "^" + re.escape(prefix) + r"(?P<name>.+)\.tmp-(?P<pid>[0-9]+)(?:-[0-9a-f]+)?$"
    )


#: ``.<name>.tmp-<pid>-<random>``: the hidden temporaries of :func:`atomic_write`
TMP_PATTERN = temporary_pattern(".")


# -- what a path is ------------------------------------------------------------------------------
def file_kind(mode: int) -> str:
    """What a ``st_mode`` is, in words: ``"a regular file"``, ``"a folder"``, ``"a FIFO (named pipe)"``..."""
    for test, name in (
        (stat.S_ISREG, "a regular file"),
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISLNK, "a symbolic link"),
    ):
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


def path_kind(path) -> str | None:
    """What is at ``path`` when it is not a readable file, in words; ``None`` for a regular file
    (links followed). Tells a dangling link, a link loop and a folder apart from a missing file.

    Returns
    -------
    str or None
        ``"missing"``, ``"a symbolic link to a missing file"``, ``"a symbolic link loop"``,
        ``"a folder"``, ``"a FIFO (named pipe)"``, ``"unreadable (<reason>)"``... or ``None``.
    """
    try:
        os.stat(path)
    except OSError as exc:
        try:
            link = stat.S_ISLNK(os.lstat(path).st_mode)
        except OSError:
            link = False
        if link and exc.errno == errno.ELOOP:
            return "a symbolic link loop"
        if link and isinstance(exc, FileNotFoundError):
            return "a symbolic link to a missing file"
        if isinstance(exc, FileNotFoundError):
            return "missing"
    return not_regular(path)


def _size_text(n: int) -> str:
    return f"{n / MiB:.1f} MiB" if n >= MiB else f"{n} bytes"


# -- bounded reads -------------------------------------------------------------------------------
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
        kind = path_kind(path)
        if kind and kind.startswith("a symbolic link"):
            raise error(f"{path}: cannot read {what}: it is {kind}") from None
        raise error(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    _check_stat(path, what, info, error, limit)
    return info


def _check_stat(path, what, info, error, limit):
    if not stat.S_ISREG(info.st_mode):
        raise error(f"{path}: {what} is {file_kind(info.st_mode)}, not a regular file")
    limit = SIZE_LIMITS.get(what, DEFAULT_LIMIT) if limit is None else int(limit)
    if info.st_size > limit:
        raise error(
            f"{path}: {what} is {_size_text(info.st_size)}, over the "
            f"{_size_text(limit)} limit for a {what}"
        )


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
            if len(data) > info.st_size:  # grown since fstat: read on, never past the limit
                data += handle.read(limit + 1 - len(data))
    except OSError as exc:
        raise error(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    finally:
        if fd is not None:
            os.close(fd)
    if len(data) > limit:
        raise error(f"{path}: {what} grew past the {_size_text(limit)} limit while being read")
    return data


def read_regular_text(
    path, what: str, error=SourceError, limit: int | None = None, encoding: str = "utf-8"
) -> str:
    """:func:`read_regular_file` decoded as text; a decoding error names the line."""
    data = read_regular_file(path, what, error, limit)
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        name = "UTF-8" if encoding.lower().startswith("utf-8") else encoding
        raise error(
            f"{path}:{line}: {what} is not {name} text (byte {data[exc.start]:#04x})"
        ) from None


# -- writes --------------------------------------------------------------------------------------
def os_reason(exc: OSError) -> str:
    """The system's words for an OSError, also from h5py's messages (``errno = 28, error message = ...``)."""
    text = str(exc)
    found = re.search(r"error message = '([^']+)'", text)
    if found:
        return found.group(1)
    if exc.errno is not None and exc.strerror:
        return exc.strerror
    return text.splitlines()[0] if text else type(exc).__name__


def pid_alive(pid: int) -> bool:
    """Whether a process with this id exists (on this machine, in this PID namespace)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def replaceable(path) -> str | None:
    """Why an output may not be written at ``path``: ``None`` when nothing is there or a regular
    file is (links not followed), else what is there in words (``"a character device"``,
    ``"a symbolic link"``, ``"a folder"``...)."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return None
    except OSError as exc:
        return f"unreadable ({exc.strerror or exc})"
    return None if stat.S_ISREG(mode) else file_kind(mode)


def check_output(path, what: str, error=JclError) -> Path:
    """Refuse an output path whose name holds anything but a regular file (or nothing).

    Raises
    ------
    error
        ``"<path>: is a character device, not a regular file; the <what> is written only over
        a regular file (nothing was written)"``.
    """
    path = Path(path)
    kind = replaceable(path)
    if kind is not None:
        raise error(
            f"{path}: is {kind}, not a regular file; the {what} is written only over a "
            f"regular file (nothing was written)"
        )
    return path


def check_output_folder(path, what: str, error=JclError) -> Path:
    """Refuse an output folder that exists as anything but a folder (links to folders followed)."""
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        kind = replaceable(path)  # a dangling link: mkdir would fail with "File exists"
        if kind is None:
            return path
        raise error(
            f"{path}: is {path_kind(path) or kind}, not a folder; the {what} goes into a "
            f"folder (nothing was written)"
        ) from None
    except OSError as exc:
        raise error(f"{path}: cannot use it as the {what} folder ({os_reason(exc)})") from None
    if not stat.S_ISDIR(mode):
        raise error(
            f"{path}: is {file_kind(mode)}, not a folder; the {what} goes into a folder "
            f"(nothing was written)"
        )
    return path


def make_folders(path, what: str, error=JclError) -> list:
    """Create folder ``path`` with its missing parents; returns the folders created, deepest first
    (for :func:`remove_empty_folders`). Refuses, in one line, a path that is not a folder."""
    path = Path(path)
    check_output_folder(path, what, error)
    missing = []
    probe = path
    while not os.path.lexists(probe) and probe != probe.parent:
        missing.append(probe)
        probe = probe.parent
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise error(f"{path}: cannot create the {what} folder ({os_reason(exc)})") from None
    return missing


def private_folder(path, what: str, error=JclError) -> Path:
    """Folder ``path``, made (mode 0700) if missing, that nobody but this user can write into.

    For folders whose files we later load as code (submitit's pickles): a symbolic link there
    would send our writes, and the loads, elsewhere; a folder of another user, or one others may
    write to, lets them plant or swap files. Each is refused in one line rather than repaired
    (a chmod leaves an owner its access, and what it planted in place).

    Raises
    ------
    error
        ``"<path>: the <what> folder is a symbolic link; ..."``, ``"... belongs to uid 1000,
        not to uid 0 ..."``, ``"... may be written by others (mode 0777) ..."``.
    """
    path = Path(path)
    try:
        path.mkdir(mode=0o700)
    except FileExistsError:
        pass
    except OSError as exc:
        raise error(f"{path}: cannot create the {what} folder ({os_reason(exc)})") from None
    try:
        info = os.lstat(path)
    except OSError as exc:
        raise error(f"{path}: cannot use it as the {what} folder ({os_reason(exc)})") from None
    fix = "remove it (jcl-gen makes it anew) or use another output folder"
    if not stat.S_ISDIR(info.st_mode):
        raise error(f"{path}: the {what} folder is {file_kind(info.st_mode)}, not a folder; {fix}")
    if info.st_uid != os.geteuid():
        raise error(
            f"{path}: the {what} folder belongs to uid {info.st_uid}, not to uid {os.geteuid()} "
            f"who runs this; {fix}"
        )
    if info.st_mode & 0o022:
        raise error(
            f"{path}: the {what} folder may be written by others (mode "
            f"{stat.S_IMODE(info.st_mode):04o}); {fix}"
        )
    return path


def remove_empty_folders(created) -> None:
    """Remove the folders :func:`make_folders` created, deepest first, as long as they are empty:
    a run that failed or was stopped before writing anything leaves no trace."""
    for folder in created:
        try:
            os.rmdir(folder)
        except OSError:  # not empty (something was written, by us or someone else): stays
            return


@contextlib.contextmanager
def output_folder(path, what: str, error=JclError):
    """Context of a run writing into folder ``path``: created if missing (refused if not a
    folder), and removed again, with the parents it needed, if the run fails or is stopped
    while the folder is still empty."""
    created = make_folders(path, what, error)
    try:
        yield Path(path)
    except BaseException:
        remove_empty_folders(created)
        raise


def make_own_folder(path, what: str, error=JclError, create: bool = True) -> Path:
    """Create folder ``path`` inside a folder of ours (its parent exists), or accept the real
    folder already there: a symbolic link at the name (to a folder elsewhere) or anything but
    a folder is refused, so that nothing is written through it. ``create=False`` only checks
    (before the work: a run that fails leaves no empty folder behind).

    Raises
    ------
    error
        ``"<path>: is a symbolic link, not a folder of ours; the <what> is not written through
        it (move it away)"``.
    """
    path = Path(path)
    if not create and not os.path.lexists(path):
        return path
    try:
        if create:
            os.mkdir(path, 0o777)
            return path
    except FileExistsError:
        pass
    except OSError as exc:
        raise error(f"{path}: cannot create the {what} folder ({os_reason(exc)})") from None
    mode = os.lstat(path).st_mode
    if not stat.S_ISDIR(mode):
        raise error(
            f"{path}: is {file_kind(mode)}, not a folder of ours; the {what} is not written "
            f"through it (move it away)"
        )
    return path


def check_outputs(paths, what: str, error=JclError) -> None:
    """:func:`check_output` of each path: refused before any work if one holds a non-regular file."""
    for path in paths:
        check_output(path, what, error)


def remove_stale_temporaries(path) -> list:
    """Remove ``.<name>.tmp-<pid>`` files beside ``path`` whose process no longer exists
    (left by a ``kill -9``): :func:`remove_stale_temporaries_in` of ``path``'s folder and name.
    Returns what was removed."""
    path = Path(path)
    return remove_stale_temporaries_in(path.parent, [path.name])


def remove_stale_temporaries_in(folder, names, prefix: str = ".") -> list:
    """Remove the temporaries in ``folder`` of the outputs ``names`` (named as
    :func:`temporary_name` names them with ``prefix``) whose process no longer exists, left by
    a run that was killed (``kill -9``, power loss: no cleanup ran).

    Links, folders, other nodes and other names are left alone (a temporary of ours is always
    a regular file), and so are the temporaries of this process and of processes still alive.
    Returns the removed paths, by name; a folder that cannot be listed removes nothing.
    """
    pattern, names = temporary_pattern(prefix), set(names)
    removed = []
    try:
        entries = sorted(os.scandir(folder), key=lambda entry: entry.name)
    except OSError:
        return removed
    for entry in entries:
        found = pattern.match(entry.name)
        if not found or found.group("name") not in names:
            continue
        pid = int(found.group("pid"))
        if pid == os.getpid() or pid_alive(pid):
            continue
        try:
            if entry.is_file(follow_symlinks=False):  # a link or a node there was never ours
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            pass
    return removed


def temporary_name(target, prefix: str = ".") -> Path:
    """A fresh temporary name beside ``target``: ``<prefix><name>.tmp-<pid>-<random>``.

    The pid tells a later run whose temporary it is (removed once that process is gone); the
    random part makes the name impossible to guess, so nothing can be planted there ahead of
    us (a pid is reused predictably: links planted for the coming pids were written through).
    """
    target = Path(target)
    return target.with_name(f"{prefix}{target.name}.tmp-{os.getpid()}-{secrets.token_hex(6)}")


def create_temporary(target, what: str = "file", error=JclError, *, prefix: str = "."):
    """Create a new, empty regular file of ours beside ``target``, never through a planted link.

    The file gets a :func:`temporary_name` and is created exclusively (``O_CREAT | O_EXCL |
    O_NOFOLLOW``): whatever is at a name already (a link, a device, a file of someone else) is
    neither followed nor removed; the creation just takes another name.

    Parameters
    ----------
    target : str or Path
        The output the temporary stands for (its folder exists).
    what, error
        For the message, as in :func:`atomic_write`.
    prefix : str
        Put before the name (``"."`` hides it; a build folder's temporaries have none).

    Returns
    -------
    (Path, os.stat_result)
        The temporary and its ``fstat``: :func:`check_temporary` compares it before the rename.

    Raises
    ------
    error
        ``"<tmp>: cannot create the temporary <what> (<reason>); nothing was written"``.
    """
    for _ in range(8):  # a random name taken: only by a chance of 2**-48 or by someone listing
        tmp = temporary_name(target, prefix)
        try:
            fd = os.open(tmp, _O_CREATE, 0o644)
        except FileExistsError:
            continue
        except OSError as exc:
            raise error(
                f"{tmp}: cannot create the temporary {what} ({os_reason(exc)}); nothing was written"
            ) from None
        try:
            return tmp, os.fstat(fd)
        finally:
            os.close(fd)
    raise error(f"{target}: cannot create a temporary {what} beside it (every name taken)")


def open_temporary(tmp, created: os.stat_result, what: str = "file", error=JclError):
    """Open the temporary :func:`create_temporary` made for writing (binary, ``"wb"``), refused
    if the name now holds anything else: never written through a link put there meanwhile."""
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_TRUNC | _O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise error(
            f"{tmp}: cannot write the temporary {what} ({os_reason(exc)}); nothing was written"
        ) from None
    info = os.fstat(fd)
    if (info.st_dev, info.st_ino) != (created.st_dev, created.st_ino):
        os.close(fd)
        raise error(
            f"{tmp}: the temporary {what} was replaced by something else; nothing was written"
        )
    return os.fdopen(fd, "wb")


def check_temporary(tmp, created: os.stat_result, what: str = "file", error=JclError) -> None:
    """Refuse ``tmp`` if it is no longer the regular file :func:`create_temporary` made
    (replaced by a link or another file while it was written): it is never renamed into place."""
    try:
        info = os.lstat(tmp)
    except OSError as exc:
        raise error(
            f"{tmp}: the temporary {what} is gone ({os_reason(exc)}); nothing was written"
        ) from None
    if not stat.S_ISREG(info.st_mode) or (info.st_dev, info.st_ino) != (
        created.st_dev,
        created.st_ino,
    ):
        raise error(
            f"{tmp}: the temporary {what} was replaced by something else; nothing was written"
        )


def fsync_file(path) -> None:
    """``fsync`` the regular file at ``path`` (a link is not followed: ``ELOOP``)."""
    fd = os.open(path, os.O_RDONLY | _O_NOFOLLOW | getattr(os, "O_NONBLOCK", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path, write: Callable[[Path], object], what: str = "file", error=JclError) -> Path:
    """Call ``write(tmp)`` for a temporary name beside ``path``, fsync it, rename it to ``path``.

    Parameters
    ----------
    path : str or Path
        The output. Missing parent folders are created.
    write : callable
        ``write(tmp)`` writes the whole content to the path ``tmp`` (created empty, mode 0644
        less the umask, under a name nobody could guess: :func:`create_temporary`).
    what : str
        What the file is, for the messages ("scores", "predictions file", ...).
    error : type
        The caller's :class:`~jacquard_cl_gen.errors.JclError` subclass.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    error
        One line: ``path`` holds something other than a regular file (a device, FIFO, socket,
        folder or symbolic link: checked before writing and again before the rename), or the
        write failed (full disk, quota, file size limit, read-only folder). Nothing is left
        behind, neither the temporary file nor a partial ``path``; an existing ``path`` stays
        as it was. Exceptions of ``write`` other than OSError propagate, after the cleanup.
    """
    path = Path(path)
    check_output(path, what, error)
    tmp, created = None, None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(path)
        tmp, created = create_temporary(path, what, error)
        write(tmp)
        check_temporary(tmp, created, what, error)
        fsync_file(tmp)
        check_output(path, what, error)  # again: the name may have changed meanwhile
        os.replace(tmp, path)
        created = None
    except OSError as exc:
        raise error(
            f"{path}: cannot write the {what} ({os_reason(exc)}); nothing was written there"
        ) from None
    finally:
        if created is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
    return path


def write_text(path, text: str, what: str = "file", error=JclError) -> Path:
    """``text`` as UTF-8 through :func:`atomic_write`."""
    return atomic_write(path, lambda tmp: tmp.write_bytes(text.encode("utf-8")), what, error)


__all__ = [
    "SIZE_LIMITS",
    "DEFAULT_LIMIT",
    "file_kind",
    "not_regular",
    "path_kind",
    "check_regular",
    "read_regular_file",
    "read_regular_text",
    "os_reason",
    "pid_alive",
    "replaceable",
    "check_output",
    "check_output_folder",
    "check_outputs",
    "make_folders",
    "make_own_folder",
    "remove_empty_folders",
    "output_folder",
    "remove_stale_temporaries",
    "remove_stale_temporaries_in",
    "temporary_pattern",
    "temporary_name",
    "create_temporary",
    "open_temporary",
    "check_temporary",
    "fsync_file",
    "atomic_write",
    "write_text",
]
