"""jacquard_cl_gen.avalanche: stock Avalanche strategies train the reference GR-ConvNet on a build.

Runs where avalanche-lib is installed (``.ci/run`` makes a second virtual environment for it);
skipped elsewhere. Each listed strategy trains two tiny tasks unmodified, and the 1-GA, 10-GA
(both readings) and Ac matrices of the evaluation plugin equal what ``jcl-gen score`` gives for
the same model's predictions, written by the project's predictions writer.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("avalanche")
torch = pytest.importorskip("torch")

from click.testing import CliRunner  # noqa: E402
from torch.utils.data import DataLoader  # noqa: E402

from jacquard_cl_gen import data  # noqa: E402
from jacquard_cl_gen.avalanche import (  # noqa: E402
    GraspCriterion,
    GraspModel,
    GraspPlugin,
    GraspTarget,
    grasp_benchmark,
    grasp_evaluator,
    split_output,
    split_target,
    target_indices,
)
from jacquard_cl_gen.cli import main  # noqa: E402
from jacquard_cl_gen.torch_data import GraspDataset, collate  # noqa: E402
from jacquard_cl_gen.train.model import GraspNet  # noqa: E402

ORDER = ["T3", "T1"]  # two tasks, not in the recipe's order


@pytest.fixture(scope="module")
def h5(tiny_build) -> Path:
    return Path(tiny_build.h5_path)


#: every stock strategy of avalanche.training 0.6 that trains a fixed-architecture model, with
#: tiny hyper-parameters (24 training images a task, batches of 8), and whether it keeps a memory
STRATEGIES = {
    "Naive": ({}, False),
    "Replay": ({"mem_size": 6}, True),
    "EWC": ({"ewc_lambda": 10.0}, False),
    "LwF": ({"alpha": 1.0, "temperature": 2.0}, False),
    "AGEM": ({"patterns_per_exp": 4, "sample_size": 4}, True),
    "GEM": ({"patterns_per_exp": 4, "memory_strength": 0.5}, True),
    "SynapticIntelligence": ({"si_lambda": 1.0}, False),
    "Cumulative": ({}, True),
    "GDumb": ({"mem_size": 6}, True),
    "FromScratchTraining": ({}, False),
    "JointTraining": ({}, None),
    "MAS": ({"lambda_reg": 1.0, "alpha": 0.5}, False),
    "ER_ACE": ({"mem_size": 6, "batch_size_mem": 4}, True),
    "DER": ({"mem_size": 6, "batch_size_mem": 4, "alpha": 0.1, "beta": 0.5}, True),
    "MIR": ({"mem_size": 8, "subsample": 6, "batch_size_mem": 2}, True),
    "LFL": ({"lambda_e": 0.1}, False),
}


def _strategy(name, model, benchmark, evaluator, plugins=()):
    import avalanche.training

    common = dict(
        criterion=GraspCriterion(),
        train_mb_size=8,
        train_epochs=1,
        eval_mb_size=16,
        device="cpu",
        plugins=[GraspPlugin(benchmark), *plugins],
        evaluator=evaluator,
    )
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    extra, _ = STRATEGIES[name]
    return getattr(avalanche.training, name)(model=model, optimizer=optimizer, **extra, **common)


def _predictions(net, h5, order, size):
    """What ``jcl-gen predict`` writes for ``net``: per task, maps at the build's size, else the
    ten strongest rows decoded at ``size`` in the build's pixels, and the class logits."""
    from jacquard_cl_gen.grasp.decode import decode_batch
    from jacquard_cl_gen.grasp.metric import TEN_GRASP_K
    from jacquard_cl_gen.train.evaluate import decode_config_for, predict

    sets = {}
    for task_id in order:
        dataset = GraspDataset(h5, task_id, "test", size=size)
        maps, logits, _, _ = predict(net, dataset, collate, torch.device("cpu"), batch_size=16)
        arrays = {"sample_id": list(dataset.sample_ids), "class_logits": logits}
        if size == dataset.source_size:
            arrays.update(quality=maps[:, 0], cos=maps[:, 1], sin=maps[:, 2], width=maps[:, 3])
        else:
            rows = decode_batch(
                maps[:, 0],
                maps[:, 1],
                maps[:, 2],
                maps[:, 3],
                k=TEN_GRASP_K,
                config=decode_config_for(dataset),
            )
            scaled = []
            for r in rows:
                r = np.array(r, dtype=np.float64).reshape(-1, 5)
                r[:, [0, 1, 3, 4]] *= (
                    dataset.source_size / size
                )  # the build's pixels; angle unchanged
                scaled.append(r)
            arrays["grasps"] = scaled
        sets[task_id] = arrays
    return sets


def _score_cli(h5, predictions, out) -> dict:
    result = CliRunner().invoke(main, ["-q", "score", str(h5), str(predictions), "-o", str(out)])
    assert result.exit_code == 0, result.output
    return json.loads(Path(out).read_text())


@pytest.mark.parametrize("name", list(STRATEGIES))
def test_stock_strategy_writes_a_result_that_equals_jcl_gen_score(
    name, h5, tmp_path, quick_run, torch_one_thread
):
    """Each stock strategy, unmodified, on two tiny tasks of order 0 with ResultPlugin: the
    evaluator's matrices and the result file's equal jcl-gen score of the same model's
    predictions after each train call, and jcl-gen report puts the result beside the trainer's
    --quick baseline. JointTraining trains once on both tasks and gives a joint row."""
    from jacquard_cl_gen.avalanche import ResultPlugin
    from jacquard_cl_gen.score.predictions import write_predictions

    torch.manual_seed(0)
    order = data.orders(h5)[0][:2]  # the --quick baseline's tasks
    # Naive at the build's size (maps are scored); the others at 32 px (rows in the build's pixels)
    size = None if name == "Naive" else 32
    task_labels = name in ("LwF", "AGEM")  # Avalanche's task-balanced loaders, task-aware forward
    benchmark = grasp_benchmark(h5, order, size=size, task_labels=task_labels)
    info = benchmark.grasp_info
    net = GraspNet(n_classes=info.n_classes)
    evaluator = grasp_evaluator(benchmark, loggers=[])
    _, memory = STRATEGIES[name]
    recording = ResultPlugin(
        benchmark, tmp_path / "results" / f"{name}.json", label=f"{name} (Avalanche)", memory=memory
    )
    strategy = _strategy(name, GraspModel(net), benchmark, evaluator, [recording])
    joint = name == "JointTraining"
    after = []
    for experience in [benchmark.train_stream] if joint else benchmark.train_stream:
        assert recording.written is None
        strategy.train(experience)
        # GDumb trains a copy of its initial model: strategy.model, not net, is the one trained
        after.append(_predictions(strategy.model.model, h5, order, info.size))
    assert recording.written is not None, "no result file"
    predictions = write_predictions(tmp_path / "run.h5", after=after, order=order)
    scores = _score_cli(h5, predictions, tmp_path / "scores.json")
    result = json.loads(recording.written.read_text())
    metric = evaluator.grasp_metrics
    rows = 1 if joint else 2
    for ours, theirs in [
        ("one_grasp", "one_grasp"),
        ("ten_grasp", "ten_grasp"),
        ("ten_grasp_any", "ten_grasp_any"),
        ("class_accuracy", "class_accuracy"),
    ]:
        assert metric.matrix(ours) == scores["run"]["matrices"][theirs], ours
        assert result["matrices"][theirs] == scores["run"]["matrices"][theirs], theirs
    assert np.asarray(result["matrices"]["one_grasp"]).shape == (rows, 2)
    assert result["producer"] == "avalanche" and result["method"] == f"avalanche-{name.lower()}"
    assert result["tasks"] == order and result["size"] == info.size
    assert result["joint"] is joint and result["memory"] is memory
    assert result["config"]["strategy"] == name and result["epochs_per_task"] == 1
    valid = [r for r in metric.records if r["stream"] == "valid"]
    if joint:  # both tasks' validation sets, pooled as one
        assert [(r["task"], r["trained"]) for r in valid] == [(order[0], 1), (order[1], 1)]
        pooled = (valid[0]["one_grasp"] * 8 + valid[1]["one_grasp"] * 8) / 16
        assert result["validation"]["one_grasp"] == [pytest.approx(pooled)]
    else:
        assert [(r["task"], r["trained"]) for r in valid] == [(order[0], 1), (order[1], 2)]
        assert result["validation"]["one_grasp"] == [r["one_grasp"] for r in valid]
    baseline, _ = quick_run
    report = CliRunner().invoke(
        main,
        [
            "-q",
            "report",
            str(recording.written),
            str(baseline / "finetune-order0.json"),
            "-o",
            str(tmp_path / "report"),
        ],
    )
    assert report.exit_code == 0, report.output
    table = (tmp_path / "report" / "table1.md").read_text()
    assert f"{name} (Avalanche)" in table and "Fine-tuning" in table, table


def test_streams_follow_the_order_with_and_without_task_labels(h5):
    stored = data.orders(h5)[1]
    assert stored != data.tasks(h5)  # the recipe's seeded permutation
    for task_labels in (False, True):
        benchmark = grasp_benchmark(h5, 1, task_labels=task_labels)
        assert list(benchmark.grasp_info.order) == stored
        for stream, split in (
            ("train_stream", "train"),
            ("valid_stream", "val"),
            ("test_stream", "test"),
        ):
            experiences = list(getattr(benchmark, stream))
            assert len(experiences) == len(stored)
            for position, (experience, task_id) in enumerate(zip(experiences, stored)):
                expected = GraspDataset(h5, task_id, split)
                assert len(experience.dataset) == len(expected)
                assert list(experience.dataset.targets) == expected.targets
                label = position if task_labels else 0
                assert set(experience.dataset.targets_task_labels) == {label}
                assert experience.dataset[0][-1] == label
                if task_labels:
                    assert (
                        experience.task_labels == [position] and experience.task_label == position
                    )
                else:
                    assert not hasattr(experience, "task_labels")


@pytest.mark.parametrize("size", [None, 32])
def test_items_are_the_grasp_dataset_items_packed(h5, size):
    benchmark = grasp_benchmark(h5, ORDER, size=size, seed=3)
    plugin = GraspPlugin(benchmark)
    dataset = benchmark.train_stream[0].dataset
    reference = GraspDataset(h5, ORDER[0], "train", augment=True, size=size, seed=3)

    class Clock:  # what GraspPlugin reads of a strategy
        train_exp_epochs = 2

    plugin.before_training_epoch(type("Strategy", (), {"clock": Clock})())
    reference.set_epoch(2)
    side = reference.size
    for index in (0, len(dataset) - 1):
        x, target, task = dataset[index]  # the (x, y, t) of every stock strategy
        item = reference[index]
        maps, label = split_target(target[None], side)
        assert isinstance(target, GraspTarget) and target.shape == (2 + 4 * side * side,)
        assert torch.equal(x, item["input"]) and torch.equal(maps[0], item["maps"])
        assert int(label) == int(item["label"]) and task == 0
        assert target_indices(target[None]).tolist() == [index]


def test_batches_of_plain_and_avalanche_loaders_are_the_item_batches(h5):
    """Avalanche's plain DataLoader (no task labels: no collate_fn) and its own loaders see the
    same batches; the batch fetch through concatenations and subsets (a replay buffer) equals
    the items one by one."""
    from avalanche.benchmarks.utils.data_loader import TaskBalancedDataLoader

    benchmark = grasp_benchmark(h5, ORDER)
    first, second = (e.dataset for e in benchmark.train_stream)
    mixed = first.subset([3, 0, 1]).concat(second.subset([2, 4])).subset([4, 0, 3, 1])
    assert type(mixed).__name__ == "GraspAvalancheDataset"
    fetched = mixed.__getitems__(list(range(len(mixed))))
    one_by_one = [mixed[i] for i in range(len(mixed))]
    for a, b in zip(fetched, one_by_one):
        assert len(a) == len(b) == 3
        assert all(torch.equal(torch.as_tensor(u), torch.as_tensor(v)) for u, v in zip(a, b))
    plain = next(iter(DataLoader(mixed, batch_size=len(mixed))))
    balanced = next(iter(TaskBalancedDataLoader(mixed, batch_size=len(mixed))))
    assert [tuple(t.shape) for t in plain] == [tuple(t.shape) for t in balanced]
    assert torch.equal(plain[0], torch.stack([item[0] for item in one_by_one]))
    assert torch.equal(plain[1], torch.stack([item[1] for item in one_by_one]))


def _batches(loader, seed=0):
    torch.manual_seed(seed)
    return [[t.clone() for t in batch] for batch in loader]


@pytest.mark.parametrize("kind", ["task-balanced", "replay", "eval"])
def test_avalanche_loaders_fetch_whole_batches_once_batched(h5, kind, monkeypatch):
    """Avalanche's own loaders read through a plain ConcatDataset (item by item);
    batched_loader, which GraspPlugin applies, fetches each part's share at once and gives
    the same batches, draw for draw."""
    from avalanche.benchmarks.utils.data_loader import (
        ReplayDataLoader,
        SingleDatasetDataLoader,
        TaskBalancedDataLoader,
    )
    from jacquard_cl_gen.avalanche import benchmark as module
    from jacquard_cl_gen.avalanche.benchmark import batched_loader

    benchmark = grasp_benchmark(h5, ORDER, task_labels=True)
    current, earlier = benchmark.train_stream[1].dataset, benchmark.train_stream[0].dataset

    def make():
        if kind == "task-balanced":
            return TaskBalancedDataLoader(current, batch_size=5, shuffle=True)
        if kind == "replay":
            return ReplayDataLoader(
                current, earlier.subset([0, 2, 4, 6]), batch_size=5, batch_size_mem=3, shuffle=True
            )
        return SingleDatasetDataLoader(current.eval(), batch_size=5)

    sizes = []
    real_fetch = module._grasp_tuples
    monkeypatch.setattr(
        module, "_grasp_tuples", lambda leaves: sizes.append(len(leaves)) or real_fetch(leaves)
    )
    item_by_item = _batches(make())
    assert set(sizes) == {1}
    sizes.clear()
    loader = make()
    assert batched_loader(batched_loader(loader)) is loader
    batched = _batches(loader)
    assert max(sizes) > 1 and len(sizes) < sum(len(b[0]) for b in batched)
    assert len(batched) == len(item_by_item)
    for a, b in zip(batched, item_by_item):
        assert len(a) == len(b) == 3
        assert all(torch.equal(u, v) for u, v in zip(a, b))
    plain = DataLoader(current, batch_size=5)
    assert batched_loader(plain) is plain and "_make_pytorch_loader" not in vars(plain)


def test_default_collate_hands_on_a_batch_fetch_whole(h5):
    """The tuples of one batch fetch are slices of one input and one target tensor: torch's
    default_collate (Avalanche's) returns those tensors instead of stacked copies, equal to
    the stacks; tuples of other origins are stacked as before."""
    from torch.utils.data import default_collate

    experience = grasp_benchmark(h5, ORDER, task_labels=True).train_stream[1].dataset
    items = experience.__getitems__([4, 1, 7])
    batch = default_collate(items)
    assert isinstance(batch, list) and len(batch) == 3
    for column, values in zip(batch[:2], zip(*items)):
        assert column.data_ptr() == values[0].data_ptr()
        assert torch.equal(column, torch.stack(values))
    assert isinstance(batch[1], GraspTarget)
    assert target_indices(batch[1]).tolist() == [4, 1, 7] and batch[2].tolist() == [1, 1, 1]
    mixed = default_collate([items[0], items[2]])  # not one whole fetch: stacked
    assert mixed[1].data_ptr() != items[0][1].data_ptr()
    assert torch.equal(mixed[1], torch.stack([items[0][1], items[2][1]]))
    one = experience[4]
    assert all(torch.equal(torch.as_tensor(a), torch.as_tensor(b)) for a, b in zip(one, items[0]))


def test_grasp_plugin_batches_the_strategy_loaders(h5, torch_one_thread):
    from avalanche.benchmarks.utils.data_loader import MultiDatasetDataLoader
    from avalanche.core import SupervisedPlugin

    benchmark = grasp_benchmark(h5, ORDER, task_labels=True)
    seen = []

    class Spy(SupervisedPlugin):
        def after_training_epoch(self, strategy, **kwargs):
            seen.append(
                (
                    "train",
                    type(strategy.dataloader),
                    "_make_pytorch_loader" in vars(strategy.dataloader),
                )
            )

        def after_eval_exp(self, strategy, **kwargs):
            seen.append(
                (
                    "eval",
                    type(strategy.dataloader),
                    "_make_pytorch_loader" in vars(strategy.dataloader),
                )
            )

    evaluator = grasp_evaluator(benchmark, metrics=("one_grasp",), loggers=[])
    strategy = _strategy(
        "Replay", GraspModel(GraspNet(n_classes=5)), benchmark, evaluator, plugins=[Spy()]
    )
    for experience in benchmark.train_stream:
        strategy.train(experience)
    strategy.eval(benchmark.test_stream[:1])
    assert {phase for phase, _, _ in seen} == {"train", "eval"}
    assert all(issubclass(kind, MultiDatasetDataLoader) and patched for _, kind, patched in seen), (
        seen
    )


def test_criterion_is_the_trainer_loss(h5):
    from jacquard_cl_gen.train.loss import grasp_loss

    torch.manual_seed(0)
    net = GraspNet(n_classes=5).eval()
    batch = collate([GraspDataset(h5, "T0", "val")[i] for i in range(3)])
    with torch.no_grad():
        reference = grasp_loss(net(batch["input"]), batch["maps"], batch["label"], 0.5, 2.0)
        index = torch.arange(3, dtype=torch.float32)[:, None]
        target = torch.cat([batch["label"].float()[:, None], index, batch["maps"].flatten(1)], 1)
        packed = GraspModel(net)(batch["input"])
        assert torch.equal(split_output(packed, 64)["maps"], net(batch["input"])["maps"])
        assert torch.equal(GraspCriterion(0.5, 2.0)(packed, target), reference)


def test_validation_stream_is_scored_and_train_stream_is_not(h5, torch_one_thread):
    benchmark = grasp_benchmark(h5, ORDER)
    evaluator = grasp_evaluator(benchmark, metrics=("one_grasp",), loggers=[])
    strategy = _strategy("Naive", GraspModel(GraspNet(n_classes=5)), benchmark, evaluator)
    strategy.eval(benchmark.valid_stream[:1])
    strategy.eval(benchmark.train_stream[:1])
    records = evaluator.grasp_metrics.records
    assert [(r["stream"], r["task"], r["trained"]) for r in records] == [("valid", ORDER[0], 0)]
    names = [k for k in evaluator.get_all_metrics() if k.startswith("1-GA")]
    assert names == ["1-GA_Exp/eval_phase/valid_stream/Exp000"]  # no task labels: no Task part


def test_unknown_metric_or_decode_preset_fail_at_once(h5):
    benchmark = grasp_benchmark(h5, ORDER)
    with pytest.raises(ValueError, match="unknown grasp metric 'iou'"):
        grasp_evaluator(benchmark, metrics=("iou",))
    with pytest.raises(ValueError, match="unknown decode preset 'fast'"):
        grasp_evaluator(benchmark, decode="fast")


def test_result_plugin_refuses_experiences_out_of_order(h5, tmp_path, torch_one_thread):
    from jacquard_cl_gen.avalanche import ResultPlugin

    benchmark = grasp_benchmark(h5, ORDER)
    recording = ResultPlugin(benchmark, tmp_path / "run.json")
    strategy = _strategy(
        "Naive",
        GraspModel(GraspNet(n_classes=5)),
        benchmark,
        grasp_evaluator(benchmark, loggers=[]),
        [recording],
    )
    with pytest.raises(RuntimeError, match="expected train experience 0"):
        strategy.train(benchmark.train_stream[1])
    assert not (tmp_path / "run.json").exists()


def test_result_plugin_refuses_a_stream_in_one_train_call(h5, tmp_path, torch_one_thread):
    """It evaluates after each train call: two experiences in one call would leave the first
    unrecorded, so the second is refused at once, and no file is written."""
    from jacquard_cl_gen.avalanche import ResultPlugin

    benchmark = grasp_benchmark(h5, ORDER, size=32)
    recording = ResultPlugin(benchmark, tmp_path / "run.json")
    strategy = _strategy(
        "Naive",
        GraspModel(GraspNet(n_classes=5)),
        benchmark,
        grasp_evaluator(benchmark, loggers=[]),
        [recording],
    )
    with pytest.raises(RuntimeError, match="one experience per strategy.train call"):
        strategy.train(benchmark.train_stream)
    assert not (tmp_path / "run.json").exists()


def test_packed_target_reads_as_labels_to_classifier_code():
    """What DER, ER_ACE and MIR do with mb_y: F.cross_entropy is the grasp loss, unique and
    one_hot see the class labels; rows, batches and concatenations stay targets."""
    import torch.nn.functional as F

    from jacquard_cl_gen.avalanche.packing import empty_targets, packed_grasp_loss

    torch.manual_seed(0)
    size = 4
    target = empty_targets(3, size)
    target[:, 0] = torch.tensor([3.0, 1.0, 3.0])
    target[:, 1] = torch.tensor([5.0, 0.0, 2.0])
    target[:, 2:] = torch.rand(3, 4 * size * size)
    output = torch.randn(3, 5 + 4 * size * size)
    assert torch.unique(target).tolist() == [1, 3] and target.unique().tolist() == [1, 3]
    assert F.one_hot(target, num_classes=6).argmax(1).tolist() == [3, 1, 3]
    assert target_indices(target).tolist() == [5, 0, 2]
    maps, labels = split_target(target, size)
    reference = GraspCriterion()(output, target)
    assert torch.equal(F.cross_entropy(output, target), reference)
    by_hand = torch.nn.functional.smooth_l1_loss(split_output(output, size)["maps"], maps)
    by_hand = 4 * by_hand + F.cross_entropy(output[:, :5], labels)
    assert float(reference) == pytest.approx(float(by_hand))
    each = F.cross_entropy(output, target, reduction="none")
    assert each.shape == (3,) and float(each.mean()) == pytest.approx(float(reference))
    assert torch.equal(each, packed_grasp_loss(output, target, reduction="none"))
    for kept in (target[1], target[1:], torch.cat([target, target]), torch.stack([target[0]])):
        assert isinstance(kept, GraspTarget)
    for plain in (target[:, 0], target * 2, target.sum(), reference):
        assert not isinstance(plain, GraspTarget)
    with pytest.raises(ValueError, match="not a label, an index and 4 square maps"):
        GraspCriterion()(output, target[:, :-1])


def test_grasp_model_features_are_the_last_residual_block():
    """LFL's get_features: GraspNet's res5 features flattened (an Avalanche BaseModel)."""
    from avalanche.models.base_model import BaseModel

    torch.manual_seed(0)
    net = GraspNet(n_classes=5).eval()
    model = GraspModel(net)
    x = torch.randn(2, 4, 32, 32)
    with torch.no_grad():
        features = model.get_features(x)
        expected = net(x, return_features=True)["features"][5]
    assert isinstance(model, BaseModel) and features.shape == (2, 128 * 8 * 8)
    assert torch.equal(features, expected.flatten(1))


def test_evaluator_logs_to_the_terminal_by_default(h5, torch_one_thread, capfd):
    """grasp_evaluator(benchmark) logs with Avalanche's InteractiveLogger (no 'No loggers
    specified' warning); loggers=[] logs nothing."""
    import warnings

    from avalanche.logging import InteractiveLogger

    benchmark = grasp_benchmark(h5, ORDER, size=32)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        evaluator = grasp_evaluator(benchmark, metrics=("one_grasp",))
    assert [type(logger) for logger in evaluator.loggers] == [InteractiveLogger]
    strategy = _strategy("Naive", GraspModel(GraspNet(n_classes=5)), benchmark, evaluator)
    capfd.readouterr()
    strategy.eval(benchmark.valid_stream[:1])
    logged = capfd.readouterr().out
    score = evaluator.grasp_metrics.records[-1]["one_grasp"]
    assert f"1-GA_Exp/eval_phase/valid_stream/Exp000 = {score:.4f}" in logged, logged
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # none asked for: no "No loggers" warning
        quiet = grasp_evaluator(benchmark, metrics=("one_grasp",), loggers=[])
    assert quiet.loggers == []
    strategy = _strategy("Naive", GraspModel(GraspNet(n_classes=5)), benchmark, quiet)
    capfd.readouterr()
    strategy.eval(benchmark.valid_stream[:1])
    assert "1-GA" not in capfd.readouterr().out


@pytest.mark.parametrize("size", [None, 32])
def test_evaluator_scores_an_oracle_as_score_predictions_does(h5, size, tmp_path):
    """A model that outputs each test image's own ground-truth maps (and its class as one-hot
    logits): the evaluator's 1-GA, 10-GA, 10-GA-any and Ac per task are score_predictions' of
    the same maps (at the build's size) or of their decoded rows (at 32 px), and far from 0."""
    from jacquard_cl_gen.score import score_predictions, write_predictions

    benchmark = grasp_benchmark(h5, ORDER, size=size)
    info = benchmark.grasp_info
    outputs = []
    for task_id in ORDER:
        dataset = GraspDataset(h5, task_id, "test", size=size)
        for batch in DataLoader(dataset, batch_size=16, collate_fn=collate):
            logits = torch.nn.functional.one_hot(batch["label"], info.n_classes).float()
            outputs.append(torch.cat([logits, batch["maps"].flatten(1)], 1))

    class Oracle(torch.nn.Module):  # the eval loaders keep the split's order
        def __init__(self):
            super().__init__()
            self.weight = torch.nn.Parameter(torch.zeros(1))
            self.calls = 0

        def forward(self, x):
            self.calls += 1
            return outputs[self.calls - 1] + 0 * self.weight

    class Net(torch.nn.Module):  # what _predictions runs: the same outputs, unpacked
        def __init__(self):
            super().__init__()
            self.calls = 0

        def forward(self, x):
            self.calls += 1
            return split_output(outputs[self.calls - 1], info.size)

    evaluator = grasp_evaluator(benchmark, loggers=[])
    strategy = _strategy("Naive", Oracle(), benchmark, evaluator)
    strategy.eval(benchmark.test_stream)
    records = {r["task"]: r for r in evaluator.grasp_metrics.records}
    sets = _predictions(Net().eval(), h5, ORDER, info.size)
    scores = score_predictions(h5, write_predictions(tmp_path / "oracle.h5", sets))["tasks"]
    for task_id in ORDER:
        ours, theirs = records[task_id], scores[task_id]
        assert ours["one_grasp"] == theirs["one_grasp"] and ours["one_grasp"] > 0.5, task_id
        assert ours["ten_grasp"] == theirs["ten_grasp"], task_id
        assert ours["ten_grasp_any"] == theirs["ten_grasp_any"], task_id
        assert ours["class_accuracy"] == theirs["class_accuracy"] == 1.0, task_id
