"""The recorder for any training loop, `jcl-gen record` and `jcl-gen predict` over a run's
per-task weights: the same matrices as the trainer's for the same model and weights, and
`jcl-gen report` treating the files like a built-in baseline."""

import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from jacquard_cl_gen.errors import JclError  # noqa: E402
from jacquard_cl_gen.score.recorder import METRICS, Recorder, RecorderError  # noqa: E402

pytestmark = pytest.mark.usefixtures("torch_one_thread")
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}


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


def model_predict(weights):
    """A predict callable over saved weights, as a user's own loop would write it."""
    from jacquard_cl_gen.train.weights import load_weights

    model, _ = load_weights(weights)

    def predict(inputs):
        with torch.no_grad():
            out = model(torch.from_numpy(inputs))
        return {"maps": out["maps"], "class_logits": out["logits"]}

    return predict


def test_trainer_result_has_every_matrix_in_the_score_vocabulary(quick_run):
    _, result = quick_run
    assert result["format_version"] == 2 and result["producer"] == "jcl-gen train"
    assert set(result["matrices"]) == set(METRICS) == set(result["validation"])
    assert "class" not in result["matrices"]
    any_ = np.asarray(result["matrices"]["ten_grasp_any"])
    assert np.all(any_ >= np.asarray(result["matrices"]["one_grasp"]))


def test_recorder_matrices_equal_the_trainers(quick_run, build_dir, tmp_path):
    out, result = quick_run
    recorder = Recorder(
        build_dir,
        method="my-finetune",
        label="My fine-tuning",
        order=0,
        tasks=2,
        size=32,
        epochs=1,
        profile="quick",
        quick=True,
        config={"lr": 1e-3},
    )
    assert recorder.task_ids == result["tasks"]
    for position in range(2):
        assert recorder.current_task == result["tasks"][position]
        recorder.after_task(model_predict(out / f"finetune-order0.after{position}.weights.pt"))
    path = recorder.write(tmp_path / "mine.json")
    mine = json.loads(path.read_text())
    for metric in METRICS:
        assert mine["matrices"][metric] == result["matrices"][metric], metric
        assert mine["validation"][metric] == result["validation"][metric], metric
    assert mine["build"] == result["build"] and mine["size"] == result["size"] == 32
    assert mine["label"] == "My fine-tuning" and mine["producer"] == "recorder"
    assert mine["config"] == {"lr": 1e-3} and mine["tool_version"] == result["tool_version"]
    assert mine["decode"] == result["decode"]
    with pytest.raises(RecorderError, match="once too often"):
        recorder.after_task(model_predict(out / "finetune-order0.weights.pt"))


def test_recorder_takes_grasp_rows_and_maps_in_any_form(quick_run, build_dir):
    out, _ = quick_run
    predict = model_predict(out / "finetune-order0.weights.pt")
    recorder = Recorder(build_dir, method="m", order=0, tasks=2, size=32)
    reference = recorder.evaluate(predict, "T0")
    from jacquard_cl_gen.grasp.decode import decode_batch

    def as_rows(inputs):  # a loop that decodes itself hands over rows at size S
        maps = predict(inputs)["maps"].numpy()
        return {
            "grasps": decode_batch(*maps.transpose(1, 0, 2, 3), k=10, config=recorder.decode_config)
        }

    def as_four(inputs):
        maps = predict(inputs)["maps"].numpy()
        return {name: maps[:, c] for c, name in enumerate(("quality", "cos", "sin", "width"))}

    rows = recorder.evaluate(as_rows, "T0")
    four = recorder.evaluate(as_four, "T0")
    tuple_ = recorder.evaluate(lambda x: (predict(x)["maps"], predict(x)["class_logits"]), "T0")
    for metric in ("one_grasp", "ten_grasp", "ten_grasp_any"):
        assert rows[metric] == four[metric] == tuple_[metric] == reference[metric]
    assert (
        rows["class_accuracy"] is None and tuple_["class_accuracy"] == reference["class_accuracy"]
    )


def test_recorder_refuses_wrong_outputs_in_one_line(build_dir):
    recorder = Recorder(build_dir, method="m", order=0, tasks=2, size=32)
    with pytest.raises(
        RecorderError,
        match=r"predict on T0/test: maps of shape \(.*, 4, 64, 64\), "
        r"expected \(.*, 4, 32, 32\)",
    ) as info:
        recorder.evaluate(lambda x: np.zeros((len(x), 4, 64, 64), np.float32), "T0")
    assert "\n" not in str(info.value)
    with pytest.raises(RecorderError, match="not finite|finite floats"):
        recorder.evaluate(lambda x: np.full((len(x), 4, 32, 32), np.nan, np.float32), "T0")
    with pytest.raises(RecorderError, match="1 of 2 row"):
        recorder.after_task(lambda x: np.zeros((len(x), 4, 32, 32), np.float32))
        recorder.result()
    with pytest.raises(JclError, match="order 7"):
        Recorder(build_dir, method="m", order=7)
    with pytest.raises(RecorderError, match="not in the order"):
        recorder.evaluate(lambda x: x, "T9")


def test_predict_over_per_task_weights_then_record_gives_the_trainers_matrix(
    quick_run, build_dir, tmp_path
):
    out, result = quick_run
    weights = [out / f"finetune-order0.after{i}.weights.pt" for i in (1, 0)]  # any order
    done = jcl("predict", build_dir, *weights, "-o", tmp_path / "run.h5")
    assert done.returncode == 0, done.stderr
    done = jcl(
        "record",
        build_dir,
        tmp_path / "run.h5",
        "-o",
        tmp_path / "rec.json",
        "--method",
        "finetune-replayed",
        "--label",
        "Fine-tuning (from its weights)",
        "--epochs",
        "1",
        "--quick",
    )
    assert done.returncode == 0, done.stderr
    recorded = json.loads((tmp_path / "rec.json").read_text())
    for metric in METRICS:  # scored at the build's 64 px from rows decoded at 32: same numbers
        assert recorded["matrices"][metric] == result["matrices"][metric], metric
    assert recorded["tasks"] == result["tasks"] and recorded["producer"] == "jcl-gen record"
    assert recorded["validation"]["one_grasp"] == [None, None]
    # one file per position, validation files beside them
    files, vals = [], []
    for i in range(2):
        w = out / f"finetune-order0.after{i}.weights.pt"
        for split, into in (("test", files), ("val", vals)):
            path = tmp_path / f"{split}{i}.npz"
            done = jcl(
                "predict",
                build_dir,
                w,
                "--split",
                split,
                "--task",
                "T0",
                "--task",
                "T1",
                "-o",
                path,
            )
            assert done.returncode == 0, done.stderr
            into.append(path)
    done = jcl(
        "record",
        build_dir,
        *files,
        *[a for v in vals for a in ("--val", v)],
        "-o",
        tmp_path / "rec2.json",
        "--method",
        "finetune-replayed",
    )
    assert done.returncode == 0, done.stderr
    per_position = json.loads((tmp_path / "rec2.json").read_text())
    for metric in METRICS:
        assert per_position["matrices"][metric] == result["matrices"][metric], metric
        assert per_position["validation"][metric] == result["validation"][metric], metric


def test_predict_refuses_a_run_with_a_position_missing(quick_run, build_dir, tmp_path):
    out, _ = quick_run
    first = out / "finetune-order0.after0.weights.pt"
    done = jcl(
        "predict", build_dir, first, out / "finetune-order0.weights.pt", "-o", tmp_path / "x.h5"
    )  # the final weights are after position 1: a run of 2 rows
    assert done.returncode == 0, done.stderr
    done = jcl("predict", build_dir, first, first, "-o", tmp_path / "y.h5")
    assert done.returncode == 2 and "weights after position 0, expected after1" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and not (tmp_path / "y.h5").exists()


def test_recorder_scores_as_jcl_gen_score_does(build_dir, tmp_path):
    """A model that predicts the training maps of the ground truth: high, non-trivial scores,
    the same from the recorder as from `score` of a predictions file of the same maps."""
    from jacquard_cl_gen.grasp import draw_map_batch
    from jacquard_cl_gen.score import score_predictions, write_predictions

    recorder = Recorder(build_dir, method="oracle", order=0, tasks=2, batch_size=3)
    queue, sets = [], {}
    for task_id in recorder.task_ids:
        maps = [
            draw_map_batch(b["grasps"], recorder.size, recorder.width_scale)
            for b in recorder.batches(task_id)
        ]
        queue += maps
        all_maps = np.concatenate(maps)
        sets[task_id] = {
            name: all_maps[:, c] for c, name in enumerate(("quality", "cos", "sin", "width"))
        }
    calls = iter(queue)
    row = {t: recorder.evaluate(lambda x: next(calls), t) for t in recorder.task_ids}
    scores = score_predictions(build_dir, write_predictions(tmp_path / "oracle.h5", sets))
    for task_id in recorder.task_ids:
        assert row[task_id]["one_grasp"] > 0.5
        for metric in ("one_grasp", "ten_grasp", "ten_grasp_any"):
            assert row[task_id][metric] == scores["tasks"][task_id][metric], (task_id, metric)


def test_recorder_opens_each_split_once_and_closes_them_at_the_end(
    build_dir, monkeypatch, tmp_path
):
    """Each row reads every task's test split: opened (and its layout checked) once per run,
    not once per row, and closed with the last row; a later evaluation opens it again."""
    from jacquard_cl_gen import data

    opened = []
    real_load = data.load
    monkeypatch.setattr(data, "load", lambda *a: opened.append(a[1:]) or real_load(*a))
    recorder = Recorder(build_dir, method="zeros", order=0, tasks=2)
    zeros = lambda x: np.zeros((len(x), 4, x.shape[2], x.shape[3]), np.float32)  # noqa: E731
    for _ in recorder.task_ids:
        assert recorder._readers or not opened
        recorder.after_task(zeros)
    assert sorted(opened) == sorted({(t, s) for t in recorder.task_ids for s in ("test", "val")})
    assert recorder._readers == {}
    recorder.evaluate(zeros, recorder.task_ids[0])
    assert len(opened) == 5 and len(recorder._readers) == 1
    recorder.write(tmp_path / "zeros.json")
    assert recorder._readers == {}


def test_report_puts_recorder_record_and_trainer_side_by_side(quick_run, build_dir, tmp_path):
    out, result = quick_run
    results = tmp_path / "results"
    results.mkdir()
    (results / "finetune-order0.json").write_text((out / "finetune-order0.json").read_text())
    recorder = Recorder(
        build_dir,
        method="my-method",
        label="My method (ours)",
        order=0,
        tasks=2,
        size=32,
        epochs=1,
        memory=True,
    )
    for position in range(2):
        recorder.after_task(model_predict(out / f"finetune-order0.after{position}.weights.pt"))
    recorder.write(results / "my-method-order0.json")
    done = jcl("report", results, "-o", tmp_path / "rep")
    assert done.returncode == 0, done.stderr
    table = (tmp_path / "rep" / "table1.md").read_text()
    assert "| Fine-tuning |" in table and "| My method (ours) |" in table
    stamp = table.splitlines()[0]
    sha = result["build"]["recipe_sha256"]
    assert stamp.startswith("_build jacquard-cl-tiny ") and sha[:12] in stamp
    assert f"jcl-gen {result['tool_version']}" in stamp and "size 32 px" in stamp
    assert "1 epochs/task" in stamp
    csv_text = (tmp_path / "rep" / "table1.csv").read_text()
    assert csv_text.splitlines()[0].endswith("build,recipe_sha256,tool_version,profile,size,epochs")
    assert sha in csv_text
    assert "My method (ours)" in (tmp_path / "rep" / "figure6.csv").read_text()

    # a result of another build (its recipe differs) is refused in one line; its task list
    # alone would not be another build (an order of the same build)
    other = json.loads((results / "my-method-order0.json").read_text())
    other["build"]["recipe_sha256"] = "9" * 64
    other["tasks"] = ["T0", "T2"]
    other["method"] = "other-method"
    (results / "other-order0.json").write_text(json.dumps(other))
    done = jcl("report", results, "-o", tmp_path / "rep2")
    assert done.returncode == 2
    line = done.stderr.strip()
    assert len(line.splitlines()) == 1 and "come from different builds" in line
    assert f"recipe sha256 {sha[:12]} vs 999999999999" in line
    assert "task list" not in line and "other-order0.json" in line
    assert not (tmp_path / "rep2" / "table1.md").exists()
    done = jcl("report", results, "--mix-builds", "-o", tmp_path / "rep3")
    assert done.returncode == 0, done.stderr
    assert f"{sha[:12]} / 999999999999" in (tmp_path / "rep3" / "table1.md").read_text()


def test_sample_ids_are_str_whatever_the_writer_gave(quick_run, build_dir, tmp_path):
    """Ids read with raw h5py are bytes; written back they are the same ids, and score passes."""
    from jacquard_cl_gen import data
    from jacquard_cl_gen.score import open_predictions, score_predictions, write_predictions

    out, _ = quick_run
    done = jcl(
        "predict",
        build_dir,
        out / "finetune-order0.weights.pt",
        "--task",
        "T0",
        "-o",
        tmp_path / "p.h5",
    )
    assert done.returncode == 0, done.stderr
    with h5py.File(tmp_path / "p.h5", "r") as handle:
        arrays = {name: handle[f"tasks/T0/{name}"][()] for name in handle["tasks/T0"]}
    assert isinstance(arrays["sample_id"][0], bytes)
    with data.load(build_dir, "T0", "test") as split:
        expected = split.sample_ids
    assert all(isinstance(s, str) for s in expected)
    for suffix in (".h5", ".npz"):
        path = write_predictions(tmp_path / f"again{suffix}", {"T0": arrays})
        predictions = open_predictions(path, data.tasks(build_dir))
        try:
            ids = predictions.arrays(None, "T0")["sample_id"]
        finally:
            predictions.close()
        assert [type(s) for s in ids.tolist()] == [str] * len(expected)
        assert ids.tolist() == expected
        assert score_predictions(build_dir, path)["tasks"]["T0"]["n"] == len(expected)
    # an NPZ written by hand with a bytes array reads back as str as well
    raw = {f"tasks/T0/{k}": v for k, v in arrays.items()}
    raw["tasks/T0/sample_id"] = np.asarray(arrays["sample_id"], dtype="S")
    np.savez(tmp_path / "hand.npz", **raw)
    predictions = open_predictions(tmp_path / "hand.npz", data.tasks(build_dir))
    try:
        assert predictions.arrays(None, "T0")["sample_id"].tolist() == expected
    finally:
        predictions.close()
    from jacquard_cl_gen.torch_data import GraspDataset

    assert isinstance(GraspDataset(build_dir, "T0", "test")[0]["sample_id"], str)


@pytest.mark.parametrize("split", ["train", "val", "test"])
def test_recorder_refuses_a_build_with_an_empty_split_in_one_line(build_dir, tmp_path, split):
    """Issue 32, class 5: an empty val or test split was a ValueError at the first score; an
    empty train split is no concern of the recorder's (it never reads one)."""
    import shutil

    from tests.support.damage import empty_split

    build = tmp_path / "build"
    shutil.copytree(build_dir, build)
    with h5py.File(next(build.glob("*.h5")), "a") as h5:
        empty_split(h5, split)
    if split == "train":
        recorder = Recorder(build, method="mine", order=0, tasks=1, size=32)
        recorder.after_task(lambda x: np.zeros((len(x), 4) + x.shape[2:], np.float32))
        assert json.loads(recorder.write(tmp_path / "mine.json").read_text())["matrices"]
        return
    with pytest.raises(RecorderError, match=f"^[^\n]*/tasks/T0/{split} holds no samples"):
        Recorder(build, method="mine", order=0, tasks=2, size=32)


@pytest.fixture(scope="module")
def class_build(tiny_sample, tmp_path_factory):
    from tests.support.scenario_runs import build_scenario

    return build_scenario("class-incremental", tiny_sample, tmp_path_factory.mktemp("ci") / "out")


def test_recorder_stamps_the_scenario_and_records_anytime_points(class_build, tmp_path):
    from tests.support.scenario_runs import record_run

    from jacquard_cl_gen import data
    from jacquard_cl_gen.score import cl_metrics
    from jacquard_cl_gen.score.results import read_result

    path = record_run(class_build, tmp_path / "r.json", method="stub", forget=True, online=True)
    result = read_result(path)
    assert dict(result.scenario)["type"] == "class-incremental"
    assert result.to_dict()["scenario"] == data.scenario(class_build)
    # the stub knows the last task alone: 1-GA 1 on the diagonal, 0 elsewhere
    one = np.asarray(result.matrices["one_grasp"])
    assert one.tolist() == np.eye(5).tolist()
    assert cl_metrics.seen_average_accuracy(one).tolist() == pytest.approx(
        [1, 1 / 2, 1 / 3, 1 / 4, 1 / 5]
    )
    assert cl_metrics.lopez_paz_bwt(one) == -1.0
    # before training it knows nothing: b = 0, and a[j-1][j] = 0: FWT 0
    assert result.reference["one_grasp"] == (0.0,) * 5
    assert cl_metrics.forward_transfer(one, result.reference["one_grasp"]) == 0.0
    points = result.anytime["points"]
    assert [(p["samples"], p["task"]) for p in points] == [
        (s, t) for t in range(5) for s in (4 * t + 2, 4 * t + 4)
    ]
    # halfway through task t the stub knows task t-1 alone: accuracy 1 on it, 0 on task t
    assert points[2]["accuracy"]["one_grasp"] == (1.0, 0.0, None, None, None)
    assert points[3]["accuracy"]["one_grasp"] == (0.0, 1.0, None, None, None)
    samples, accuracy = cl_metrics.anytime_curve(result.anytime, "one_grasp")
    # per task t >= 1: (1/(t+1)) at both points; task 0: 0 then 1 (2 samples each)
    expected = (0 + 1 + sum(2 / (t + 1) for t in range(1, 5))) * 2 / 20
    assert cl_metrics.anytime_auc(samples, accuracy) == pytest.approx(expected)


def test_recorder_online_calls_are_checked_in_one_line(class_build):
    from tests.support.scenario_runs import StubModel

    recorder = Recorder(class_build, method="stub", size=32)
    model = StubModel(recorder)
    with pytest.raises(RecorderError, match=r"call online\(eval_every"):
        recorder.anytime(model, samples=2)
    with pytest.raises(RecorderError, match="eval_every must be a whole number >= 1"):
        recorder.online(eval_every=0, batch_size=1)
    recorder.online(eval_every=2, batch_size=1)
    recorder.anytime(model, samples=4)
    with pytest.raises(RecorderError, match="samples 2 is below the previous point's 4"):
        recorder.anytime(model, samples=2)
    recorder.after_task(model)
    with pytest.raises(RecorderError, match="before the first after_task"):
        recorder.before_training(model)
    with pytest.raises(RecorderError, match="joint run has no task stream"):
        Recorder(class_build, method="stub", size=32, joint=True).online(eval_every=2, batch_size=1)
