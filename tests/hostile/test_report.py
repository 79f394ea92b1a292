"""Result files are shared, so ``jcl-gen report`` reads them as hostile input: a field of the wrong
type or size is one line naming the file and the field, no traceback and no report written; texts
are drawn as plain text (issue 32, classes 3 and 5)."""

import doctest
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from click.testing import CliRunner

from jacquard_cl_gen.cli import main
from jacquard_cl_gen.score import result_fields

DATA = Path(__file__).parents[1] / "support" / "data" / "report"
TEN_MB = 10_000_000


def _result(**top) -> dict:
    """A version 2 result of a method of one's own (so that label and memory are read)."""
    result = json.loads((DATA / "finetune-order0.json").read_text())
    result["format_version"] = 2
    for part in ("matrices", "validation"):
        result[part]["class_accuracy"] = result[part].pop("class")
        result[part]["ten_grasp_any"] = None
    result.update(
        method="mine",
        label="Mine",
        memory=True,
        profile="cpu",
        tool_version="9.9.9",
        size=32,
        epochs_per_task=1,
        config={"seed": 0, "epochs": 1},
        build={
            "build": "jacquard-cl-tiny",
            "build_version": "2.0.0",
            "recipe_sha256": "ab" * 32,
            "image_size": 64,
            "width_scale": 32.0,
            "classes": ["a", "b"],
        },
    )
    result.update(top)
    return result


def _set(result: dict, dotted: str, value) -> dict:
    *parents, last = dotted.split(".")
    part = result
    for key in parents:
        part = part[key]
    part[last] = value
    return result


def _report(tmp_path: Path, result: dict):
    (tmp_path / "in").mkdir(exist_ok=True)
    path = tmp_path / "in" / "r.json"
    path.write_text(json.dumps(result))
    return path, CliRunner().invoke(main, ["report", str(path), "-o", str(tmp_path / "rep")])


@pytest.mark.parametrize(
    "field, value, said",
    [
        ("label", 5, "got 5"),
        ("label", "a\n| b |", "got a string with a line break or control character"),
        ("label", "x" * TEN_MB, f"got a string of {TEN_MB} characters"),
        ("method", "m" * TEN_MB, f"got a string of {TEN_MB} characters"),
        ("profile", "p" * TEN_MB, f"got a string of {TEN_MB} characters"),
        ("memory", [True], "must be true or false, got a list"),
        ("memory", "yes", "must be true or false, got a string"),
        ("quick", [1], "must be true or false, got a list"),
        ("tasks", 5, "got"),
        ("size", "32", "got a string"),
        ("epochs_per_task", -5, ">= 0), got -5"),
        ("build.image_size", 0, "got 0"),
        ("build.image_size", 1e20, "got a number"),
        ("config", [1], "got a list"),
        ("config.seed", [0], "must be a whole number, got a list"),
        ("config.seed", 1.5, "must be a whole number, got 1.5"),
        ("build", "x", "got a string"),
        ("build.classes", [1, 2, 3], "build.classes[0] must be one line"),
        ("build.classes", "ab", "got a string"),
        ("build.image_size", [64], "got a list"),
        ("build.width_scale", True, "got true"),
        ("build.recipe_sha256", "z" * 64, "must be 64 hex digits"),
        ("build.build", {"a": 1}, "got an object"),
    ],
)
def test_a_field_of_the_wrong_type_or_size_is_one_line(tmp_path, field, value, said):
    path, result = _report(tmp_path, _set(_result(), field, value))
    assert result.exit_code == 2, result.output
    assert len(result.output.splitlines()) == 1, result.output
    assert result.output.startswith(f"jcl-gen: error: {path}: {field}")
    assert said in result.output and len(result.output) < 400
    assert not (tmp_path / "rep").exists()


def test_texts_are_drawn_and_written_as_plain_text(tmp_path):
    """Matplotlib math in a label, a build name or the profile is text; a ``|`` stays in its cell."""
    pytest.importorskip("matplotlib")
    result = _set(_result(label=r"$\frac{1}{$ | mine", profile="$x^$"), "build.build", "b|$")
    _, done = _report(tmp_path, result)
    assert done.exit_code == 0, done.output
    assert (tmp_path / "rep" / "figure6.png").read_bytes()[:4] == b"\x89PNG"
    row = next(
        ln for ln in (tmp_path / "rep" / "table1.md").read_text().splitlines() if "frac" in ln
    )
    assert row.startswith(r"| $\frac{1}{$ \| mine | 1 (1 × 1) |")
    assert row.endswith(r"| b\|$ 2.0.0 abababababab | no |")


def test_the_longest_text_still_reports(tmp_path):
    label = "L" * result_fields.MAX_TEXT
    _, done = _report(tmp_path, _result(label=label))
    assert done.exit_code == 0, done.output
    assert f"| {label} |" in (tmp_path / "rep" / "table1.md").read_text()
    _, done = _report(tmp_path, _result(label=label + "L"))
    assert done.exit_code == 2 and "got a string of 201 characters" in done.output


def test_field_examples():
    outcome = doctest.testmod(result_fields)
    assert outcome.attempted == 4 and outcome.failed == 0  # check_result_fields, check_scenario


def test_a_report_stopped_by_sigterm_leaves_no_temporary(tmp_path):
    """SIGTERM while Figure 6 is being written (sent from inside savefig): the report unwinds as
    Ctrl-C does, exits 128 + 15 and leaves no ``.figure6.png.tmp-<pid>``."""
    pytest.importorskip("matplotlib")
    code = (
        "import os, signal\n"
        "import matplotlib.figure\n"
        "def savefig(self, *args, **kwargs):\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "matplotlib.figure.Figure.savefig = savefig\n"
        "from jacquard_cl_gen.cli import main\n"
        f"main(['-q', 'report', {str(DATA)!r}, '-o', {str(tmp_path / 'rep')!r}])\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 128 + signal.SIGTERM, done.stderr
    assert "Traceback" not in done.stderr and "interrupted" in done.stderr
    assert sorted(p.name for p in (tmp_path / "rep").iterdir()) == [
        "figure6.csv",
        "table1.csv",
        "table1.md",
    ]


def test_an_unprivileged_user_gets_the_same_lines(request):
    """As ``nobody`` (setpriv, from root): the same one-line refusals, and a math label drawn."""
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        pytest.skip("needs root and setpriv to run a command as an unprivileged user")
    prefix = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", "--"]
    root = Path(tempfile.mkdtemp(prefix="jcl-report-"))  # not below pytest's root-only folder
    request.addfinalizer(lambda: shutil.rmtree(root, ignore_errors=True))
    root.chmod(0o777)
    env = {**os.environ, "MPLCONFIGDIR": str(root), "HOME": str(root)}
    probe = subprocess.run([*prefix, sys.executable, "-c", "import jacquard_cl_gen"], env=env)
    if probe.returncode != 0:
        pytest.skip("the package is not readable by an unprivileged user here")
    cases = {
        "memory": (_result(memory=[True]), "memory must be true or false, got a list"),
        "label": (_result(label="x" * TEN_MB), f"got a string of {TEN_MB} characters"),
        "math": (_result(label=r"$\frac{1}{$"), None),
    }
    for name, (result, said) in cases.items():
        (root / name).mkdir()
        (root / name / "r.json").write_text(json.dumps(result))
        (root / name).chmod(0o755)
        (root / name / "r.json").chmod(0o644)
        cmd = [sys.executable, "-c", "from jacquard_cl_gen.cli import main; main()"]
        done = subprocess.run(
            [*prefix, *cmd, "-q", "report", str(root / name), "-o", str(root / f"{name}-rep")],
            capture_output=True,
            text=True,
            env=env,
        )
        if said is None:
            assert done.returncode == 0, done.stderr
            assert (root / f"{name}-rep" / "figure6.png").stat().st_uid == 65534
        else:
            assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
            assert done.stderr.startswith(f"jcl-gen: error: {root / name / 'r.json'}: {name}")
            assert said in done.stderr and not (root / f"{name}-rep").exists()
