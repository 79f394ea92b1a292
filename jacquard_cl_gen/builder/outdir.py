"""The output folder of a build: one build at a time, temporary names, the final renames.

A build writes every output under a temporary name ``<name>.tmp-<pid>`` in the output
folder and renames them into place only once all are complete (:meth:`OutputFolder.commit`),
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
import re
from pathlib import Path

from ..errors import BuildError
from ..fileio import make_folders, os_reason, pid_alive, remove_empty_folders

LOCK_NAME = ".jcl-build.lock"
#: ``<name>.tmp-<pid>``: the temporary of an output ``<name>`` written by process ``pid``
TMP_PATTERN = re.compile(r"^(?P<name>.+)\.tmp-(?P<pid>[0-9]+)$")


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
            try:
                fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                raise BuildError(
                    f"{self.path}: cannot write in the output folder ({os_reason(exc)})"
                ) from None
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
            # points elsewhere (or nowhere), this lock guards a dead file; take a fresh one.
            try:
                same = os.stat(lock).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        self._fd = fd
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        except OSError:  # the pid is only for the message of a second build
            pass

    def release(self) -> None:
        """Remove the lock file and release the lock (the folder itself stays, as the user named it)."""
        if self._fd is not None:
            try:
                os.unlink(self.path / LOCK_NAME)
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
            if path.is_symlink() or path.exists():
                if path.is_dir():
                    raise BuildError(
                        f"{path}: is a folder, not a build output; move it away "
                        f"(--force only replaces files)"
                    )
                if not path.is_file():
                    raise BuildError(f"{path}: is not a regular file; move it away")
                if not self.force:
                    raise BuildError(f"{path}: already exists (use --force to replace it)")

    def _remove_stale(self):
        names = set(self.outputs)
        for entry in sorted(self.path.iterdir()):
            found = TMP_PATTERN.match(entry.name)
            if not found or found.group("name") not in names:
                continue
            pid = int(found.group("pid"))
            if pid == os.getpid() or pid_alive(pid):
                continue
            try:
                entry.unlink()
                self.removed_stale.append(entry)
            except OSError:
                pass

    def temporary(self, name) -> Path:
        """The temporary path of output ``name`` (one of ``outputs``), removed by :meth:`abort`."""
        if name not in self.outputs:
            raise ValueError(f"{name} is not an output of this build")
        path = self.path / f"{name}.tmp-{os.getpid()}"
        self._temporaries[name] = path
        return path

    def write_bytes(self, name, data: bytes) -> Path:
        """Write a small output's bytes to its temporary (renamed by :meth:`commit`)."""
        path = self.temporary(name)
        with open(path, "wb") as handle:
            handle.write(data)
        return path

    def commit(self) -> None:
        """Rename every temporary to its final name, in ``outputs`` order (the manifest last)."""
        if set(self._temporaries) != set(self.outputs):
            raise RuntimeError(
                f"not every output was written: {sorted(set(self.outputs) - set(self._temporaries))}"
            )
        if not self.force:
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
