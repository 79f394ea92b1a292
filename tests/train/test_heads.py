"""Class heads per scenario (docs/scenarios.md, docs/training.md *Class heads*): the evaluation
core's allowed classes, the network's masked and per-task heads, and the trainer, ``predict`` +
``record`` and the Recorder scoring a class-incremental build the same way."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from jacquard_cl_gen import data
from jacquard_cl_gen.builder import build
from jacquard_cl_gen.cli import main
from jacquard_cl_gen.errors import ArgumentError
from jacquard_cl_gen.score import evaluation
from jacquard_cl_gen.score.recorder import Recorder

from tests.conftest import RECIPES

torch = pytest.importorskip("torch")

SEEN = {
    "class_head": "seen",
    "tasks": {"a": {"classes": [3]}, "b": {"classes": [0, 1]}, "c": {"classes": [4]}},
}


def test_allowed_classes_follow_the_class_head():
    order = ["a", "b", "c"]
    assert evaluation.allowed_classes(SEEN, order, 0, "c") == [3]
    assert evaluation.allowed_classes(SEEN, order, 1, "a") == [0, 1, 3]
    assert evaluation.allowed_classes(SEEN, order, 2, None) == [0, 1, 3, 4]
    per_task = {**SEEN, "class_head": "per-task"}
    assert evaluation.allowed_classes(per_task, order, 0, "b") == [0, 1]
    assert evaluation.allowed_classes(per_task, order, 2, None) == [0, 1, 3, 4]
    assert evaluation.allowed_classes({**SEEN, "class_head": "all"}, order, 0, "a") is None
    assert evaluation.allowed_classes(None, order, 0, "a") is None
    with pytest.raises(ArgumentError, match="row 3 is outside"):
        evaluation.allowed_classes(SEEN, order, 3, "a")


def test_the_class_prediction_is_the_argmax_among_the_allowed_classes():
    logits = np.array([[9.0, 1.0, 2.0, 0.0], [0.0, 3.0, 1.0, 8.0], [1.0, 1.0, 1.0, 1.0]])
    labels = [2, 1, 1]
    assert evaluation.restricted_class_accuracy(logits, labels) == 0.0
    # among {1, 2}: sample 0 -> 2, sample 1 -> 1, sample 2 ties -> 1 (the lowest allowed)
    assert evaluation.restricted_class_accuracy(logits, labels, [2, 1]) == 1.0
    assert evaluation.restricted_class_accuracy(logits, labels, [2]) == pytest.approx(1 / 3)
    with pytest.raises(ArgumentError, match="do not fit 4 class logits"):
        evaluation.restricted_class_accuracy(logits, labels, [4])


def test_masked_units_get_no_gradient_and_each_sample_its_own_head():
    from jacquard_cl_gen.train.model import MASK_VALUE, GraspNet

    torch.manual_seed(0)
    x = torch.randn(3, 4, 16, 16)
    net = GraspNet(n_classes=5).eval()
    net.set_active_classes([1, 3])
    logits = net(x)["logits"]
    assert torch.all(logits[:, [0, 2, 4]] == MASK_VALUE)
    torch.nn.functional.cross_entropy(logits, torch.tensor([1, 3, 1])).backward()
    grad = net.classifier.weight.grad
    assert torch.all(grad[[0, 2, 4]] == 0) and torch.any(grad[[1, 3]] != 0)

    heads = GraspNet(n_classes=5, task_heads=[[0], [1, 2]]).eval()
    assert "classifier.weight" not in heads.state_dict()
    both = heads(x, task=torch.tensor([0, 1, 1]))["logits"]
    assert both[0, 0] > MASK_VALUE and torch.all(both[0, 1:] == MASK_VALUE)
    assert torch.all(both[1:, [0, 3, 4]] == MASK_VALUE)
    with torch.no_grad():
        embedding = heads(x, return_features=True)["embedding"]
        expected = heads.classifiers[1](embedding)[1:, 1:3]
    assert torch.allclose(both[1:, 1:3], expected)


@pytest.fixture(scope="module")
def class_incremental(tiny_sample, tmp_path_factory):
    root = tmp_path_factory.mktemp("class-heads")
    built = build(
        RECIPES / "class-incremental.yaml",
        root / "ci",
        jacquard_root=tiny_sample,
        metadata=tiny_sample / "metadata.csv",
        workers=1,
    )
    return built.h5_path.parent


def _train(build_dir, out, *args):
    result = CliRunner().invoke(
        main,
        ["-q", "train", str(build_dir), "--quick", "--tasks", "3", "--threads", "1", "-o", str(out)]
        + list(args),
    )
    assert result.exit_code == 0, result.output
    return result


@pytest.mark.parametrize("method", ["finetune", "replay", "lwf"])
def test_class_incremental_runs_score_over_the_classes_seen_so_far(
    class_incremental, tmp_path, method
):
    _train(class_incremental, tmp_path, "--method", method)
    result = json.loads((tmp_path / f"{method}-order0.json").read_text())
    assert result["scenario"] == data.scenario(class_incremental)
    assert result["scenario"]["class_head"] == "seen"
    accuracy = np.array(result["matrices"]["class_accuracy"])
    # one category per task: after task 0 only its class may be named, so it is always right;
    # a task not trained yet has a class no prediction may name yet
    assert accuracy[0, 0] == 1.0
    assert np.all(accuracy[np.triu_indices(3, k=1)] == 0.0)
    assert "multi_head" not in result["config"]


def test_predict_record_and_the_recorder_give_the_trainer_s_class_matrix(
    class_incremental, tmp_path
):
    _train(class_incremental, tmp_path, "--method", "finetune", "--weights", "tasks")
    trained = json.loads((tmp_path / "finetune-order0.json").read_text())
    weights = [str(tmp_path / f"finetune-order0.after{i}.weights.pt") for i in range(3)]
    runner = CliRunner()
    done = runner.invoke(
        main, ["-q", "predict", str(class_incremental), *weights, "-o", str(tmp_path / "p.h5")]
    )
    assert done.exit_code == 0, done.output
    done = runner.invoke(
        main,
        ["-q", "record", str(class_incremental), str(tmp_path / "p.h5"), "--method", "finetune",
         "-o", str(tmp_path / "rec.json")],
    )  # fmt: skip
    assert done.exit_code == 0, done.output
    recorded = json.loads((tmp_path / "rec.json").read_text())
    assert recorded["matrices"] == trained["matrices"]
    assert recorded["scenario"] == trained["scenario"]

    # the Recorder, fed the stored logits of a model that always says "pencil" (label 4)
    recorder = Recorder(class_incremental, method="always-pencil", tasks=3, size=32)

    def predict(inputs):
        logits = np.zeros((len(inputs), 5), dtype=np.float32)
        logits[:, 4] = 1.0
        return np.zeros((len(inputs), 4, 32, 32), dtype=np.float32), logits

    for _ in range(3):
        recorder.after_task(predict)
    rows = recorder.result().matrices["class_accuracy"]
    # pencil is not among the first three categories: the argmax falls back to the lowest seen
    # class (airplane, label 0), right on task 0 only, in every row
    assert [list(r) for r in rows] == [[1.0, 0.0, 0.0]] * 3
    assert recorder.result().scenario["class_head"] == "seen"


def test_multi_head_runs_on_a_task_labelled_copy_and_is_refused_elsewhere(
    class_incremental, tiny_sample, tmp_path
):
    recipe = (RECIPES / "class-incremental.yaml").read_text()
    labelled = tmp_path / "labelled.yaml"
    labelled.write_text(
        recipe.replace("task_labels: {train: false, test: false}", "task_labels: true")
    )
    built = build(
        labelled,
        tmp_path / "b",
        jacquard_root=tiny_sample,
        metadata=tiny_sample / "metadata.csv",
        workers=1,
    )
    _train(built.h5_path.parent, tmp_path / "r", "--method", "replay", "--multi-head")
    result = json.loads((tmp_path / "r" / "replay-order0.json").read_text())
    assert result["config"]["multi_head"] is True
    assert result["scenario"]["class_head"] == "per-task"
    # each head knows one class, and the task id picks it: every class prediction is right
    assert result["matrices"]["class_accuracy"] == [[1.0] * 3] * 3

    refused = CliRunner().invoke(
        main,
        ["-q", "train", str(class_incremental), "--quick", "--method", "finetune",
         "--multi-head", "-o", str(tmp_path / "x")],
    )  # fmt: skip
    assert refused.exit_code != 0
    assert "--multi-head needs a build that gives task labels" in refused.output
    assert len(refused.output.strip().splitlines()) == 1
