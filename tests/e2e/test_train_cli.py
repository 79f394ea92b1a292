"""``jcl-gen train`` through click's test runner on the real tiny build."""

import json
import subprocess
import sys

import pytest
from click.testing import CliRunner

from jacquard_cl_gen.cli import main

torch = pytest.importorskip("torch")

pytestmark = pytest.mark.usefixtures("torch_one_thread")


@pytest.fixture(scope="module")
def build_dir(tiny_build):
    return str(tiny_build.h5_path.parent)


def invoke(*args):
    return CliRunner().invoke(main, ["-q", "train", *args])


def test_quick_two_tasks_writes_the_result(build_dir, tmp_path):
    out = tmp_path / "results"
    result = invoke(
        build_dir,
        "--method",
        "lwf-mem",
        "--quick",
        "--tasks",
        "2",
        "--device",
        "cpu",
        "-o",
        str(out),
    )
    assert result.exit_code == 0, result.output
    data = json.loads((out / "lwf-mem-order0.json").read_text())
    assert data["quick"] is True and data["config"]["quick"] is True
    assert data["config"]["size"] == 32 and data["config"]["epochs"] == 1
    assert data["size"] == 32 and len(data["tasks"]) == 2
    for metric in ("one_grasp", "ten_grasp", "ten_grasp_any", "class_accuracy"):
        assert len(data["matrices"][metric]) == 2 and len(data["matrices"][metric][1]) == 2
    assert data["decode"]["width_scale"] == pytest.approx(16.0)  # S / 2 at 32 px
    assert len(data["build"]["recipe_sha256"]) == 64
    assert "lwf-mem-order0.json" in result.output


def test_explicit_options_override_quick(build_dir, tmp_path):
    out = tmp_path / "r"
    one = invoke(
        build_dir,
        "--method",
        "finetune",
        "--quick",
        "--epochs",
        "2",
        "--tasks",
        "1",
        "--order",
        "1",
        "-o",
        str(out),
    )
    assert one.exit_code == 0, one.output
    data = json.loads((out / "finetune-order1.json").read_text())
    assert data["config"]["epochs"] == 2 and len(data["epochs"][0]) == 2
    assert len(data["matrices"]["one_grasp"]) == 1


def test_grid_picks_a_value_by_validation(build_dir, tmp_path):
    out = tmp_path / "g"
    result = invoke(
        build_dir,
        "--method",
        "si",
        "--quick",
        "--tasks",
        "2",
        "--grid",
        "0.1,10",
        "--grid-epochs",
        "1",
        "-o",
        str(out),
    )
    assert result.exit_code == 0, result.output
    data = json.loads((out / "si-order0.json").read_text())
    grid = data["grid"]
    assert grid["parameter"] == "si_c" and grid["values"] == [0.1, 10.0]
    assert len(grid["scores"]) == 2 and grid["chosen"] in (0.1, 10.0)
    assert data["config"]["si_c"] == grid["chosen"]
    assert grid["chosen"] == grid["values"][grid["scores"].index(max(grid["scores"]))]
    assert len(list((out / "grid").glob("*.json"))) == 2


@pytest.mark.parametrize(
    "args, message",
    [
        (["--method", "nope"], "unknown method 'nope'"),
        (["--method", "finetune", "--order", "7"], "--order 7"),
        (["--method", "finetune", "--size", "30"], "size must be a multiple of 4"),
        (["--method", "lwf", "--grid", "1,2"], "--grid applies to ewc and si"),
        (["--method", "finetune", "--device", "tpu"], "--device tpu"),
    ],
)
def test_bad_options_are_one_line_errors(build_dir, tmp_path, args, message):
    result = invoke(build_dir, *args, "--quick", "--tasks", "1", "-o", str(tmp_path))
    assert result.exit_code == 2
    assert message in result.output
    assert len(result.output.strip().splitlines()) == 1


def test_train_without_torch_is_a_one_line_error(build_dir, tmp_path):
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "from jacquard_cl_gen.cli import main\n"
        f"main(['train', {build_dir!r}, '--method', 'finetune', '-o', {str(tmp_path)!r}])\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 2
    assert "needs PyTorch" in done.stderr and len(done.stderr.strip().splitlines()) == 1
