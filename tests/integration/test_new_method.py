"""A new method is two files (issue 33): a toy L2 method with one hyperparameter, written into a
copy of the package as a user would add it (its plugin in ``train/methods/`` and its entry in
``train/catalogue.py``, nothing else), runs through ``train``, ``sweep --dry-run``, ``report`` and
``--help``, and leaves every other method's config (a run's identity) as it was."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import jacquard_cl_gen

pytest.importorskip("torch")

PLUGIN = '''"""L2: a pull of strength ``l2_strength`` towards the weights the previous task ended with."""

import torch

from .base import Method, quadratic_penalty, snapshot


class L2(Method):
    name = "l2"

    def __init__(self, config, l2_strength):
        super().__init__(config)
        self.strength = l2_strength
        self.anchor = {}

    def batch_loss(self, ctx, batch, outputs, loss):
        if not self.anchor:
            return loss
        ones = {n: torch.ones_like(a) for n, a in self.anchor.items()}
        penalty = quadratic_penalty(ctx.model, ones, self.anchor)
        ctx.extra["l2_penalty"] = float(penalty.detach())
        return loss + self.strength * penalty

    def after_task(self, ctx):
        super().after_task(ctx)
        self.anchor = snapshot(ctx.model)

    def state_dict(self):
        return {**super().state_dict(), "anchor": self.anchor}

    def load_state_dict(self, state):
        super().load_state_dict(state)
        self.anchor = dict(state["anchor"])
'''

ENTRY = """    MethodEntry(
        "l2",
        "L2 pull",
        False,
        "l2:L2",
        "an L2 pull towards the previous task's weights",
        (Hyperparameter("l2_strength", 1.0, "L2 pull strength.", grid=(0.1, 10.0)),),
    ),
"""

# every method's config, as a run's identity records it
CONFIGS = (
    "import json; from jacquard_cl_gen.train.config import METHODS, TrainConfig; "
    "print(json.dumps({m: TrainConfig(method=m).to_dict() for m in METHODS}))"
)


# the plugin a run of l2 with l2_strength 0.5 builds
PLUGIN_OF = (
    "from jacquard_cl_gen.train.config import TrainConfig; "
    "from jacquard_cl_gen.train.methods import make_method; "
    "m = make_method(TrainConfig(method='l2', hyperparameters={'l2_strength': 0.5})); "
    "print(type(m).__name__, m.strength)"
)


@pytest.fixture(scope="module")
def with_l2(tmp_path_factory):
    """A copy of the package with the toy method's two files; returns the folder to put first
    on PYTHONPATH."""
    root = tmp_path_factory.mktemp("with-l2")
    package = root / "jacquard_cl_gen"
    shutil.copytree(
        Path(jacquard_cl_gen.__file__).parent,
        package,
        ignore=shutil.ignore_patterns("__pycache__"),
    )
    (package / "train" / "methods" / "l2.py").write_text(PLUGIN)
    catalogue = package / "train" / "catalogue.py"
    text = catalogue.read_text()
    end = "\n)\n\n_BY_NAME"  # the end of the CATALOGUE tuple
    assert text.count(end) == 1
    catalogue.write_text(text.replace(end, "\n" + ENTRY + ")\n\n_BY_NAME"))
    return root


def run(root, *args, code=None):
    env = {**os.environ, "PYTHONPATH": str(root), "OMP_NUM_THREADS": "1"}
    program = code or "from jacquard_cl_gen.cli import main; main()"
    return subprocess.run(
        [sys.executable, "-c", program, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
        cwd=root,
    )


def test_the_copy_is_the_package_with_two_files_more(with_l2):
    done = run(with_l2, code="import jacquard_cl_gen; print(jacquard_cl_gen.__file__)")
    assert Path(done.stdout.strip()).parent == with_l2 / "jacquard_cl_gen", done.stderr
    original = Path(jacquard_cl_gen.__file__).parent
    changed = [
        str(p.relative_to(with_l2 / "jacquard_cl_gen"))
        for p in sorted((with_l2 / "jacquard_cl_gen").rglob("*.py"))
        if not (original / p.relative_to(with_l2 / "jacquard_cl_gen")).exists()
        or (original / p.relative_to(with_l2 / "jacquard_cl_gen")).read_bytes() != p.read_bytes()
    ]
    assert changed == ["train/catalogue.py", "train/methods/l2.py"]


def test_help_lists_the_method_and_its_option(with_l2):
    train = run(with_l2, "train", "--help")
    assert train.returncode == 0, train.stderr
    text = " ".join(train.stdout.split())
    assert "l2: an L2 pull towards the previous task's weights" in text
    assert "--l2-strength FLOAT L2 pull strength. [1]" in text
    sweep = run(with_l2, "sweep", "--help")
    assert "--grid-l2" in sweep.stdout and "1e-1,1e1" in " ".join(sweep.stdout.split())


def test_no_other_methods_config_changes(with_l2):
    done = run(with_l2, code=CONFIGS)
    assert done.returncode == 0, done.stderr
    with_method = json.loads(done.stdout)
    here = json.loads(subprocess.run([sys.executable, "-c", CONFIGS], capture_output=True).stdout)
    assert with_method.pop("l2")["l2_strength"] == 1.0
    assert with_method == here


def test_train_sweep_and_report(with_l2, build_dir, tmp_path):
    out = tmp_path / "results"
    done = run(with_l2, "-q", "train", build_dir, "--method", "l2", "--quick", "--tasks", "2",
               "--threads", "1", "--l2-strength", "0.5", "--weights", "none", "-o", out)  # fmt: skip
    assert done.returncode == 0, done.stderr
    result = json.loads((out / "l2-order0.json").read_text())
    assert result["config"]["l2_strength"] == 0.5 and result["joint"] is False
    assert not {"ewc_lambda", "si_c", "buffer_per_task", "temperature"} & set(result["config"])
    assert len(result["matrices"]["one_grasp"]) == 2
    plugin = run(with_l2, code=PLUGIN_OF)
    assert plugin.stdout.split() == ["L2", "0.5"], plugin.stderr

    wrong = run(with_l2, "-q", "train", build_dir, "--method", "finetune", "--l2-strength", "1",
                "--quick", "-o", tmp_path / "wrong")  # fmt: skip
    assert wrong.returncode == 2
    assert "option l2_strength (--l2-strength) is a hyperparameter of l2, not of method " \
        "finetune" in wrong.stderr  # fmt: skip

    plan = run(with_l2, "sweep", build_dir, "-o", tmp_path / "plan", "--methods", "l2,finetune",
               "--orders", "0", "--quick", "--tasks", "1", "--dry-run")  # fmt: skip
    assert plan.returncode == 0, plan.stderr
    lines = plan.stdout.splitlines()
    assert [line.split()[0] for line in lines] == ["l2-order0", "finetune-order0"]
    assert "grid 0.1,10" in lines[0] and "grid" not in lines[1]

    report = run(with_l2, "-q", "report", out, "-o", tmp_path / "report")
    assert report.returncode == 0, report.stderr
    table = (tmp_path / "report" / "table1.md").read_text()
    without, _, _ = table.partition("Methods with memory")
    assert "L2 pull" in without
