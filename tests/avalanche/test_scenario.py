"""The Avalanche benchmark of a scenario build (issue 31): each experience's classes and task
labels are those the recipe gives, as on Avalanche's own class- and task-incremental benchmarks,
and stock ``Naive`` and ``Replay`` train on every experience of the class-incremental build.

Runs where avalanche-lib is installed (``.ci/run`` makes a second virtual environment for it);
skipped elsewhere.
"""

from __future__ import annotations

import json

import numpy as np

import pytest
import yaml

pytest.importorskip("avalanche")
torch = pytest.importorskip("torch")

from avalanche.core import SupervisedPlugin  # noqa: E402
from avalanche.models import IncrementalClassifier, MultiHeadClassifier  # noqa: E402
from avalanche.models.dynamic_modules import avalanche_model_adaptation  # noqa: E402

from jacquard_cl_gen import data  # noqa: E402
from jacquard_cl_gen.avalanche import (  # noqa: E402
    GraspCriterion,
    GraspModel,
    GraspPlugin,
    ResultPlugin,
    grasp_benchmark,
    grasp_evaluator,
)
from jacquard_cl_gen.avalanche.packing import target_labels  # noqa: E402
from jacquard_cl_gen.builder import build  # noqa: E402
from jacquard_cl_gen.errors import ArgumentError  # noqa: E402
from jacquard_cl_gen.train.model import GraspNet  # noqa: E402

from tests.conftest import RECIPES  # noqa: E402

CLASS_RECIPE = RECIPES / "class-incremental.yaml"
UNLABELLED = "task_labels: {train: false, test: false}"
STREAMS = ("train_stream", "valid_stream", "test_stream")


def _recipe_classes() -> list:
    """Each task's class labels as the recipe says: its categories' positions in the
    recipe's category list (label order), in the recipe's task order."""
    recipe = yaml.safe_load(CLASS_RECIPE.read_text())
    names = [c["name"] for c in recipe["categories"]]
    return [sorted(names.index(n) for n in t["scenes"]["categories"]) for t in recipe["tasks"]]


def _build_copy(sample, folder, task_labels: str):
    """The class-incremental recipe with ``scenario.task_labels`` replaced, built in
    ``folder``; returns the build folder."""
    text = CLASS_RECIPE.read_text()
    assert UNLABELLED in text
    folder.mkdir()
    recipe = folder / "recipe.yaml"
    recipe.write_text(text.replace(UNLABELLED, f"task_labels: {task_labels}"))
    out = folder / "out"
    build(recipe, out, jacquard_root=sample, metadata=sample / "metadata.csv", workers=1)
    return out


@pytest.fixture(scope="module")
def builds(tiny_sample, tmp_path_factory) -> dict:
    """``jcl-gen build class-incremental --sample tiny`` and two copies whose scenario gives
    task labels (at training and test; at training only): ``{name: build folder}``."""
    root = tmp_path_factory.mktemp("avalanche-scenarios")
    return {
        "class": _build_copy(tiny_sample, root / "class", UNLABELLED.split(": ", 1)[1]),
        "labelled": _build_copy(tiny_sample, root / "labelled", "true"),
        "train-only": _build_copy(tiny_sample, root / "train-only", "{train: true, test: false}"),
    }


def test_experiences_hold_the_recipes_classes_without_task_labels(builds):
    classes = _recipe_classes()
    assert classes == [[0], [1], [2], [3], [4]]  # one category per task, in label order
    benchmark = grasp_benchmark(builds["class"], size=32)
    info = benchmark.grasp_info
    assert info.task_classes == tuple(tuple(c) for c in classes)
    assert info.class_head == "seen" and info.scenario["type"] == "class-incremental"
    assert not info.task_labels and not info.test_task_labels
    for stream in STREAMS:
        experiences = list(getattr(benchmark, stream))
        assert len(experiences) == 5
        for position, experience in enumerate(experiences):
            own = classes[position]
            before = sorted({c for earlier in classes[:position] for c in earlier})
            later = sorted({c for after in classes[position + 1 :] for c in after})
            assert experience.classes_in_this_experience == own, (stream, position)
            assert experience.previous_classes == before
            assert experience.classes_seen_so_far == sorted(set(own) | set(before))
            assert experience.future_classes == later
            assert set(experience.dataset.targets) <= set(own)
            # no task id: items carry 0 and the experience is not task-aware
            assert not hasattr(experience, "task_labels")
            assert set(experience.dataset.targets_task_labels) == {0}
            assert experience.dataset[0][-1] == 0


def test_the_classes_follow_the_training_order(builds):
    benchmark = grasp_benchmark(builds["class"], ["pencil", "airplane", "bowl"], size=32)
    assert benchmark.grasp_info.task_classes == ((4,), (0,), (2,))
    second = benchmark.test_stream[1]
    assert second.classes_in_this_experience == [0] and second.previous_classes == [4]
    assert second.classes_seen_so_far == [0, 4] and second.future_classes == [2]


def test_a_task_labelled_copy_gives_task_labels_0_to_T_minus_1(builds):
    benchmark = grasp_benchmark(builds["labelled"], size=32)
    assert benchmark.grasp_info.task_labels and benchmark.grasp_info.test_task_labels
    assert benchmark.grasp_info.class_head == "per-task"
    for stream in STREAMS:
        for position, experience in enumerate(getattr(benchmark, stream)):
            assert experience.task_labels == [position] and experience.task_label == position
            assert set(experience.dataset.targets_task_labels) == {position}
            assert experience.dataset[0][-1] == position
            assert experience.classes_in_this_experience == _recipe_classes()[position]


def test_task_labels_at_training_only_label_the_training_stream(builds):
    benchmark = grasp_benchmark(builds["train-only"], size=32)
    assert benchmark.grasp_info.task_labels and not benchmark.grasp_info.test_task_labels
    for position, experience in enumerate(benchmark.train_stream):
        assert experience.task_labels == [position]
    for stream in ("valid_stream", "test_stream"):
        for experience in getattr(benchmark, stream):
            assert not hasattr(experience, "task_labels")
            assert set(experience.dataset.targets_task_labels) == {0}


def test_an_explicit_task_labels_flag_must_agree_with_the_scenario(builds):
    for name, agrees, contradicts in (("class", False, True), ("labelled", True, False)):
        agreed = grasp_benchmark(builds[name], task_labels=agrees, size=32)
        assert hasattr(agreed.train_stream[1], "task_labels") is agrees
        with pytest.raises(ArgumentError) as refused:
            grasp_benchmark(builds[name], task_labels=contradicts)
        message = str(refused.value)
        assert "\n" not in message
        assert f"task_labels={contradicts} contradicts the build's scenario" in message
        assert f"task labels at training {'yes' if agrees else 'no'}" in message
    with pytest.raises(ArgumentError, match="task_labels must be True, False or None"):
        grasp_benchmark(builds["class"], task_labels="yes")
    with pytest.raises(ArgumentError, match="contradicts"):  # train yes, test no: neither bool
        grasp_benchmark(builds["train-only"], task_labels=True)


def test_the_domain_incremental_build_holds_every_class_in_every_experience(tiny_build):
    folder = tiny_build.h5_path.parent
    labels = list(range(len(data.info(folder).classes)))
    for task_labels in (None, True):  # True: the override a build without scenario allows
        benchmark = grasp_benchmark(folder, ["T3", "T1", "T0"], task_labels=task_labels)
        info = benchmark.grasp_info
        assert info.scenario is None and info.class_head == "all"
        assert info.task_classes == (tuple(labels),) * 3
        for stream in STREAMS:
            for position, experience in enumerate(getattr(benchmark, stream)):
                assert experience.classes_in_this_experience == labels
                assert experience.previous_classes == ([] if position == 0 else labels)
                assert experience.classes_seen_so_far == labels
                assert experience.future_classes == []
                assert hasattr(experience, "task_labels") is bool(task_labels)


def test_stock_dynamic_heads_grow_with_the_experiences_classes(builds):
    """Avalanche's own IncrementalClassifier and MultiHeadClassifier adapt to the experiences
    as on its class- and task-incremental benchmarks: one unit more per new class; one head
    per task label, each with its task's class active."""
    benchmark = grasp_benchmark(builds["class"], size=32)
    head = IncrementalClassifier(8, initial_out_features=1)
    grown = []
    for experience in benchmark.train_stream:
        avalanche_model_adaptation(head, experience)
        grown.append((head.classifier.out_features, torch.nonzero(head.active_units).view(-1)))
    assert [units for units, _ in grown] == [1, 2, 3, 4, 5]
    assert [active.tolist() for _, active in grown] == [[0], [0, 1], [0, 1, 2], [0, 1, 2, 3]] + [
        [0, 1, 2, 3, 4]
    ]
    heads = MultiHeadClassifier(8, initial_out_features=1)
    for experience in grasp_benchmark(builds["labelled"], size=32).train_stream:
        avalanche_model_adaptation(heads, experience)
    assert heads.active_units == {t: classes for t, classes in enumerate(_recipe_classes())}


class Batches(SupervisedPlugin):
    """Notes, per training iteration, the experience, the batch's class labels and task labels."""

    def __init__(self):
        super().__init__()
        self.seen = []

    def after_training_iteration(self, strategy, **kwargs):
        labels = target_labels(strategy.mb_y).tolist()
        tasks = strategy.mb_task_id.tolist()
        self.seen.append((strategy.experience.current_experience, labels, tasks))


def _train(name, benchmark, tmp_path, extra):
    import avalanche.training

    torch.manual_seed(0)
    model = GraspModel(GraspNet(n_classes=benchmark.grasp_info.n_classes))
    batches = Batches()
    recording = ResultPlugin(benchmark, tmp_path / f"{name}.json", memory=name == "Replay")
    strategy = getattr(avalanche.training, name)(
        model=model,
        optimizer=torch.optim.Adam(model.parameters(), lr=1e-3),
        criterion=GraspCriterion(),
        train_mb_size=4,
        train_epochs=1,
        eval_mb_size=8,
        device="cpu",
        plugins=[GraspPlugin(benchmark), batches, recording],
        evaluator=grasp_evaluator(benchmark, loggers=[]),
        **extra,
    )
    for experience in benchmark.train_stream:
        strategy.train(experience)
    return batches.seen, json.loads(recording.written.read_text())


@pytest.mark.parametrize("name, extra", [("Naive", {}), ("Replay", {"mem_size": 10})])
def test_stock_naive_and_replay_train_on_every_experience(
    name, extra, builds, tmp_path, torch_one_thread
):
    """Naive sees only each experience's own class; Replay's batches bring back the earlier
    classes from its buffer from the second experience on. Both end with the result file."""
    benchmark = grasp_benchmark(builds["class"], size=32)
    seen, result = _train(name, benchmark, tmp_path, extra)
    order = list(benchmark.grasp_info.order)
    for position, experience in enumerate(benchmark.train_stream):
        steps = [(labels, tasks) for exp, labels, tasks in seen if exp == position]
        assert len(steps) >= 2, (position, seen)  # 6 training images in batches of 4
        labels = {label for batch, _ in steps for label in batch}
        assert all(set(tasks) == {0} for _, tasks in steps)
        own = set(experience.classes_in_this_experience)
        if name == "Naive" or position == 0:
            assert labels == own
        else:
            assert own < labels <= set(experience.classes_seen_so_far)
    assert result["tasks"] == order and result["producer"] == "avalanche"
    assert [len(row) for row in result["matrices"]["one_grasp"]] == [5] * 5


def test_stock_naive_trains_task_aware_on_the_task_labelled_copy(
    builds, tmp_path, torch_one_thread
):
    benchmark = grasp_benchmark(builds["labelled"], size=32)
    seen, result = _train("Naive", benchmark, tmp_path, {})
    for position in range(5):
        steps = [(labels, tasks) for exp, labels, tasks in seen if exp == position]
        assert steps and all(set(tasks) == {position} for _, tasks in steps)
        assert {label for labels, _ in steps for label in labels} == set(
            _recipe_classes()[position]
        )
    assert result["config"]["task_labels"] is True


class FavoursLastClass(torch.nn.Module):
    """Flat maps, and class logits that know every test image's label (1) but favour the
    class the order brings last (2): its class accuracy tells which classes were allowed."""

    def __init__(self, folder, order, size):
        from jacquard_cl_gen.torch_data import GraspDataset

        super().__init__()
        self.size, self.labels = size, {}
        self.last = data.task_classes(folder, order[-1])[0]
        self.count = len(data.classes(folder))
        for task in order:
            for split in ("val", "test"):
                dataset = GraspDataset(folder, task, split, size=size)
                for n in range(len(dataset)):
                    self.labels[dataset[n]["input"].numpy().tobytes()] = int(dataset.labels[n])
                dataset.close()
        self.unused = torch.nn.Parameter(torch.zeros(()))  # something for the optimizer

    def logits(self, inputs: np.ndarray) -> np.ndarray:
        out = np.zeros((len(inputs), self.count), dtype=np.float32)
        out[:, self.last] = 2.0
        for b, image in enumerate(inputs):
            if image.tobytes() in self.labels:  # training inputs are augmented: not known
                out[b, self.labels[image.tobytes()]] += 1.0
        return out

    def forward(self, x):
        logits = torch.from_numpy(self.logits(x.detach().numpy()))
        maps = torch.zeros(len(x), 4 * self.size * self.size)
        return torch.cat([logits, maps], dim=1) + 0.0 * self.unused


@pytest.mark.parametrize("name, head", [("class", "seen"), ("labelled", "per-task")])
def test_class_accuracy_follows_the_class_head_as_the_recorder_scores_it(
    name, head, builds, torch_one_thread
):
    """After training experience i, the class prediction is the argmax among the classes of
    experiences 0..i (seen head) or the tested task's own (per-task head), as the Recorder
    scores the same cell: the last class of the order wins only once it is allowed."""
    from avalanche.training import Naive

    from jacquard_cl_gen.score.recorder import Recorder

    benchmark = grasp_benchmark(builds[name], size=32, augment=False)
    order = list(benchmark.grasp_info.order)
    assert benchmark.grasp_info.class_head == head
    model = FavoursLastClass(builds[name], order, 32)
    evaluator = grasp_evaluator(benchmark, loggers=[])
    strategy = Naive(
        model=model,
        optimizer=torch.optim.SGD(model.parameters(), lr=0.0),
        criterion=GraspCriterion(),
        train_mb_size=6,
        eval_mb_size=8,
        device="cpu",
        plugins=[GraspPlugin(benchmark)],
        evaluator=evaluator,
    )
    for experience in benchmark.train_stream:
        strategy.train(experience)
        strategy.eval(benchmark.test_stream)
    ours = evaluator.grasp_metrics.matrix("class_accuracy")
    recorder = Recorder(builds[name], method="favours-last", order=order, size=32)
    theirs = [
        [
            recorder.evaluate(lambda x: (np.zeros((len(x), 4, 32, 32)), model.logits(x)), t, row=i)[
                "class_accuracy"
            ]
            for t in order
        ]
        for i in range(len(order))
    ]
    recorder.close()
    assert ours == theirs
    if head == "seen":  # task j is right once its class is allowed, until the last class is
        expected = [[1.0 if j <= i < 4 or j == i == 4 else 0.0 for j in range(5)] for i in range(5)]
    else:  # the task's own class only: always right
        expected = [[1.0] * 5 for _ in range(5)]
    assert ours == expected
