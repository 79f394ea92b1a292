"""The trainer's online protocol (issue 31): ``jcl-gen train --online [--eval-every N]`` on the real
tiny build — one pass per task, the anytime curve in the result, refusals in one line."""

import json

import pytest
from click.testing import CliRunner

from jacquard_cl_gen.cli import main
from jacquard_cl_gen.score.results import METRIC_NAMES, read_result

torch = pytest.importorskip("torch")

pytestmark = pytest.mark.usefixtures("torch_one_thread")


def invoke(*args):
    return CliRunner().invoke(main, ["-q", "train", *args])


def online_run(build_dir, out, method="replay", *extra):
    result = invoke(
        str(build_dir), "--method", method, "--quick", "--online", "--eval-every", "8",
        "--tasks", "3", "--device", "cpu", "--threads", "1", "-o", str(out), *extra,
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    return json.loads((out / f"{method}-order0.json").read_text())


@pytest.fixture(scope="module")
def online(build_dir, tmp_path_factory):
    return online_run(build_dir, tmp_path_factory.mktemp("online"))


def test_the_curve_has_increasing_samples_and_none_for_unseen_tasks(online):
    curve = online["anytime"]
    assert curve["eval_every"] == 8 and curve["batch_size"] == 8
    points = curve["points"]
    samples = [p["samples"] for p in points]
    assert samples == sorted(samples) and len(set(samples)) == len(samples)
    # --quick trains 16 images per task: a point after 8 samples, and one at each task's end
    assert samples == [8, 16, 24, 32, 40, 48]
    assert [p["task"] for p in points] == [0, 0, 1, 1, 2, 2]
    for point in points:
        assert set(point["accuracy"]) == set(METRIC_NAMES)
        for values in point["accuracy"].values():
            assert len(values) == 3
            assert all((v is None) == (j > point["task"]) for j, v in enumerate(values))
    assert online["config"]["online"] is True and online["config"]["epochs"] == 1


def test_the_last_point_of_each_task_is_its_row_of_the_test_matrix(online):
    ends = {}
    for point in online["anytime"]["points"]:
        ends[point["task"]] = point
    assert sorted(ends) == [0, 1, 2]
    for task, point in ends.items():
        for metric in METRIC_NAMES:
            row = online["matrices"][metric][task]
            assert point["accuracy"][metric] == row[: task + 1] + [None] * (2 - task)


def test_the_result_reads_back_with_its_curve(online, tmp_path):
    path = tmp_path / "r.json"
    path.write_text(json.dumps(online))
    assert read_result(path).anytime["points"][-1]["samples"] == 48


def test_a_run_stopped_after_a_task_resumes_to_the_same_curve(build_dir, online, tmp_path):
    from jacquard_cl_gen.train.config import TrainConfig, online_config, quick_config
    from jacquard_cl_gen.train.loop import train_run

    class Stop(Exception):
        pass

    def stop(position):
        if position == 1:
            raise Stop

    config = online_config(quick_config(TrainConfig(method="replay", tasks=3)), eval_every=8)
    with pytest.raises(Stop):
        train_run(build_dir, config, tmp_path, device="cpu", on_task_end=stop)
    assert (tmp_path / ".replay-order0.ckpt").is_file()
    resumed = online_run(build_dir, tmp_path)
    assert resumed["anytime"] == online["anytime"]
    assert resumed["matrices"] == online["matrices"]


@pytest.mark.parametrize(
    "options, needles",
    [
        (("--method", "ewc", "--online"), ("method ewc cannot run --online", "second pass")),
        (("--method", "offline", "--online"), ("method offline cannot run --online", "joint")),
        (("--method", "replay", "--eval-every", "8"), ("--eval-every", "--online")),
        (("--method", "replay", "--online", "--epochs", "3"), ("epochs must be 1", "--online")),
        (("--method", "replay", "--online", "--eval-every", "0"), ("eval_every must be >= 1",)),
    ],
)
def test_what_the_online_protocol_cannot_run_is_refused_in_one_line(
    build_dir, tmp_path, options, needles
):
    result = invoke(
        str(build_dir), "--quick", "--device", "cpu", "-o", str(tmp_path / "r"), *options
    )
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("jcl-gen: error: "), result.output
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert not (tmp_path / "r").exists()


def test_the_epoch_protocol_records_no_online_fields(build_dir):
    from jacquard_cl_gen.train.config import TrainConfig

    assert not {"online", "eval_every"} & set(TrainConfig(method="replay").to_dict())
