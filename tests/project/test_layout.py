"""The layout of tests/ (tests/README.md): test files mirror the package, suites live in their folders.

``tests/<dirs>/test_<name>.py`` tests ``jacquard_cl_gen/<dirs>/<name>.py``, or the subpackage
``jacquard_cl_gen/<dirs>/<name>/`` as a whole; a suite that cuts across packages is a file in one of
the folders of :data:`tests.support.suites.SUITES`, whose conftest marks all of it; helpers and data
are in ``tests/support/``. A file anywhere else is named in one line with the path it should have.
"""

import ast
import json
import subprocess
import sys
from collections import Counter
from pathlib import Path, PurePosixPath

from tests.support.suites import SUITES

ROOT = Path(__file__).resolve().parents[2]
TESTS = ROOT / "tests"
PACKAGE = ROOT / "jacquard_cl_gen"
SUPPORT = "support"
#: Modules that nearly every test imports for an exception or the CLI: a weak hint of what it tests.
DOORS = {"jacquard_cl_gen.errors", "jacquard_cl_gen.cli"}


def _module_path(dotted: str):
    """``jacquard_cl_gen.a.b`` -> its file or package folder, or None."""
    path = PACKAGE.parent.joinpath(*dotted.split("."))
    if path.with_suffix(".py").is_file():
        return path.with_suffix(".py")
    if (path / "__init__.py").is_file():
        return path
    return None


def mirror(test_file: PurePosixPath):
    """The module or subpackage that ``tests/<dirs>/test_<name>.py`` mirrors, or None."""
    if not test_file.name.startswith("test_") or test_file.suffix != ".py":
        return None
    dotted = ".".join(("jacquard_cl_gen", *test_file.parts[:-1], test_file.stem[len("test_") :]))
    return _module_path(dotted)


def mirrored_path(dotted: str) -> PurePosixPath:
    """Where the tests of module (or subpackage) ``dotted`` go."""
    parts = dotted.split(".")[1:]
    return PurePosixPath("tests", *parts[:-1], f"test_{parts[-1]}.py")


def _defined_in(package: str, name: str) -> str:
    """The submodule that ``package/__init__.py`` takes ``name`` from, else ``package`` itself."""
    init = _module_path(package)
    if init is None or init.suffix == ".py":
        return package
    for node in ast.parse((init / "__init__.py").read_text()).body:
        if isinstance(node, ast.ImportFrom) and node.module:
            source = f"{package}.{node.module}" if node.level == 1 else node.module
            if any((alias.asname or alias.name) == name for alias in node.names):
                return source if _module_path(source) else package
    return package


def most_imported(source: str):
    """The package module a test file imports the most names from (the ``DOORS`` last), or None."""
    counts = Counter()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("jacquard_cl_gen."):
                    counts[alias.name] += 1
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module.split(".")[0] != "jacquard_cl_gen":
                continue
            for alias in node.names:
                submodule = f"{node.module}.{alias.name}"
                found = submodule if _module_path(submodule) else None
                counts[found or _defined_in(node.module, alias.name)] += 1
    counts.pop("jacquard_cl_gen", None)
    found = [name for name in counts if _module_path(name)]
    if not found:
        return None
    return min(found, key=lambda name: (name in DOORS, -counts[name], name))


def where_it_goes(relative: PurePosixPath) -> str:
    """The one line for a test file at the wrong place: the path it should have."""
    suites = ", ".join(f"tests/{name}/ ({what})" for name, what in SUITES.items())
    module = most_imported((TESTS / relative).read_text())
    if module is None:
        hint = "name it after the module it tests, tests/<subpackage>/test_<module>.py"
    else:
        target = mirrored_path(module)
        taken = " (that file exists: add the tests to it, or pick the module)"
        hint = f"expected path {target}, after the module it imports most ({module})"
        hint += taken if (ROOT / target).exists() else ""
    return f"tests/{relative}: not a mirror of a package module; {hint}; or, if it cuts across packages, move it into one of {suites}"


def misplaced() -> list:
    """One line per file or folder of tests/ at a place the layout has none for."""
    lines = []
    for path in sorted(TESTS.rglob("*")):
        relative = PurePosixPath(path.relative_to(TESTS).as_posix())
        if "__pycache__" in relative.parts or relative.parts[0] == SUPPORT:
            if relative.name.startswith("test_"):
                lines.append(f"tests/{relative}: tests/support/ holds helpers, not tests")
            continue
        top = relative.parts[0]
        if path.is_dir():
            if top in SUITES and len(relative.parts) > 1:
                lines.append(f"tests/{relative}/: a suite folder is flat; move its files up")
            elif (
                top not in SUITES
                and _module_path(".".join(("jacquard_cl_gen", *relative.parts))) is None
            ):
                lines.append(f"tests/{relative}/: jacquard_cl_gen/{relative}/ is no subpackage")
            elif not (path / "__init__.py").is_file():
                lines.append(
                    f"tests/{relative}/: no __init__.py (same-named test files would collide)"
                )
        elif path.suffix == ".py" and relative.name not in ("__init__.py", "conftest.py"):
            if not relative.name.startswith("test_"):
                lines.append(f"tests/{relative}: helper modules go in tests/support/")
            elif not (top in SUITES and len(relative.parts) == 2) and mirror(relative) is None:
                lines.append(where_it_goes(relative))
    return lines


def test_every_test_file_mirrors_a_module_or_sits_in_a_suite():
    lines = misplaced()
    assert not lines, "\n".join(lines)


def test_the_suites_are_not_names_of_the_package():
    # else tests/<suite>/ could be read as the mirror of a subpackage
    clashes = [name for name in (*SUITES, SUPPORT) if _module_path(f"jacquard_cl_gen.{name}")]
    assert not clashes


def test_a_file_at_the_wrong_place_is_told_its_path(tmp_path, monkeypatch):
    # the check itself, on a tree of its own: a themed flat file, a mirror of no module, a helper
    tests = tmp_path / "tests"
    (tests / "score").mkdir(parents=True)
    (tests / "e2e").mkdir()
    for folder in (tests, tests / "score", tests / "e2e"):
        (folder / "__init__.py").write_text("")
    themed = "from jacquard_cl_gen.errors import ScoreError\nfrom jacquard_cl_gen.score.cl_metrics import (\n    backward_transfer, forward_transfer)\n"
    (tests / "test_class_heads.py").write_text(themed)
    (tests / "score" / "test_nothing_here.py").write_text("")
    (tests / "score" / "test_recorder.py").write_text("")
    (tests / "e2e" / "test_any_theme.py").write_text("")
    (tests / "helpers.py").write_text("")
    monkeypatch.setattr(sys.modules[__name__], "TESTS", tests)
    lines = misplaced()
    assert len(lines) == 3, lines
    assert lines[0].startswith("tests/helpers.py: helper modules go in tests/support/")
    assert "tests/score/test_nothing_here.py: not a mirror" in lines[1]
    assert lines[2].startswith("tests/test_class_heads.py: not a mirror")
    assert "expected path tests/score/test_cl_metrics.py" in lines[2]
    assert "(jacquard_cl_gen.score.cl_metrics)" in lines[2] and "tests/e2e/" in lines[2]


COLLECT = """
import json, sys
import pytest

class Markers:
    def pytest_collection_finish(self, session):
        self.found = [
            [item.path.relative_to(sys.argv[1]).parts[0], sorted(m.name for m in item.iter_markers())]
            for item in session.items
        ]

markers = Markers()
code = pytest.main(["-q", "--collect-only", "-m", "", "-p", "no:cacheprovider", sys.argv[1]], plugins=[markers])
print(json.dumps(markers.found))
"""


def test_each_suite_folder_marks_all_its_tests_and_only_them():
    done = subprocess.run(
        [sys.executable, "-c", COLLECT, str(TESTS)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    found = json.loads(done.stdout.strip().splitlines()[-1])
    assert {top for top, _ in found} >= set(SUITES)
    for top, markers in found:
        for suite in SUITES:
            if top == suite:
                assert suite in markers, (top, markers)
            elif suite != "e2e":  # a slow test elsewhere may be marked e2e one by one
                assert suite not in markers, (top, markers)
