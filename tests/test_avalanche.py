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
from jacquard_cl_gen.avalanche import (
    GraspCriterion,
    GraspModel,
    GraspPlugin,
    grasp_benchmark,  # noqa: E402
    grasp_evaluator,
    split_output,
    split_target,
)
from jacquard_cl_gen.cli import main  # noqa: E402
from jacquard_cl_gen.torch import GraspDataset, collate  # noqa: E402
from jacquard_cl_gen.train.model import GraspNet  # noqa: E402

ORDER = ["T3", "T1"]  # two tasks, not in the recipe's order


@pytest.fixture(scope="module")
def h5(tiny_build) -> Path:
    return Path(tiny_build.h5_path)


def _strategy(name, model, benchmark, evaluator, plugins=()):
    from avalanche.training import AGEM, EWC, LwF, Naive, Replay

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
    extra = {
        "Naive": {},
        "Replay": {"mem_size": 6},
        "EWC": {"ewc_lambda": 10.0},
        "LwF": {"alpha": 1.0, "temperature": 2.0},
        "AGEM": {"patterns_per_exp": 4, "sample_size": 4},
    }[name]
    return {"Naive": Naive, "Replay": Replay, "EWC": EWC, "LwF": LwF, "AGEM": AGEM}[name](
        model=model, optimizer=optimizer, **extra, **common
    )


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


@pytest.mark.parametrize("name", ["Naive", "Replay", "EWC", "LwF", "AGEM"])
def test_stock_strategy_trains_and_its_matrices_equal_jcl_gen_score(
    name, h5, tmp_path, torch_one_thread
):
    """Stock strategy, two tasks, evaluated by ResultPlugin after each: the evaluator's matrices
    and the result file's equal jcl-gen score of the same model's predictions."""
    from jacquard_cl_gen.avalanche import ResultPlugin
    from jacquard_cl_gen.score.predictions import write_predictions

    torch.manual_seed(0)
    # Naive at the build's size (maps are scored); the others at 32 px (rows in the build's pixels), 4x cheaper
    size = None if name == "Naive" else 32
    task_labels = name in (
        "LwF",
        "AGEM",
    )  # Avalanche's task-balanced loaders and task-aware forward
    benchmark = grasp_benchmark(h5, ORDER, size=size, task_labels=task_labels)
    info = benchmark.grasp_info
    net = GraspNet(n_classes=info.n_classes)
    evaluator = grasp_evaluator(benchmark, loggers=[])
    recording = ResultPlugin(
        benchmark, tmp_path / "results" / f"{name}.json", memory=name in ("Replay", "AGEM")
    )
    strategy = _strategy(name, GraspModel(net), benchmark, evaluator, [recording])
    after = []
    for experience in benchmark.train_stream:
        strategy.train(experience)
        after.append(_predictions(net, h5, ORDER, info.size))
    predictions = write_predictions(tmp_path / "run.h5", after=after, order=ORDER)
    scores = _score_cli(h5, predictions, tmp_path / "scores.json")
    result = json.loads(recording.written.read_text())
    metric = evaluator.grasp_metrics
    for ours, theirs in [
        ("one_grasp", "one_grasp"),
        ("ten_grasp", "ten_grasp"),
        ("ten_grasp_any", "ten_grasp_any"),
        ("class_accuracy", "class_accuracy"),
    ]:
        assert metric.matrix(ours) == scores["run"]["matrices"][theirs], ours
        assert result["matrices"][theirs] == scores["run"]["matrices"][theirs], theirs
    assert np.asarray(metric.matrix()).shape == (2, 2)
    assert result["producer"] == "avalanche" and result["method"] == f"avalanche-{name.lower()}"
    assert result["tasks"] == ORDER and result["size"] == info.size
    assert result["config"]["strategy"] == name and result["epochs_per_task"] == 1
    valid = [r for r in metric.records if r["stream"] == "valid"]
    assert [(r["task"], r["trained"]) for r in valid] == [(ORDER[0], 1), (ORDER[1], 2)]
    assert result["validation"]["one_grasp"] == [r["one_grasp"] for r in valid]
    if name == "Naive":  # report reads it as it reads the trainer's
        report = CliRunner().invoke(
            main, ["-q", "report", str(recording.written), "-o", str(tmp_path / "report")]
        )
        assert report.exit_code == 0, report.output
        assert "avalanche-naive" in (tmp_path / "report" / "table1.md").read_text()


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
        x, target, position, task = dataset[index]
        item = reference[index]
        maps, label = split_target(target[None], side)
        assert torch.equal(x, item["input"]) and torch.equal(maps[0], item["maps"])
        assert int(label) == int(item["label"]) and position == index and task == 0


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
        assert len(a) == len(b) == 4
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
        assert len(a) == len(b) == 4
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
    assert isinstance(batch, list) and len(batch) == 4
    for column, values in zip(batch[:2], zip(*items)):
        assert column.data_ptr() == values[0].data_ptr()
        assert torch.equal(column, torch.stack(values))
    assert batch[2].tolist() == [4, 1, 7] and batch[3].tolist() == [1, 1, 1]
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
        target = torch.cat([batch["label"].float()[:, None], batch["maps"].flatten(1)], 1)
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
