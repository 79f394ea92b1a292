"""The output folder of a build: one build at a time, temporary names, the final renames.

A build writes every output under a temporary name ``<name>.tmp-<pid>-<random>`` in the output
folder (created exclusively under a name nobody can guess: never through a link planted there) and renames them into place only once all are complete (:meth:`OutputFolder.commit`),
so an interrupted or failed build leaves nothing at the final paths. For the whole build,
renames included, it holds an exclusive lock (``flock``) on ``<out>/.jcl-build.lock``: a
second build into the same folder fails at once instead of interleaving its renames with the
first one's. Under the lock, temporaries left by a build that was killed (``kill -9``, power
loss: no cleanup ran) are removed when their process no longer exists. A build that fails or
is stopped removes the folder again if it created it and nothing else was written there.
"""

import errno
import fcntl
import os
import stat
from pathlib import Path

from ..errors import ArgumentError, BuildError
from ..fileio import (
    check_temporary,
    create_temporary,
    file_kind,
    make_folders,
    open_temporary,
    os_reason,
    remove_empty_folders,
    remove_stale_temporaries_in,
    replaceable,
    temporary_pattern,
)

LOCK_NAME = ".jcl-build.lock"
#: ``<name>.tmp-<pid>-<random>``: the temporary of an output ``<name>`` written by process ``pid``
#: (``<name>.tmp-<pid>``: as earlier versions named it)
TMP_PATTERN = temporary_pattern(prefix="")


class OutputFolder:
    """The locked output folder of one build.

    Parameters
    ----------
    path : Path
        The ``--out`` folder (created, with missing parents, by :meth:`acquire`).
    outputs : list of str
        File names the build writes there, in commit order (the manifest last).
    force : bool
        Replace existing outputs (only at :meth:`commit`, once every new file is complete).
    """

    def __init__(self, path, outputs, force=False):
        self.path = Path(path)
        self.outputs = list(outputs)
        self.force = force
        self.removed_stale = []
        self.created = []
        self._fd = None
        self._temporaries = {}
        self._created = {}

    # -- lock ---------------------------------------------------------------------------
    def acquire(self) -> "OutputFolder":
        """Create the folder if needed, take the lock, check the final paths, drop stale temporaries."""
        if self.path.exists() and not self.path.is_dir():
            raise BuildError(f"{self.path}: --out is not a folder")
        self.created = make_folders(self.path, "output", BuildError)
        try:
            self._lock()
            self._check_targets()
            self._remove_stale()
        except BaseException:
            self.release()
            remove_empty_folders(self.created)
            raise
        return self

    def _lock(self):
        lock = self.path / LOCK_NAME
        while True:
            fd = _open_lock(lock)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = _read_pid(fd)
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    who = f"process {holder}" if holder else "another process"
                    raise BuildError(
                        f"{self.path}: another build ({who}) is writing into this folder "
                        f"(lock {LOCK_NAME}); wait for it to finish or use another --out"
                    ) from None
                raise BuildError(
                    f"{self.path}: cannot lock the output folder ({os_reason(exc)})"
                ) from None
            # The previous holder unlinks the lock file before releasing it: if the name now
            # holds another file (or nothing), this lock guards a dead file; take a fresh one.
            if _same_file(lock, fd):
                break
            os.close(fd)
        self._fd = fd
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        except OSError:  # the pid is only for the message of a second build
            pass

    def release(self) -> None:
        """Remove the lock file and release the lock (the folder itself stays, as the user named it).

        Only the file this build locked is removed: whatever took its name meanwhile stays."""
        if self._fd is not None:
            lock = self.path / LOCK_NAME
            try:
                if _same_file(lock, self._fd):
                    os.unlink(lock)
            except OSError:
                pass
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self.abort()
        self.release()
        if (
            exc_type is not None
        ):  # a build that failed or was stopped: a folder it made stays only if used
            remove_empty_folders(self.created)
        return False

    # -- final paths and temporaries --------------------------------------------------------
    def final(self, name) -> Path:
        return self.path / name

    def _check_targets(self):
        for name in self.outputs:
            path = self.final(name)
            kind = replaceable(path)
            if kind == "a folder":
                raise BuildError(
                    f"{path}: is a folder, not a build output; move it away "
                    f"(--force only replaces files)"
                )
            if kind is not None:  # a link too: --force replaces only regular files of ours
                raise BuildError(f"{path}: is {kind}, not a regular file; move it away")
            if os.path.lexists(path) and not self.force:
                raise BuildError(f"{path}: already exists (use --force to replace it)")

    def _remove_stale(self):
        # the temporaries of a killed build (no prefix: see temporary); links and nodes stay
        self.removed_stale = remove_stale_temporaries_in(self.path, self.outputs, prefix="")

    def temporary(self, name) -> Path:
        """The temporary path of output ``name`` (one of ``outputs``), created empty and
        exclusively (:func:`~jacquard_cl_gen.fileio.create_temporary`: never through a link
        planted at the name), removed by :meth:`abort`."""
        if name not in self.outputs:
            raise ArgumentError(f"{name} is not an output of this build")
        path, created = create_temporary(self.final(name), "build output", BuildError, prefix="")
        self._temporaries[name], self._created[name] = path, created
        return path

    def write_bytes(self, name, data: bytes) -> Path:
        """Write a small output's bytes to its temporary (renamed by :meth:`commit`)."""
        path = self.temporary(name)
        with open_temporary(path, self._created[name], "build output", BuildError) as handle:
            handle.write(data)
        return path

    def commit(self) -> None:
        """Rename every temporary to its final name, in ``outputs`` order (the manifest last).

        Each temporary must still be the file :meth:`temporary` created (never a link or
        another file put there meanwhile), and each final name a regular file or nothing."""
        if set(self._temporaries) != set(self.outputs):
            raise RuntimeError(
                f"not every output was written: {sorted(set(self.outputs) - set(self._temporaries))}"
            )
        for name in self.outputs:
            check_temporary(
                self._temporaries[name], self._created[name], "build output", BuildError
            )
        self._check_targets()  # the lock keeps other builds out; this catches anything else
        for name in self.outputs:
            os.replace(self._temporaries[name], self.final(name))
        self._temporaries = {}

    def abort(self) -> None:
        """Delete every temporary written so far."""
        for path in self._temporaries.values():
            try:
                path.unlink()
            except FileNotFoundError:
                pass
            except OSError:
                pass
        self._temporaries = {}


def _read_pid(fd) -> int:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        return int(text) if text.isdigit() else 0
    except OSError:
        return 0


def _open_lock(lock: Path) -> int:
    """Open (or create) the lock file, never through a link and never a FIFO or a device: what is
    at the name is looked at before it is opened (opening some devices has effects), the open
    does not follow a link nor block, and the open file is checked again."""
    kind = replaceable(lock)
    if kind is None:
        try:
            fd = os.open(
                lock,
                os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW | os.O_NONBLOCK,
                0o644,
            )
        except OSError as exc:
            if exc.errno != errno.ELOOP:
                raise BuildError(
                    f"{lock.parent}: cannot write in the output folder ({os_reason(exc)})"
                ) from None
            kind = "a symbolic link"
        else:
            info = os.fstat(fd)
            if stat.S_ISREG(info.st_mode) and info.st_nlink <= 1:
                return fd
            os.close(fd)
            kind = file_kind(info.st_mode)
            if stat.S_ISREG(info.st_mode):  # truncating it would truncate its other names
                kind = f"a file with {info.st_nlink - 1} other name(s) (a hard link)"
    raise BuildError(
        f"{lock}: is {kind}, not a regular file; the build lock is never opened through it "
        f"(move it away)"
    )


def _same_file(lock: Path, fd: int) -> bool:
    """Whether the name ``lock`` (not followed) is the file open as ``fd``."""
    try:
        named, held = os.lstat(lock), os.fstat(fd)
    except OSError:
        return False
    return (named.st_dev, named.st_ino) == (held.st_dev, held.st_ino)
