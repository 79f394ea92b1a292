"""Installed, not cloned: a wheel of the project, installed into a fresh virtual environment, runs
the README's commands from an empty folder outside the repository.

Offline and fast: the wheel is built without build isolation when this environment's setuptools
is new enough (else pip fetches setuptools as usual), installed with ``--no-deps``, and the fresh
environment sees this environment's dependencies (numpy, h5py, ...) through a ``.pth`` line, so
nothing is downloaded; jacquard_cl_gen itself comes from the wheel only.
"""

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: what the wheel is built from: everything the packaging reads, nothing else
SOURCES = (
    "pyproject.toml",
    "setup.py",
    "README.md",
    "LICENSE",
    "jacquard_cl_gen",
    "recipes",
    "manifests",
)
#: the README's quick check, run as a user would (see "Check an installation" there)
COMMANDS = (
    "jcl-gen build tiny --sample tiny --out check/",
    "jcl-gen verify check/ --manifest tiny-sample",
)


def _setuptools_is_recent() -> bool:
    try:
        return int(metadata.version("setuptools").split(".")[0]) >= 77
    except (metadata.PackageNotFoundError, ValueError):
        return False


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    src = tmp_path_factory.mktemp("src")  # a copy: the build writes build/ and *.egg-info
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(
                ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc")
            )
        else:
            shutil.copy2(ROOT / name, src / name)
    dist = tmp_path_factory.mktemp("dist")
    command = [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(dist), str(src)]
    if _setuptools_is_recent():  # offline: this environment's setuptools builds it
        command.insert(4, "--no-build-isolation")
    subprocess.run(command, check=True, capture_output=True, text=True)
    (found,) = dist.glob("jacquard_cl_gen-*.whl")
    return found


def test_wheel_holds_the_shipped_files_once(wheel):
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        for folder, suffix in (("recipes", ".yaml"), ("manifests", ".json")):
            for path in (ROOT / folder).glob(f"*{suffix}"):
                inside = f"jacquard_cl_gen/_shipped/{folder}/{path.name}"
                assert archive.read(inside) == path.read_bytes(), inside
    assert "jacquard_cl_gen/resources.py" in names
    assert not any(n.startswith(("recipes/", "manifests/", "tests/")) for n in names)


def test_readme_commands_run_from_an_installed_wheel(wheel, tmp_path):
    readme = (ROOT / "README.md").read_text()
    for line in COMMANDS:
        assert line in readme, line
    env_dir = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True)
    python = env_dir / "bin" / "python"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(python),
            "install",
            "-q",
            "--no-deps",
            str(wheel),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    site = Path(
        subprocess.run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
    )
    # this environment's dependencies, as a path line: its own .pth files (an editable
    # jacquard_cl_gen) are not run from there, so the package comes from the wheel alone
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (site / "zz_test_dependencies.pth").write_text("\n".join(sorted(deps)) + "\n")
    work = tmp_path / "empty"
    work.mkdir()
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("PYTHONPATH", "JACQUARD_ROOT", "SHAPENET_METADATA")
    }
    env.update(
        JCL_CACHE=str(tmp_path / "cache"),
        PATH=f"{env_dir / 'bin'}{os.pathsep}{env.get('PATH', '')}",
    )
    where = subprocess.run(
        [str(python), "-c", "import jacquard_cl_gen; print(jacquard_cl_gen.__file__)"],
        cwd=work,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    assert where.startswith(str(site)), where
    outputs = []
    for line in COMMANDS + ("jcl-gen recipes --copy default my.yaml",):
        done = subprocess.run(
            line.split(), cwd=work, env=env, capture_output=True, text=True, timeout=600
        )
        assert done.returncode == 0, (line, done.stdout, done.stderr)
        outputs.append(done.stdout)
    assert outputs[1].startswith("OK: ") and "tiny-sample.json" in outputs[1]
    assert (work / "my.yaml").read_bytes() == (ROOT / "recipes" / "default.yaml").read_bytes()
    assert sorted(p.name for p in work.iterdir()) == ["check", "my.yaml"]
