"""Saved weights, `jcl-gen predict` + `jcl-gen score` against the trainer's own test numbers,
and hashed checkpoints / weights (a damaged file is refused in one line)."""

import json
import re
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from jacquard_cl_gen.errors import JclError  # noqa: E402

pytestmark = pytest.mark.usefixtures("torch_one_thread")
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def jcl(*args, timeout=300):
    return subprocess.run(
        [
            sys.executable,
            "-c",
            "from jacquard_cl_gen.cli import main; main()",
            "-q",
            *map(str, args),
        ],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=ENV,
    )


def score_file(build_dir, predictions, tmp_path):
    scores = tmp_path / "scores.json"
    done = jcl("score", build_dir, predictions, "-o", scores)
    assert done.returncode == 0, done.stderr
    return json.loads(scores.read_text())


def assert_same_as_last_row(result, scores):
    for j, task_id in enumerate(result["tasks"]):
        got = scores["tasks"][task_id]
        assert got["one_grasp"] == result["matrices"]["one_grasp"][-1][j]
        assert got["ten_grasp"] == result["matrices"]["ten_grasp"][-1][j]
        assert got["class_accuracy"] == result["matrices"]["class_accuracy"][-1][j]
        assert got["ten_grasp_any"] == result["matrices"]["ten_grasp_any"][-1][j]


def test_weights_are_saved_with_their_config(quick_run):
    out, result = quick_run
    from jacquard_cl_gen.train.weights import load_weights

    assert result["weights"] == "finetune-order0.weights.pt"
    model, meta = load_weights(out / result["weights"])
    assert meta["config"].to_dict() == result["config"]
    assert meta["size"] == 32 and meta["width_scale"] == 16.0 and meta["tasks"] == result["tasks"]
    assert not model.training
    first, meta0 = load_weights(out / "finetune-order0.after0.weights.pt")
    assert meta0["after"] == 0 and meta0["tasks"] == result["tasks"][:1]
    # the content is plain enough for torch's safe loader (shared weights cannot run code)
    blob = (out / result["weights"]).read_bytes()
    payload = blob.split(b"\n", 2)[2]
    import io

    assert torch.load(io.BytesIO(payload), weights_only=True)["format"] == "jacquard-cl-weights"


def test_predict_then_score_equals_the_trainers_test_row(quick_run, build_dir, tmp_path):
    """Trained at 32 px on a 64-px build: predict writes decoded rows in build pixels."""
    out, result = quick_run
    predictions = tmp_path / "p.h5"
    done = jcl("predict", build_dir, out / result["weights"], "-o", predictions)
    assert done.returncode == 0, done.stderr
    scores = score_file(build_dir, predictions, tmp_path)
    with h5py.File(predictions) as handle:
        assert sorted(handle["tasks"]) == sorted(scores["tasks"]) and len(scores["tasks"]) == 10
    assert_same_as_last_row(result, scores)
    # the rows are exactly the trainer's decoding at 32 px, scaled to the build's 64 px
    from jacquard_cl_gen.grasp.decode import decode_batch
    from jacquard_cl_gen.torch_data import GraspDataset, collate
    from jacquard_cl_gen.train.evaluate import decode_config_for, predict
    from jacquard_cl_gen.train.weights import load_weights

    model, _ = load_weights(out / result["weights"])
    dataset = GraspDataset(build_dir, "T1", "test", size=32)
    maps, logits, _, _ = predict(model, dataset, collate, torch.device("cpu"))
    rows = decode_batch(
        maps[:, 0], maps[:, 1], maps[:, 2], maps[:, 3], k=10, config=decode_config_for(dataset)
    )
    with h5py.File(predictions) as handle:
        stored, offsets = handle["tasks/T1/grasps"][()], handle["tasks/T1/grasp_offsets"][()]
        np.testing.assert_array_equal(handle["tasks/T1/class_logits"][()], logits)
        assert [s.decode() for s in handle["tasks/T1/sample_id"][()]] == dataset.sample_ids
    expected = np.concatenate([np.asarray(r, np.float64).reshape(-1, 5) for r in rows])
    expected[:, [0, 1, 3, 4]] *= 2
    np.testing.assert_array_equal(stored, expected)
    assert offsets[-1] == len(expected) and len(offsets) == len(dataset) + 1


def test_predict_at_the_build_size_writes_maps(build_dir, tmp_path):
    out = tmp_path / "r"
    done = jcl(
        "train",
        build_dir,
        "--method",
        "finetune",
        "--quick",
        "--tasks",
        "1",
        "--size",
        "64",
        "--threads",
        "1",
        "-o",
        out,
    )
    assert done.returncode == 0, done.stderr
    result = json.loads((out / "finetune-order0.json").read_text())
    predictions = tmp_path / "maps.npz"
    done = jcl("predict", build_dir, out / result["weights"], "-o", predictions, "--task", "T0")
    assert done.returncode == 0, done.stderr
    with np.load(predictions) as handle:
        assert handle["tasks/T0/quality"].shape == (8, 64, 64)
        assert "tasks/T0/grasps" not in handle.files
    assert_same_as_last_row(result, score_file(build_dir, predictions, tmp_path))


def flip(path, offset_from_end=4096, count=4):
    blob = bytearray(path.read_bytes())
    for i in range(count):
        blob[len(blob) - offset_from_end + 97 * i] ^= 0xFF
    path.write_bytes(bytes(blob))


def test_damaged_checkpoint_is_refused_not_resumed(build_dir, tmp_path):
    from jacquard_cl_gen.train.config import TrainConfig
    from jacquard_cl_gen.train.loop import train_run

    class Stop(Exception):
        pass

    def stop(position):
        raise Stop

    out = tmp_path / "r"
    config = TrainConfig(method="finetune", epochs=1, size=32, tasks=2, max_train=8, max_eval=4)
    with pytest.raises(Stop):
        train_run(build_dir, config, out, device="cpu", on_task_end=stop)
    ckpt = out / ".finetune-order0.ckpt"
    assert ckpt.exists()
    flip(ckpt)  # four bytes inside the last tensors of the payload
    done = jcl(
        "train",
        build_dir,
        "--method",
        "finetune",
        "--epochs",
        "1",
        "--size",
        "32",
        "--tasks",
        "2",
        "-o",
        out,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "damaged checkpoint" in lines[0] and str(ckpt) in lines[0]
    assert not (out / "finetune-order0.json").exists() and ckpt.exists()
    # a truncated one, and one that is not ours at all
    ckpt.write_bytes(ckpt.read_bytes()[:1000])
    with pytest.raises(JclError, match="damaged checkpoint"):
        train_run(build_dir, config, out, device="cpu")
    ckpt.write_bytes(b"PK\x03\x04 something else")
    with pytest.raises(JclError, match="not a jcl-gen checkpoint file"):
        train_run(build_dir, config, out, device="cpu")


def test_damaged_weights_are_refused(quick_run, build_dir, tmp_path):
    out, result = quick_run
    broken = tmp_path / "broken.weights.pt"
    broken.write_bytes((out / result["weights"]).read_bytes())
    flip(broken)
    done = jcl("predict", build_dir, broken, "-o", tmp_path / "p.h5")
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "damaged weights" in lines[0]
    assert not list(tmp_path.glob("*p.h5*"))
    checkpoint_like = tmp_path / "ck.weights.pt"
    checkpoint_like.write_bytes(b"jacquard-cl-torch checkpoint 1\n" + b"0" * 64 + b"\n")
    done = jcl("predict", build_dir, checkpoint_like, "-o", tmp_path / "p.h5")
    assert done.returncode == 2 and "not a weights file" in done.stderr


def test_cache_and_workers_do_not_change_the_result(build_dir, tmp_path):
    from jacquard_cl_gen.train.config import TrainConfig
    from jacquard_cl_gen.train.loop import train_run

    config = TrainConfig(
        method="replay",
        epochs=1,
        size=32,
        tasks=2,
        max_train=8,
        max_eval=4,
        batch_size=4,
        hyperparameters={"buffer_per_task": 3},
    )
    plain = train_run(build_dir, config, tmp_path / "a", device="cpu", weights="none")
    cached = train_run(
        build_dir, config, tmp_path / "b", device="cpu", weights="none", cache=True, workers=2
    )
    assert cached["matrices"] == plain["matrices"]
    assert [[e["loss"] for e in t] for t in cached["epochs"]] == [
        [e["loss"] for e in t] for t in plain["epochs"]
    ]
    assert "weights" not in plain and not list((tmp_path / "a").glob("*.pt"))


def _set_config(key, value):
    return lambda content: content["config"].__setitem__(key, value)


#: issue 32, class 5: fields of the wrong type in a weights file with a valid hash
WRONG_TYPES = {
    "epochs-x": (_set_config("epochs", "x"), "config.epochs must be an integer, got str 'x'"),
    "lr-text": (_set_config("lr", "0.1"), "config.lr must be a number, got str '0.1'"),
    "augment-1": (_set_config("augment", 1), "config.augment must be true or false"),
    "size-text": (_set_config("size", "64"), "config.size must be an integer or null"),
    "classes-ints": (
        lambda c: c.__setitem__("classes", [1, 2, 3, 4, 5]),
        "classes must be a list of 5 class names (n_classes), got list [1, 2, 3, 4, 5]",
    ),
    "classes-short": (lambda c: c.__setitem__("classes", ["a"]), "list of 5 class names"),
    "after-missing": (lambda c: c.pop("after"), "weights file lacks after"),
    "after-beyond": (lambda c: c.__setitem__("after", 7), "after must be a position 0..1"),
    "after-text": (lambda c: c.__setitem__("after", "1"), "got str '1'"),
    "tasks-int": (lambda c: c.__setitem__("tasks", 5), "tasks must be a list of task ids"),
    "build-text": (lambda c: c.__setitem__("build", "x"), "build must be a dict"),
}


def _tampered(source, path, change):
    from jacquard_cl_gen.train.checkpoint import read_hashed, write_hashed

    content = read_hashed(source, "weights")
    content["config"] = dict(content["config"])
    change(content)
    return write_hashed(path, content, "weights")


@pytest.mark.parametrize("name", sorted(WRONG_TYPES))
def test_weights_fields_of_the_wrong_type_are_one_line(quick_run, tmp_path, name):
    from jacquard_cl_gen.train.weights import load_weights

    out, result = quick_run
    change, needle = WRONG_TYPES[name]
    path = _tampered(out / result["weights"], tmp_path / f"{name}.weights.pt", change)
    with pytest.raises(JclError, match="^[^\n]*" + re.escape(needle)) as caught:
        load_weights(path)
    assert str(path) in str(caught.value)


def test_predict_refuses_a_tampered_weights_file_in_one_line(quick_run, build_dir, tmp_path):
    """Through the CLI, alone and as a run's last file (the files were a traceback before)."""
    out, result = quick_run
    for name in ("epochs-x", "after-missing"):
        path = _tampered(
            out / result["weights"], tmp_path / f"{name}.weights.pt", WRONG_TYPES[name][0]
        )
        for files in ([path], [out / "finetune-order0.after0.weights.pt", path]):
            done = jcl("predict", build_dir, *files, "-o", tmp_path / "p.h5")
            lines = done.stderr.strip().splitlines()
            assert done.returncode == 2 and len(lines) == 1, done.stderr
            assert lines[0].startswith("jcl-gen: error: ") and WRONG_TYPES[name][1] in lines[0]
            assert not list(tmp_path.glob("p.h5*"))


def test_an_unprivileged_user_gets_the_same_line(quick_run, build_dir, request):
    import shutil
    import tempfile
    from pathlib import Path

    from tests.support.limited_cli import open_to_all, run_jcl, unprivileged_prefix

    prefix = unprivileged_prefix()
    out, result = quick_run
    base = Path(tempfile.mkdtemp(prefix="jcl-weights-"))  # not below pytest's root-only folder
    request.addfinalizer(lambda: shutil.rmtree(base, ignore_errors=True))
    shutil.copytree(build_dir, base / "build")
    change, needle = WRONG_TYPES["classes-ints"]
    weights = _tampered(out / result["weights"], base / "w.weights.pt", change)
    open_to_all(base)
    proc = run_jcl(
        ["predict", base / "build", weights, "-o", base / "p.h5"],
        memory=6 << 30,
        timeout=240,
        prefix=prefix,
        env={**ENV, "HOME": str(base)},
    )
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and needle in lines[0], proc.stderr
    assert not list(base.glob("p.h5*"))
