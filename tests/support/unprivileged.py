"""Running ``jcl-gen`` as an unprivileged user (``setpriv``), for the hostile-input tests that
must hold without root's powers too (root writes through any permission, so a refusal seen as
root may rest on a check an ordinary user never reaches).

As in ``test_sweep_folder.py``: the tests skip, saying why, where there is no root or no
``setpriv``, or where the interpreter and the package are not readable by that user (a
virtual environment under a 0700 home folder).
"""

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

NOBODY = 65534
PREFIX = ["setpriv", f"--reuid={NOBODY}", f"--regid={NOBODY}", "--clear-groups", "--"]
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def as_nobody(modules: str = "jacquard_cl_gen") -> list:
    """The command prefix that runs a command as uid/gid 65534, or a skip with the reason."""
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        pytest.skip("needs root and setpriv to run a command as an unprivileged user")
    probe = subprocess.run(
        [*PREFIX, sys.executable, "-c", f"import {modules}"], capture_output=True, env=ENV
    )
    if probe.returncode != 0:
        pytest.skip("the package is not readable by an unprivileged user here")
    return PREFIX


def shared_folder(request) -> Path:
    """A fresh folder everybody may write into, outside pytest's root-only folder (removed after
    the test)."""
    root = Path(tempfile.mkdtemp(prefix="jcl-hostile-"))
    request.addfinalizer(lambda: shutil.rmtree(root, ignore_errors=True))
    root.chmod(0o777)
    return root


def give(path: Path) -> None:
    """Hand ``path`` and everything below it to the unprivileged user."""
    for item in [path, *path.rglob("*")]:
        os.chown(item, NOBODY, NOBODY, follow_symlinks=False)


def run_as_nobody(*args, timeout: int = 300) -> subprocess.CompletedProcess:
    """``jcl-gen -q ARGS`` run as the unprivileged user."""
    cmd = [*PREFIX, sys.executable, "-c", "from jacquard_cl_gen.cli import main; main()", "-q"]
    return subprocess.run(
        [*cmd, *map(str, args)],
        capture_output=True,
        text=True,
        errors="replace",
        env=ENV,
        timeout=timeout,
    )
