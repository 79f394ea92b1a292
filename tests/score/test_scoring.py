"""Scoring predictions against the real tiny build: round trips, runs, the CLI and every error."""

import json
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from jacquard_cl_gen import data
from jacquard_cl_gen.cli import main
from jacquard_cl_gen.errors import PredictionError
from jacquard_cl_gen.grasp import draw_maps
from jacquard_cl_gen.score import format_table, score_predictions, write_predictions

MAPS = ("quality", "cos", "sin", "width")
DOCS = Path(__file__).resolve().parents[2] / "docs" / "metrics.md"


@pytest.fixture(scope="module")
def build(tiny_build):
    return Path(tiny_build.h5_path)


@pytest.fixture(scope="module")
def truth(build):
    """Per task: ground-truth maps, rows, labels, ids of the test split."""
    result = {}
    for task in data.tasks(build):
        with data.load(build, task, "test") as split:
            maps = [
                draw_maps(split.grasps(n), split.image_size, split.width_scale)
                for n in range(len(split))
            ]
            result[task] = {
                "maps": {name: np.stack([m[i] for m in maps]) for i, name in enumerate(MAPS)},
                "rows": split.all_grasps(),
                "labels": split.labels,
                "ids": split.sample_ids,
                "classes": len(split.classes),
                "size": split.image_size,
            }
    return result


def perfect(truth, task, logits=True):
    sets = dict(truth[task]["maps"])
    if logits:
        sets["class_logits"] = np.eye(truth[task]["classes"])[truth[task]["labels"]]
    return sets


def test_ground_truth_maps_score_perfectly(build, truth, tmp_path):
    path = write_predictions(tmp_path / "p.h5", {t: perfect(truth, t) for t in truth})
    scores = score_predictions(build, path)
    assert list(scores["tasks"]) == data.tasks(build)
    for task, row in scores["tasks"].items():
        assert row["n"] == len(truth[task]["labels"]) and row["predicted"] == "maps"
        assert row["one_grasp"] == 1.0 and row["class_accuracy"] == 1.0
        assert 0 < row["ten_grasp"] <= 1.0
    assert scores["decode"]["width_scale"] == data.load(build, "T0", "test").width_scale
    assert scores["decode"]["preset"] == "canonical" and scores["decode"]["min_distance"] == 20
    assert scores["metric"] == {
        "iou_threshold": 0.25,
        "angle_threshold_deg": 30.0,
        "ten_grasp_k": 10,
    }
    assert "run" not in scores


def test_constant_and_shifted_maps_score_near_zero(build, truth, tmp_path):
    task = data.tasks(build)[0]
    good = truth[task]["maps"]
    size = truth[task]["size"]
    constant = {
        "quality": np.full_like(good["quality"], 0.1),
        "cos": np.ones_like(good["cos"]),
        "sin": np.zeros_like(good["sin"]),
        "width": np.full_like(good["width"], 0.3),
    }
    shifted = {
        name: np.roll(values, (size // 3, size // 3), axis=(1, 2)) for name, values in good.items()
    }
    path = write_predictions(tmp_path / "bad.npz", {task: constant, data.tasks(build)[1]: shifted})
    scores = score_predictions(build, path)["tasks"]
    assert scores[task]["one_grasp"] == 0.0 and scores[task]["ten_grasp"] == 0.0
    assert scores[data.tasks(build)[1]]["one_grasp"] <= 0.25


def test_grasp_rows_npz_and_hdf5_agree_and_are_deterministic(build, truth, tmp_path):
    task = data.tasks(build)[2]
    sets = {
        task: {
            "grasps": [rows[:3] for rows in truth[task]["rows"]],
            "sample_id": truth[task]["ids"],
        }
    }
    scores = []
    first = {
        name: write_predictions(tmp_path / name, sets).read_bytes() for name in ("a.h5", "b.npz")
    }
    time.sleep(1.1)  # a timestamp in either container would now differ
    for name in ("a.h5", "b.npz"):
        assert write_predictions(tmp_path / name, sets).read_bytes() == first[name]
        scores.append(score_predictions(build, tmp_path / name)["tasks"][task])
    assert scores[0] == scores[1]
    assert scores[0]["predicted"] == "grasps" and scores[0]["one_grasp"] == 1.0
    assert scores[0]["class_accuracy"] is None
    assert not list(tmp_path.glob(".*tmp*"))


def test_run_gives_matrices_average_accuracy_and_backward_transfer(build, truth, tmp_path):
    order = data.orders(build)[1]
    broken = {name: np.zeros_like(v) for name, v in truth[order[0]]["maps"].items()}
    after = [{t: perfect(truth, t) for t in order}, {t: perfect(truth, t) for t in order}]
    after[1][order[0]] = {**broken, "class_logits": perfect(truth, order[0])["class_logits"]}
    path = write_predictions(tmp_path / "run.h5", after=after, order=order)
    scores = score_predictions(build, path)
    run = scores["run"]
    assert run["order"] == order and run["rows"] == 2 and scores["tasks_from"] == "after/1"
    one = np.array(run["matrices"]["one_grasp"])
    assert one.shape == (2, len(order)) and one[1, 0] == 0.0 and one[0].min() == 1.0
    t = len(order)
    assert run["one_grasp"]["average_accuracy"] == pytest.approx([1.0, (t - 1) / t])
    assert run["one_grasp"]["backward_transfer"] == [
        None,
        pytest.approx(1.0),
    ]  # positive = forgetting
    assert run["one_grasp"]["lopez_paz_bwt"] is None  # run incomplete
    assert run["class_accuracy"]["backward_transfer"] == [None, 0.0]
    assert "A_i" in format_table(scores) and "BF_i" in format_table(scores)


def test_cli_end_to_end(build, truth, tmp_path):
    path = write_predictions(tmp_path / "p.npz", {t: perfect(truth, t) for t in list(truth)[:2]})
    out = tmp_path / "scores.json"
    result = CliRunner().invoke(main, ["-q", "score", str(build.parent), str(path), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "1-GA" in result.output and "10-GA any" in result.output and "100.00" in result.output
    assert "decode: preset canonical, width scale 32 px (the build's width_scale)" in result.output
    scores = json.loads(out.read_text())
    assert scores["decode"]["threshold"] == 0.2 and set(scores["tasks"]) == set(list(truth)[:2])
    assert scores["decode"]["preset"] == "canonical" and scores["width_scale_from"] == "build"
    assert all(
        0 < row["ten_grasp"] <= row["ten_grasp_any"] == 1.0 for row in scores["tasks"].values()
    )


def bad_cases(truth, build):
    task = data.tasks(build)[0]
    good = perfect(truth, task)
    n, size = good["quality"].shape[:2]
    nan_width = dict(good, width=good["width"].copy())
    nan_width["width"][0, 0, 0] = np.nan
    return [
        ({"T99": good}, {}, r"tasks/T99/\w+: unknown task 'T99'"),
        ({task: {k: v[:-1] for k, v in good.items()}}, {}, rf"tasks/{task}/\w+: shape \({n - 1}, "),
        ({task: dict(good, quality=good["quality"][:, :-1])}, {}, rf"tasks/{task}/quality: shape"),
        ({task: nan_width}, {}, rf"tasks/{task}/width: 1 values are NaN or infinite"),
        (
            {task: dict(good, class_logits=np.zeros((n, 2)))},
            {},
            rf"tasks/{task}/class_logits: shape \({n}, 2\)",
        ),
        (
            {task: {k: good[k] for k in ("quality", "cos")}},
            {},
            rf"tasks/{task}: has quality, cos but lacks sin, width",
        ),
        (
            {task: dict(good, sample_id=list(reversed(truth[task]["ids"])))},
            {},
            rf"tasks/{task}/sample_id: sample 0",
        ),
        (
            {task: {"grasps": np.zeros((3, 5)), "grasp_offsets": np.array([0, 5] + [3] * (n - 1))}},
            {},
            rf"tasks/{task}/grasp_offsets: must rise",
        ),
        (
            {task: {"grasps": [np.zeros((1, 5))] * (n + 1)}},
            {},
            rf"tasks/{task}/grasp_offsets: shape \({n + 2},\)",
        ),
        (None, {"after": [{task: good}], "order": [task, task]}, "order: lists a task twice"),
        (None, {"after": [{task: good}], "order": [data.tasks(build)[1]]}, r"after/0/tasks lacks"),
    ]


def test_each_mismatch_is_one_line_naming_task_and_array(build, truth, tmp_path):
    runner = CliRunner()
    for number, (tasks, run, pattern) in enumerate(bad_cases(truth, build)):
        path = write_predictions(tmp_path / f"bad{number}.h5", tasks, **run)
        with pytest.raises(PredictionError, match=pattern):
            score_predictions(build, path)
        result = runner.invoke(main, ["-q", "score", str(build), str(path)])
        assert result.exit_code == 2, (pattern, result.output)
        message = result.output.strip()
        assert (
            message.startswith("jcl-gen: error: ")
            and "\n" not in message
            and re.search(pattern, message)
        )


def test_structural_errors(build, truth, tmp_path):
    task = data.tasks(build)[0]
    import h5py

    gap = tmp_path / "gap.h5"
    write_predictions(
        gap, after=[{task: perfect(truth, task)}] * 2, order=[task, data.tasks(build)[1]]
    )
    with h5py.File(gap, "a") as handle:
        del handle["after/0"]
    with pytest.raises(PredictionError, match="after/0 missing") as refused:
        score_predictions(build, gap)
    # the refused file is closed, even while the error (and its frames) lives: HDF5 refuses to
    # open for writing a file this process still holds read-only
    with h5py.File(gap, "a") as handle:
        handle.attrs["checked"] = 1
    assert refused.value is not None
    typo = tmp_path / "typo.npz"
    np.savez(typo, **{f"tasks/{task}/qualty": np.zeros(3)})
    with pytest.raises(PredictionError, match=f"tasks/{task}/qualty: unknown array 'qualty'"):
        score_predictions(build, typo)
    with pytest.raises(PredictionError, match="is this a build"):
        score_predictions(build, build)
    empty = tmp_path / "empty.h5"
    h5py.File(empty, "w").close()
    with pytest.raises(PredictionError, match="holds no tasks"):
        score_predictions(build, empty)
    with pytest.raises(PredictionError, match="no such predictions file"):
        score_predictions(build, tmp_path / "missing.h5")
    fifo = tmp_path / "fifo.h5"
    os.mkfifo(fifo)  # opening it would block until a writer came
    with pytest.raises(
        PredictionError,
        match=r"fifo.h5: the predictions file is a FIFO \(named pipe\), not a regular file",
    ):
        score_predictions(build, fifo)
    noorder = tmp_path / "noorder.npz"
    np.savez(noorder, **{f"after/0/tasks/{task}/{k}": v for k, v in truth[task]["maps"].items()})
    with pytest.raises(PredictionError, match="need the root attribute 'order'"):
        score_predictions(build, noorder)


def test_docs_example_runs(build, tmp_path, capsys, monkeypatch):
    text = DOCS.read_text()
    example = text.split("### Example", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    (tmp_path / "out").symlink_to(build.parent)  # where the README's build puts it
    monkeypatch.chdir(tmp_path)
    namespace = {}
    exec(compile(example, str(DOCS), "exec"), namespace)
    printed = capsys.readouterr().out
    assert "1-GA" in printed and "decode: preset canonical, width scale 32 px" in printed
    assert namespace["scores"]["run"]["rows"] == 2
    # the documented output is what the tiny build gives
    for task, row in namespace["scores"]["tasks"].items():
        assert (row["one_grasp"], row["ten_grasp"], row["ten_grasp_any"]) == (1.0, 0.25, 1.0), task
    result = CliRunner().invoke(
        main, ["-q", "score", "out/", "predictions.h5", "--decode", "grconvnet"]
    )
    assert result.exit_code == 0 and "preset grconvnet, width scale 32 px" in result.output


def run_score(*args, **kwargs):
    """``jcl-gen -q score ...`` in a subprocess with RuntimeWarnings as errors: (exit code, stdout + stderr)."""
    import subprocess
    import sys

    code = "import sys; from jacquard_cl_gen.cli import main; sys.argv[0] = 'jcl-gen'; main()"
    done = subprocess.run(
        [sys.executable, "-W", "error::RuntimeWarning", "-c", code, "-q", "score", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=120,
        **kwargs,
    )
    return done.returncode, (done.stdout + done.stderr).strip()


def test_cli_decode_presets_and_the_width_scale_it_never_guesses(build, truth, tmp_path):
    tasks = list(truth)[:2]
    maps = write_predictions(tmp_path / "maps.h5", {t: perfect(truth, t) for t in tasks})
    stated = write_predictions(
        tmp_path / "stated.npz", {t: perfect(truth, t) for t in tasks}, width_scale=32.0
    )
    runner = CliRunner()

    def score(*args):
        out = tmp_path / "s.json"
        out.unlink(missing_ok=True)
        result = runner.invoke(main, ["-q", "score", str(build), *map(str, args), "-o", str(out)])
        return result, (json.loads(out.read_text()) if out.exists() else None)

    result, scores = score(maps, "--decode", "grconvnet")
    assert result.exit_code == 2 and scores is None
    message = result.output.strip()
    assert "\n" not in message and "decode preset 'grconvnet' needs the width scale" in message
    assert "--width-scale build (this build's, 32 px)" in message and "--width-scale 150" in message

    result, scores = score(maps, "--decode", "grconvnet", "--width-scale", "build")
    assert result.exit_code == 0, result.output
    assert "decode: preset grconvnet, width scale 32 px (the build's width_scale)" in result.output
    assert (
        scores["decode"]["preset"] == "grconvnet" and scores["decode"]["angle_smoothing"] == "angle"
    )
    assert scores["decode"]["width_scale"] == 32.0 and scores["width_scale_from"] == "build"
    assert all(row["one_grasp"] == 1.0 for row in scores["tasks"].values())

    result, scores = score(stated, "--decode", "grconvnet")
    assert result.exit_code == 0 and scores["width_scale_from"] == "predictions"
    assert "(the predictions file's width_scale)" in result.output

    # decoding our maps with the public code's 150 px makes every opening 150 / 32 too large
    result, scores = score(maps, "--width-scale", "150")
    assert result.exit_code == 0 and scores["decode"]["width_scale"] == 150.0
    assert scores["width_scale_from"] == "option" and scores["decode"]["preset"] == "canonical"
    assert all(row["one_grasp"] < 0.5 for row in scores["tasks"].values())

    for args, pattern in [
        ((stated, "--width-scale", "150"), r"conflicting width scales 150 px \(option\), 32 px"),
        ((maps, "--width-scale", "-3"), r"--width-scale: width scale must be a positive"),
        ((maps, "--width-scale", "wide"), r"expected a number of pixels or 'build'"),
        ((maps, "--decode", "ggcnn"), r"'ggcnn' is not one of 'canonical', 'grconvnet'"),
    ]:
        result, scores = score(*args)
        assert result.exit_code == 2 and scores is None and re.search(pattern, result.output), (
            result.output
        )


def test_negative_and_overflowing_sizes_fail_alike_from_rows_and_from_maps(build, truth, tmp_path):
    task = data.tasks(build)[0]
    rows = [r[:3] for r in truth[task]["rows"]]
    good = truth[task]["maps"]
    sets = {
        "rows": {"grasps": rows},
        "negative-opening": {"grasps": [r * [1, 1, 1, -1, 1] for r in rows]},
        "negative-jaw": {"grasps": [r * [1, 1, 1, 1, -1] for r in rows]},
        "huge-rows": {"grasps": [r * [1, 1, 1, 1e200, 1e200] for r in rows]},
        "maps": dict(good),
        "negative-width": dict(good, width=-good["width"]),
        "huge-width": dict(good, width=good["width"] * np.float32(1e30)),
    }
    one_grasp = {}
    for name, arrays in sets.items():
        path = write_predictions(tmp_path / f"{name}.h5", {task: arrays})
        code, output = run_score(build, path, "-o", tmp_path / f"{name}.json")
        assert code == 0 and "Warning" not in output and "overflow" not in output, (name, output)
        one_grasp[name] = json.loads((tmp_path / f"{name}.json").read_text())["tasks"][task][
            "one_grasp"
        ]
    assert one_grasp == {
        "rows": 1.0,
        "negative-opening": 0.0,
        "negative-jaw": 0.0,
        "huge-rows": 0.0,
        "maps": 1.0,
        "negative-width": 0.0,
        "huge-width": 0.0,
    }


def _no_leftovers(folder: Path) -> bool:
    return not [
        p for p in folder.iterdir() if p.name.startswith(".s.json.tmp") or p.name == "s.json"
    ]


def test_full_disk_while_writing_scores_is_one_line_and_leaves_nothing(build, truth, tmp_path):
    import resource

    path = write_predictions(tmp_path / "p.h5", {t: perfect(truth, t) for t in list(truth)[:2]})
    out = tmp_path / "out"
    out.mkdir()

    def small_files():  # any file write past 512 bytes fails with EFBIG, as on a full disk
        resource.setrlimit(resource.RLIMIT_FSIZE, (512, 512))

    code, output = run_score(build, path, "-o", out / "s.json", preexec_fn=small_files)
    assert code == 2 and "\n" not in output, output
    assert (
        output.startswith("jcl-gen: error: ")
        and "s.json: cannot write the scores (File too large)" in output
    )
    assert _no_leftovers(out)


def test_full_tmpfs_while_writing_scores(build, truth, tmp_path):
    import os
    import subprocess

    path = write_predictions(tmp_path / "p.h5", {t: perfect(truth, t) for t in list(truth)[:2]})
    disk = tmp_path / "disk"
    disk.mkdir()
    if (
        os.geteuid() != 0
        or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(disk)], capture_output=True
        ).returncode
        != 0
    ):
        pytest.skip("mounting a tmpfs is not permitted here")
    try:
        filler = os.open(disk / "filler", os.O_WRONLY | os.O_CREAT)  # fill it up
        try:
            while os.write(filler, b"\0" * 4096):
                pass
        except OSError:
            pass
        finally:
            os.close(filler)
        code, output = run_score(build, path, "-o", disk / "s.json")
        assert code == 2 and "\n" not in output, output
        assert "s.json: cannot write the scores (No space left on device)" in output
        assert _no_leftovers(disk)
    finally:
        subprocess.run(["umount", str(disk)], check=False)
