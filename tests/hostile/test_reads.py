"""Reads that are bounded and of regular files only (issue 32, class 3), through the real CLI.

A FIFO given as WEIGHTS hung ``predict``; a ``/dev/zero``-like node or a 5 GB sparse file gave a
MemoryError traceback (``checkpoint.read_hashed`` read the whole file); a manifest of half the
size limit did not fit in 4 GB; ``score`` against millions of ground-truth rows per sample died
in an allocation. Each is now one line, exit 2, well within the time limit. The device nodes are
private ones made with ``os.mknod`` (major 1, minor 5 is what ``/dev/zero`` is).
"""

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.limited_cli import assert_one_line, run_jcl
from tests.support.unprivileged import as_nobody, give, run_as_nobody, shared_folder

pytest.importorskip("torch")

ZERO = (1, 5)


def _fifo(path):
    os.mkfifo(path)


def _zero(path):
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(*ZERO))
    except PermissionError:
        pytest.skip("cannot create device nodes here (not root, or a user namespace)")


def _sparse(path):
    with open(path, "wb") as handle:
        handle.truncate(5 << 30)  # 5 GB of nothing: no disk used


def _deep(path):
    path.write_text("[" * 100_000 + "]" * 100_000)


def _link_to_zero(path):
    _zero(path.with_name("zero-node"))
    path.symlink_to(path.with_name("zero-node"))


HOSTILE = {
    "fifo": (_fifo, "is a FIFO (named pipe), not a regular file"),
    "zero device": (_zero, "is a character device, not a regular file"),
    "link to a zero device": (_link_to_zero, "is a character device, not a regular file"),
    "5 GB sparse file": (_sparse, "over the 1024.0 MiB limit"),
    "deep JSON": (_deep, "no jacquard-cl-torch header"),
}


@pytest.mark.parametrize("kind", list(HOSTILE))
def test_predict_reads_weights_only_from_a_bounded_regular_file(build_dir, tmp_path, kind):
    make, words = HOSTILE[kind]
    weights = tmp_path / "run.weights.pt"
    make(weights)
    proc = run_jcl(
        ("predict", build_dir, weights, "-o", tmp_path / "p.h5", "--threads", "1"),
        memory=4 << 30,
        timeout=120,
    )
    assert_one_line(proc, weights, words)
    assert not (tmp_path / "p.h5").exists()


@pytest.mark.parametrize("kind", list(HOSTILE))
def test_read_hashed_refuses_in_one_error(tmp_path, kind):
    make, words = HOSTILE[kind]
    path = tmp_path / ".finetune-order0.ckpt"
    make(path)
    code = (
        "import sys\n"
        "from jacquard_cl_gen.train.checkpoint import read_hashed\n"
        "from jacquard_cl_gen.train.config import TrainError\n"
        "try:\n"
        "    read_hashed(sys.argv[1], 'checkpoint')\n"
        "except TrainError as exc:\n"
        "    print(exc)\n"
        "    sys.exit(2)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert words in proc.stdout and proc.stdout.count("\n") == 1, proc.stdout


def test_an_unprivileged_predict_refuses_a_fifo_as_weights(build_dir, request):
    as_nobody("jacquard_cl_gen, torch")
    root = shared_folder(request)
    shutil.copytree(build_dir, root / "build")
    os.mkfifo(root / "run.weights.pt")
    give(root)
    proc = run_as_nobody(
        "predict", root / "build", root / "run.weights.pt", "-o", root / "p.h5", timeout=120
    )
    assert_one_line(proc, "is a FIFO (named pipe), not a regular file")


# -- verify: a manifest that does not fit in memory ------------------------------------------------
def test_verify_of_a_manifest_too_large_for_memory_is_one_line(build_dir, tmp_path):
    out = tmp_path / "build"
    shutil.copytree(build_dir, out)
    data = json.loads((out / "manifest.json").read_text())
    # 40 MB of empty lists ("[], " each): 56 bytes of Python object per 4 bytes of JSON
    data["excluded"] = [[]] * 10_000_000
    (out / "manifest.json").write_text(json.dumps(data))
    del data
    proc = run_jcl(("verify", out), memory=1 << 30, timeout=300)
    assert_one_line(proc, out / "manifest.json", "does not fit in memory")


# -- score: ground truth far larger than a real build's --------------------------------------------
@pytest.fixture(scope="module")
def predictions(build_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("weights")
    from jacquard_cl_gen.score import write_predictions
    from jacquard_cl_gen import data

    preds = {}
    for task in data.tasks(build_dir):
        with data.load(build_dir, task, "test") as split:
            truth = split.all_grasps()
            preds[task] = {
                "sample_id": list(split.sample_ids),
                "class_logits": [[0.0] * len(split.classes)] * len(split),
                "grasps": [rows[:10] for rows in truth],
            }
    return write_predictions(out / "p.h5", preds)


def test_score_against_millions_of_ground_truth_rows_is_one_line(build_dir, predictions, tmp_path):
    import h5py
    import numpy as np

    out = tmp_path / "build"
    shutil.copytree(build_dir, out)
    per = 2_000_000
    with h5py.File(next(out.glob("*.h5")), "r+") as handle:
        split = handle["tasks/T0/test"]
        n = split["grasp_offsets"].shape[0] - 1
        row = split["grasps"][0]
        del split["grasps"], split["grasp_offsets"]
        grasps = split.create_dataset(
            "grasps", shape=(per * n, 5), dtype="float32", chunks=(1 << 16, 5), compression="gzip"
        )
        for i in range(n):
            grasps[i * per : (i + 1) * per] = np.broadcast_to(row, (per, 5))
        split.create_dataset("grasp_offsets", data=np.arange(n + 1, dtype=np.int64) * per)
    proc = run_jcl(("score", out, predictions), memory=4 << 30, timeout=600)
    assert_one_line(proc, "ran out of memory")
    assert not Path(tmp_path / "scores.json").exists()
