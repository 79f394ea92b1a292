"""score/results.py: the result file is one frozen type with one writer and one reader, checked
both ways; version 1 files (tests/support/data/report) keep reading (issue 30)."""

import dataclasses
import json
from pathlib import Path

import pytest

from jacquard_cl_gen.errors import ResultError
from jacquard_cl_gen.score.results import (
    RunResult,
    collect_runs,
    read_result,
    write_json,
    write_result,
)

V1 = Path(__file__).parents[1] / "support" / "data" / "report"


def _result(**changes) -> RunResult:
    fields = dict(
        method="mine",
        order=0,
        tasks=("T0", "T1"),
        producer="recorder",
        matrices={
            "one_grasp": [[0.5, 0.25], [0.75, 0.5]],
            "ten_grasp": [[0.2, 0.1], [0.3, 0.2]],
            "ten_grasp_any": [[0.6, 0.3], [0.8, 0.6]],
            "class_accuracy": None,
        },
        validation={"one_grasp": [0.4, 0.5], "ten_grasp": [0.1, 0.2], "ten_grasp_any": [0.5, 0.6]},
        build={"build": "tiny", "image_size": 64},
        size=32,
        extra={"task_seconds": [1.5, 2.0]},
    )
    return RunResult(**{**fields, **changes})


def test_what_is_written_reads_back_equal(tmp_path):
    result = _result()
    path = write_result(tmp_path / "r.json", result)
    back = read_result(path)
    assert back == result
    content = json.loads(path.read_text())
    assert content["task_seconds"] == [1.5, 2.0]  # extra at the top level
    assert content["validation"]["class_accuracy"] == [None, None]  # filled: no class head
    assert content["metrics"]["one_grasp"]["final_A"] == 0.625
    with pytest.raises(dataclasses.FrozenInstanceError):
        back.method = "other"
    with pytest.raises(TypeError):
        back.matrices["one_grasp"] = ()


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(method=""), "method must be a non-empty string"),
        (dict(order=True), "order must be an order index"),
        (dict(producer="me"), "producer 'me' is not one of"),
        (dict(size="32"), "size must be a number of pixels"),
        (dict(tasks=("T0",)), "1 task ids but 2 matrix columns"),
        (dict(validation={"one_grasp": [0.4], "ten_grasp": [0.1, 0.2]}), "validation.one_grasp"),
        (dict(extra={"matrices": 1}), "extra key 'matrices'"),
    ],
)
def test_a_result_the_reader_would_refuse_cannot_be_made_or_read(tmp_path, changes, message):
    with pytest.raises(ResultError, match=message):
        _result(**changes)
    # the same content, written around the type, is refused by the reader in one line
    content = _result().to_dict()
    for key, value in changes.items():
        if key == "extra":
            content.update(value)
        elif key == "tasks":
            content[key] = list(value)
        else:
            content[key] = value
    write_json(tmp_path / "bad.json", content)
    if "extra" in changes:  # read back, an extra key is the field itself: the field's rule
        with pytest.raises(ResultError, match="matrices"):
            read_result(tmp_path / "bad.json")
        return
    with pytest.raises(ResultError, match=message) as caught:
        read_result(tmp_path / "bad.json")
    assert str(caught.value).startswith(str(tmp_path / "bad.json"))


def test_a_matrix_out_of_range_is_refused():
    bad = {**_result().to_dict()["matrices"], "one_grasp": [[0.5, 1.5], [0.75, 0.5]]}
    with pytest.raises(ResultError, match=r"matrices.one_grasp is not an \(R, T\) matrix"):
        _result(matrices=bad)


def test_only_a_run_result_is_written(tmp_path):
    with pytest.raises(TypeError, match="RunResult"):
        write_result(tmp_path / "r.json", _result().to_dict())
    assert not (tmp_path / "r.json").exists()


def test_version_1_files_keep_reading():
    runs = collect_runs([V1])
    assert len(runs) == len(list(V1.glob("*.json")))
    for path, run in runs:
        assert isinstance(run, RunResult)
        content = json.loads(path.read_text())
        if content["format_version"] == 1:
            assert run.upgraded_from == 1
            assert run.matrices["class_accuracy"] == _tuples(content["matrices"]["class"])
            assert run.to_dict()["format_version"] == 2


def _tuples(matrix):
    return None if matrix is None else tuple(tuple(row) for row in matrix)


SCENARIO = {
    "type": "class-incremental",
    "task_labels": {"train": False, "test": False},
    "class_head": "seen",
    "tasks": {"T0": {"classes": [0]}, "T1": {"classes": [1]}},
}


def _point(samples, task, values):
    return {
        "samples": samples,
        "task": task,
        "accuracy": {"one_grasp": values, "ten_grasp": values},
    }


ANYTIME = {
    "eval_every": 4,
    "batch_size": 2,
    "points": [_point(4, 0, [0.5, None]), _point(8, 1, [0.25, 0.75])],
}


def test_scenario_anytime_and_reference_read_back_and_are_left_out_when_none(tmp_path):
    plain = write_result(tmp_path / "plain.json", _result())
    content = json.loads(plain.read_text())
    assert not {"scenario", "anytime", "reference"} & set(content)  # old files keep their bytes
    reference = {"one_grasp": [0.0, 0.1], "ten_grasp": [0.0, 0.0], "ten_grasp_any": [0.1, 0.2]}
    result = _result(scenario=SCENARIO, anytime=ANYTIME, reference=reference)
    back = read_result(write_result(tmp_path / "r.json", result))
    assert back == result
    assert back.scenario["tasks"]["T1"]["classes"] == (1,)
    assert back.anytime["points"][0]["accuracy"]["one_grasp"] == (0.5, None)


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(scenario=[1]), "scenario must be an object"),
        (dict(scenario={**SCENARIO, "type": 5}), "scenario.type must be a scenario name"),
        (dict(scenario={**SCENARIO, "type": "x" * 201}), "got a string of 201 characters"),
        (dict(scenario={**SCENARIO, "type": "../../up"}), "got a string$"),
        (dict(scenario={**SCENARIO, "type": "x" * 65}), "at most 64"),
        (dict(scenario={**SCENARIO, "class_head": "all of them"}), "scenario.class_head"),
        (dict(scenario={**SCENARIO, "task_labels": {"test": "no"}}), "scenario.task_labels"),
        (dict(scenario={**SCENARIO, "tasks": {"T0": {"classes": [-1]}}}), "scenario.tasks.T0"),
        (
            dict(scenario={**SCENARIO, "tasks": {f"T{i}": {} for i in range(10_001)}}),
            "at most 10000 tasks",
        ),
        (dict(anytime=[ANYTIME]), "anytime must be an object"),
        (dict(anytime={**ANYTIME, "eval_every": 0}), "anytime.eval_every must be a whole number"),
        (dict(anytime={**ANYTIME, "batch_size": True}), "anytime.batch_size"),
        (dict(anytime={**ANYTIME, "points": []}), "anytime.points must list 1 to 100000"),
        (
            dict(anytime={**ANYTIME, "points": [_point(4, 0, [0.5, None])] * 100_001}),
            "anytime.points must list 1 to 100000",
        ),
        (
            dict(
                anytime={**ANYTIME, "points": [_point(8, 1, [0.2, 0.7]), _point(4, 1, [0.5, 0.6])]}
            ),
            r"points\[1\]: samples and task must never decrease",
        ),
        (dict(anytime={**ANYTIME, "points": [_point(4, 2, [0.5, 0.5])]}), "task a position"),
        (
            dict(anytime={**ANYTIME, "points": [_point(4, 0, [0.5, 0.5])]}),
            r"points\[0\]: accuracy.one_grasp must list one value per task",
        ),
        (
            dict(anytime={**ANYTIME, "points": [_point(4, 1, [0.5, None])]}),
            "accuracies in \\[0, 1\\] for tasks 0..1",
        ),
        (dict(anytime={**ANYTIME, "points": [_point(4, 0, [1.5, None])]}), "accuracy.one_grasp"),
        (dict(reference={"one_grasp": [0.1]}), "reference.one_grasp must list 2 accuracies"),
        (dict(reference="none"), "reference must map metric names"),
    ],
)
def test_hostile_scenario_anytime_and_reference_are_one_line(tmp_path, changes, message):
    with pytest.raises(ResultError, match=message):
        _result(**changes)
    content = {**_result().to_dict(), **changes}
    write_json(tmp_path / "bad.json", content)
    with pytest.raises(ResultError, match=message) as caught:
        read_result(tmp_path / "bad.json")
    text = str(caught.value)
    assert text.startswith(str(tmp_path / "bad.json")) and "\n" not in text and len(text) < 400
