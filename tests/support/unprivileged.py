"""Running ``jcl-gen`` as an unprivileged user (``setpriv``), for the hostile-input tests that
must hold without root's powers too (root writes through any permission, so a refusal seen as
root may rest on a check an ordinary user never reaches).

As in ``test_sweep_folder.py``: the tests skip, saying why, where there is no root or no
``setpriv``, or where the interpreter and the package are not readable by that user (a
virtual environment under a 0700 home folder).
"""

import atexit
import os
import shutil
import site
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


def _starts_as_nobody(python: str, modules: str) -> bool:
    """Whether the unprivileged user can run ``python``, import ``modules`` with it, and start
    it again from inside (a sweep starts its jobs with ``sys.executable``)."""
    child = f"import {modules}, subprocess, sys; "
    child += f"sys.exit(subprocess.run([sys.executable, '-c', 'import {modules}']).returncode)"
    try:
        probe = subprocess.run(
            [*PREFIX, python, "-c", child], capture_output=True, env=ENV, timeout=120
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return probe.returncode == 0


_PYTHONS: dict = {}


def nobody_python(modules: str = "jacquard_cl_gen, submitit, torch") -> str:
    """An interpreter the unprivileged user can execute, that imports ``modules`` and starts
    itself again (what a sweep does for its jobs), or a skip with the reason.

    ``sys.executable`` where that works (a virtual environment under a readable path, as on
    CI). Where it does not (a virtual environment whose interpreter links into a 0700 home
    folder), a virtual environment made once per session in a folder everyone may read, from
    a Python of the same version on ``PATH`` that this user can execute, seeing this
    interpreter's site-packages (the same packages, nothing installed).
    """
    as_nobody()
    if modules in _PYTHONS:
        return _PYTHONS[modules]
    if _starts_as_nobody(sys.executable, modules):
        _PYTHONS[modules] = sys.executable
        return sys.executable
    version = f"python{sys.version_info.major}.{sys.version_info.minor}"
    for folder in os.environ.get("PATH", "").split(os.pathsep):
        base = Path(folder) / version
        if not base.is_file() or not os.access(base, os.X_OK):
            continue
        venv = Path(tempfile.mkdtemp(prefix="jcl-nobody-venv-"))
        atexit.register(shutil.rmtree, venv, ignore_errors=True)
        made = subprocess.run(
            [str(base), "-m", "venv", "--without-pip", str(venv)], capture_output=True
        )
        if made.returncode != 0:
            continue
        (packages,) = (venv / "lib").glob("python*/site-packages")
        lines = [f"import site; site.addsitedir({p!r})\n" for p in site.getsitepackages()]
        (packages / "parent-site-packages.pth").write_text("".join(lines))
        for path in [venv, *venv.rglob("*")]:
            if not path.is_symlink():
                path.chmod(0o755 if path.is_dir() else 0o644)
        python = str(venv / "bin" / "python")
        if _starts_as_nobody(python, modules):
            _PYTHONS[modules] = python
            return python
    pytest.skip(
        f"no interpreter the unprivileged user can execute with {modules} "
        f"({sys.executable} is not, and no {version} on PATH is)"
    )
