"""Installed, not cloned: a wheel of the project, installed into a fresh virtual environment, runs
the README's commands from an empty folder outside the repository.

Offline and fast: the wheel is built without build isolation when this environment's setuptools
is new enough (else pip fetches setuptools as usual), installed with ``--no-deps``, and the fresh
environment sees this environment's dependencies (numpy, h5py, ...) through a ``.pth`` line, so
nothing is downloaded; jacquard_cl_gen itself comes from the wheel only.
"""

import ast
import importlib.util
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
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


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> tuple:
    """A fresh virtual environment with the wheel installed: ``(python, site folder, env)``."""
    tmp_path = tmp_path_factory.mktemp("installed")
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
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("PYTHONPATH", "JACQUARD_ROOT", "SHAPENET_METADATA")
    }
    env.update(
        JCL_CACHE=str(tmp_path / "cache"),
        PATH=f"{env_dir / 'bin'}{os.pathsep}{env.get('PATH', '')}",
    )
    return python, site, env


def test_readme_commands_run_from_an_installed_wheel(installed, tmp_path):
    python, site, env = installed
    readme = (ROOT / "README.md").read_text()
    for line in COMMANDS:
        assert line in readme, line
    work = tmp_path / "empty"
    work.mkdir()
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


def _torch_pairs() -> dict:
    """``TORCH_PAIRS`` of jacquard_cl_gen/avalanche/__init__.py, read without importing it."""
    tree = ast.parse((ROOT / "jacquard_cl_gen" / "avalanche" / "__init__.py").read_text())
    (value,) = [
        node.value
        for node in tree.body
        if isinstance(node, (ast.Assign, ast.AnnAssign))
        and any(getattr(t, "id", None) == "TORCH_PAIRS" for t in getattr(node, "targets", []))
    ]
    return ast.literal_eval(value)


def test_avalanche_install_line_of_the_wheel_is_the_docs(installed, tmp_path):
    """Without avalanche-lib, the installed wheel's import error gives one pip command, the
    one docs/your-method.md gives for this CPU; the docs give one per CPU the package knows,
    with the pairs .ci/run installs."""
    if importlib.util.find_spec("avalanche") is not None:
        pytest.skip("avalanche-lib is installed here: the import error cannot be seen")
    python, _, env = installed
    done = subprocess.run(
        [str(python), "-c", "import jacquard_cl_gen.avalanche"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 1 and "ImportError: " in done.stderr, done.stderr
    message = done.stderr.strip().splitlines()[-1]
    found = re.search(r"install it with: (python -m pip install [^(]+?) \(", message)
    assert found, message
    line = found.group(1)
    docs = (ROOT / "docs" / "your-method.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    pairs = _torch_pairs()
    lines = {
        machine: f'python -m pip install "jacquard-cl-gen[avalanche]" avalanche-lib==0.6.0 {pair}'
        for machine, pair in pairs.items()
    }
    assert line == lines.get(platform.machine(), lines["x86_64"])
    for machine, expected in lines.items():
        assert f"\n{expected}\n" in docs, machine
        case = r"\*" if machine == "x86_64" else machine  # .ci/run's default case is x86_64's
        assert re.search(rf'{case}\)\s+pair="{re.escape(pairs[machine])}"', ci), machine


@pytest.mark.skipif(
    os.environ.get("JCL_TEST_PIP_RESOLVE") != "1",
    reason="asks the package index (pip --dry-run); set JCL_TEST_PIP_RESOLVE=1 to run",
)
@pytest.mark.parametrize("beside", ["fresh", "this environment's packages"])
def test_avalanche_install_line_resolves_to_its_pair(wheel, beside, tmp_path):
    """pip's resolver, given the install line with the built wheel in place of the name, picks
    exactly the line's torch / torchvision pair and avalanche-lib: in a fresh environment, and
    in one that sees this environment's packages (its CPU-only torch, where it has one)."""
    env_dir = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True)
    python = env_dir / "bin" / "python"
    if beside != "fresh":
        site = subprocess.run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
        deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
        (Path(site) / "zz_test_dependencies.pth").write_text("\n".join(sorted(deps)) + "\n")
    pair = _torch_pairs().get(platform.machine(), _torch_pairs()["x86_64"])
    line = f'python -m pip install "{wheel}[avalanche]" avalanche-lib==0.6.0 {pair}'
    report = tmp_path / "report.json"
    arguments = [a.strip('"') for a in line.split()[4:]]
    done = subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--dry-run"]
        + ["--report", str(report), *arguments],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    chosen = {
        item["metadata"]["name"].lower(): item["metadata"]["version"]
        for item in json.loads(report.read_text())["install"]
    }
    expected = dict(requirement.split("==") for requirement in pair.split())
    assert {name: chosen.get(name) for name in expected} == expected, chosen
    assert (
        chosen.get("avalanche-lib") == "0.6.0"
        and chosen.get("jacquard-cl-gen") == wheel.name.split("-")[1]
    )
