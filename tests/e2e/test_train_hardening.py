"""`jcl-gen train` / `report` on bad input, through the CLI in limited subprocesses: one line,
exit 2, nothing half-written (issue 12), and the small things of issue 13."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.limited_cli import assert_one_line, corrupt_first_chunk, run_jcl

pytest.importorskip("torch")

DATA = Path(__file__).parents[1] / "support" / "data" / "report"
MEMORY = 6 << 30  # address space per subprocess: torch needs ~2 GB virtual; a runaway fails fast
TIMEOUT = 240  # seconds
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def jcl(*args, file_size=None):
    return run_jcl(args, memory=MEMORY, timeout=TIMEOUT, file_size=file_size, env=ENV)


QUICK = ("--method", "finetune", "--quick", "--tasks", "1", "--threads", "1")


@pytest.mark.parametrize(
    "option, needle",
    [
        (("--lr", "nan"), "option lr must be > 0, got nan"),
        (("--lr", "-1"), "option lr must be > 0, got -1"),
        (("--lr", "inf"), "option lr must be a finite number"),
        (("--workers", "-1"), "--workers must be >= 0, got -1"),
        (("--size", "100000"), "option size must be <= 1024"),
        (("--threads", "0"), "--threads must be >= 1"),
        (("--method", "ewc", "--ewc-lambda", "-5"), "option ewc_lambda must be >= 0"),
        (("--ewc-lambda", "1"), "option ewc_lambda (--ewc-lambda) is a hyperparameter of ewc, not"),
    ],
)
def test_bad_numbers_are_one_line(build_dir, tmp_path, option, needle):
    out = tmp_path / "r"
    assert_one_line(jcl("train", build_dir, *QUICK, *option, "-o", out), needle)
    assert not out.exists() or not list(out.iterdir())


def test_full_disk_during_train_leaves_nothing(build_dir, tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    # 1 MB: the 7.6 MB checkpoint written after the first task does not fit
    assert_one_line(
        jcl("train", build_dir, *QUICK, "-o", out, file_size=1 << 20),
        ".finetune-order0.ckpt",
        "cannot write the checkpoint",
        "File too large",
    )
    assert list(out.iterdir()) == []


def test_full_disk_during_report_leaves_nothing(tmp_path):
    out = tmp_path / "rep"
    assert_one_line(jcl("report", DATA, "-o", out, file_size=0), "cannot write the report")
    assert not out.exists() or list(out.iterdir()) == []


@pytest.mark.parametrize("workers", ["0", "2"])
def test_corrupt_chunk_read_by_train_is_one_line(build_dir, tmp_path, workers):
    build = tmp_path / "build"
    shutil.copytree(build_dir, build)
    h5 = next(build.glob("*.h5"))
    corrupt_first_chunk(h5, "tasks/T0/train/rgb")
    out = tmp_path / "r"
    assert_one_line(
        jcl("train", build, *QUICK, "--workers", workers, "-o", out),
        "cannot read /tasks/T0/train/rgb",
        "damaged",
    )
    assert not list(out.glob("*.json")) if out.exists() else True


def _write(path, data):
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    "break_it, needle",
    [
        (
            lambda d: d["matrices"].update({"class": [r + [1.0] for r in d["matrices"]["class"]]}),
            "matrices.class_accuracy is 2x3 but matrices.one_grasp is 2x2",
        ),
        (
            lambda d: d["matrices"].update({m: v[:1] for m, v in d["matrices"].items()}),
            "method finetune must have 2 matrix row(s) for 2 tasks, has 1",
        ),
        (lambda d: d["validation"]["one_grasp"].pop(), "validation.one_grasp must list 2 value(s)"),
        (lambda d: d.update(tasks=["T0"]), "1 task ids but 2 matrix columns"),
    ],
)
def test_report_refuses_matrices_that_disagree(tmp_path, break_it, needle):
    data = json.loads((DATA / "finetune-order0.json").read_text())
    break_it(data)
    bad = _write(tmp_path / "finetune-order0.json", data)
    proc = jcl("report", bad, DATA / "replay-order0.json", "-o", tmp_path / "rep")
    assert_one_line(proc, "finetune-order0.json", needle)
    assert not (tmp_path / "rep").exists()


def test_report_refuses_runs_over_different_task_counts(tmp_path):
    data = json.loads((DATA / "finetune-order0.json").read_text())
    data["matrices"] = {
        m: [r + [0.5] for r in v] + [[0.5, 0.5, 0.5]] for m, v in data["matrices"].items()
    }
    data["validation"] = {m: v + [0.5] for m, v in data["validation"].items()}
    data["tasks"] = ["T0", "T1", "T2"]
    wide = _write(tmp_path / "finetune-order0.json", data)
    assert_one_line(
        jcl("report", wide, DATA / "replay-order0.json", "-o", tmp_path / "rep"),
        "3 tasks",
        "has 2",
        "same tasks",
    )


def test_quick_says_smoke_test_and_prints_a_clean_path(build_dir, tmp_path):
    out = str(tmp_path / "results") + "/"
    proc = run_jcl(
        ["train", build_dir, *QUICK, "-o", out],
        memory=MEMORY,
        timeout=TIMEOUT,
        env=ENV,
        quiet=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == str(Path(out) / "finetune-order0.json")
    assert "//" not in proc.stdout
    assert "smoke test" in proc.stderr and "not benchmark results" in proc.stderr
    # and Figure 6 of a quick result says so (legend and title), as Table 1 does
    from jacquard_cl_gen.score.report import make_report, validation_curves
    from jacquard_cl_gen.train.catalogue import CATALOGUE
    from jacquard_cl_gen.score.results import collect_results

    curves = validation_curves(collect_results([tmp_path / "results"]), methods=CATALOGUE)
    assert [(c["method"], c["quick"]) for c in curves] == [("finetune", True)]
    report = make_report([tmp_path / "results"], tmp_path / "rep", methods=CATALOGUE)
    assert "smoke tests" in (tmp_path / "rep" / "table1.md").read_text()
    assert report["note"] is None  # the PNG was drawn


def test_missing_torch_names_the_readme_command(build_dir, tmp_path):
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "from jacquard_cl_gen.cli import main\n"
        f"main(['train', {str(build_dir)!r}, '--method', 'finetune', '-o', {str(tmp_path)!r}])\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert_one_line(proc, "needs PyTorch", "pip install torch==2.13.0")
    assert "[train]" not in proc.stderr


EVIL = """
import hashlib, io, os, sys, torch
class Evil:
    def __reduce__(self):
        return (os.system, ("touch " + sys.argv[2],))
buffer = io.BytesIO()
torch.save({"identity": Evil(), "done": 0}, buffer)
payload = buffer.getvalue()
open(sys.argv[1], "wb").write(b"jacquard-cl-torch checkpoint 1\\n"
                              + hashlib.sha256(payload).hexdigest().encode() + b"\\n" + payload)
"""


def test_a_checkpoint_that_would_run_code_is_refused(build_dir, tmp_path):
    """Issue 25, class 1: resuming reads with weights_only=True; a pickled os.system call (with a
    valid header and sha256, which anyone can compute) is refused before anything is called."""
    out = tmp_path / "RES"
    out.mkdir()
    marker = tmp_path / "PWNED"
    ckpt = out / ".finetune-order0.ckpt"
    subprocess.run([sys.executable, "-c", EVIL, str(ckpt), str(marker)], check=True)
    line = assert_one_line(
        jcl("train", build_dir, *QUICK, "-o", out),
        str(ckpt),
        "refused",
        "posix.system",
        "could run code",
    )
    assert "Traceback" not in line
    assert not marker.exists()
    assert sorted(p.name for p in out.iterdir()) == [ckpt.name]  # nothing trained over it


def _resave(ckpt, change):
    """Rewrite a checkpoint's content through ``change(content)`` with a valid hash."""
    import hashlib
    import io
    import torch

    blob = ckpt.read_bytes()
    payload = blob.split(b"\n", 2)[2]
    content = torch.load(io.BytesIO(payload), weights_only=True)
    change(content)
    buffer = io.BytesIO()
    torch.save(content, buffer)
    payload = buffer.getvalue()
    ckpt.write_bytes(
        b"jacquard-cl-torch checkpoint 1\n"
        + hashlib.sha256(payload).hexdigest().encode()
        + b"\n"
        + payload
    )


@pytest.mark.parametrize(
    "change, needle",
    [
        (lambda c: c.update(done="0"), "entry 'done' missing or of another type"),
        (lambda c: c.pop("partial"), "entry 'partial' missing"),
        (
            lambda c: c["model"].update({"conv1.0.weight": c["model"]["conv1.0.weight"][:1]}),
            "conv1.0.weight: expected (32, 4, 9, 9), found (1, 4, 9, 9)",
        ),
        (lambda c: c["task"].update(rng="x"), "entry task.'rng' missing or of another type"),
    ],
)
def test_a_checkpoint_of_another_layout_is_one_line(build_dir, tmp_path, change, needle):
    from jacquard_cl_gen.train.config import TrainConfig, quick_config
    from jacquard_cl_gen.train.loop import train_run

    class Stop(Exception):
        pass

    def stop(position, epoch):
        raise Stop

    out = tmp_path / "r"
    config = quick_config(TrainConfig(method="finetune", tasks=1))
    with pytest.raises(Stop):
        train_run(build_dir, config, out, device="cpu", on_epoch_end=stop)
    ckpt = out / ".finetune-order0.ckpt"
    _resave(ckpt, change)
    assert_one_line(jcl("train", build_dir, *QUICK, "-o", out), str(ckpt), needle)


@pytest.mark.parametrize("split", ["train", "val", "test"])
def test_a_build_with_an_empty_split_is_one_line(build_dir, tmp_path, split):
    """Issue 32, class 5: a layout-valid build whose split holds no sample (val: 0 in a recipe,
    or an edited file) was a ValueError or TypeError traceback at the first empty batch."""
    import h5py

    from tests.support.damage import empty_split

    build = tmp_path / "build"
    shutil.copytree(build_dir, build)
    with h5py.File(next(build.glob("*.h5")), "a") as h5:
        empty_split(h5, split)
    out = tmp_path / "r"
    assert_one_line(
        jcl("train", build, *QUICK, "--weights", "none", "-o", out),
        f"/tasks/T0/{split} holds no samples; training fits on train",
    )
    assert not out.exists() or not list(out.glob("*.json"))
