"""The Avalanche benchmark's cost over the plain PyTorch path, in one process.

(Not named ``avalanche.py``: run as a script, that name would shadow the avalanche package.)

1. **Training stream, samples/s**: a task's training experience read by each loader a stock
   strategy reads it with: the plain ``DataLoader`` (no task labels: default collate,
   shuffled), the ``TaskBalancedDataLoader`` (task labels), Replay's ``ReplayDataLoader``
   (the experience plus a buffer: the order's first task) and the evaluation loader, each as
   Avalanche makes it and as :class:`~jacquard_cl_gen.avalanche.GraspPlugin` leaves it
   (``batched_loader``: whole batches fetched at once), against ``DataLoader(GraspDataset,
   collate_fn=collate)`` on the same augmented split, same batch size and epochs.
2. **Evaluation**: what :class:`~jacquard_cl_gen.avalanche.GraspMetrics` adds to a stock
   strategy's ``eval`` of the test stream (the eval with the metric minus the eval without it;
   the network is replaced by a stand-in that returns the ground-truth maps, so that the
   decoder sees real peaks), against ``score_predictions`` of a predictions file holding the
   same maps (what ``jcl-gen score`` does, file reading included).

The issue allows 10 % overhead: the ratios printed are Avalanche / baseline (samples/s:
higher is better; time: lower is better).

    python benchmarks/avalanche_speed.py                       # tiny recipe built at 224 px
    python benchmarks/avalanche_speed.py --build out/ --task T5
"""

from __future__ import annotations

import argparse
import importlib.util
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from jacquard_cl_gen import data
from jacquard_cl_gen.torch_data import GraspDataset, collate


def _loader_module():
    spec = importlib.util.spec_from_file_location(
        "loader_benchmark", Path(__file__).with_name("loader.py")
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def samples_per_second(make_loader, set_epoch, epochs: int) -> float:
    """Samples/s over ``epochs`` passes (each pass a new augmentation) of one loader, made once
    as a strategy makes its loader once per experience."""
    count, started = 0, time.perf_counter()
    loader = make_loader()
    for epoch in range(epochs):
        set_epoch(epoch)
        for batch in loader:
            count += len(batch[0] if isinstance(batch, (list, tuple)) else batch["input"])
    return count / (time.perf_counter() - started)


def best_rates(runs: dict, epochs: int, repeats: int) -> dict:
    """Best samples/s of each ``name: (make_loader, set_epoch)`` over ``repeats`` rounds; each
    round runs every loader once, in turn, so that a slow spell of the machine hits them all."""
    best = dict.fromkeys(runs, 0.0)
    for _ in range(repeats):
        for name, (make, set_epoch) in runs.items():
            best[name] = max(best[name], samples_per_second(make, set_epoch, epochs))
    return best


def stream_rates(build, task: str, batch_size: int, epochs: int, repeats: int) -> dict:
    """Samples/s of each loader a stock strategy reads the training experience of ``task`` with."""
    from avalanche.benchmarks.utils.data_loader import (
        ReplayDataLoader,
        SingleDatasetDataLoader,
        TaskBalancedDataLoader,
    )
    from jacquard_cl_gen.avalanche import grasp_benchmark
    from jacquard_cl_gen.avalanche.benchmark import batched_loader

    order = [t for t in data.tasks(build) if t != task][:1] + [task]
    plain = GraspDataset(build, task, "train", augment=True)
    runs = {
        "GraspDataset + collate": (
            lambda: DataLoader(plain, batch_size=batch_size, shuffle=True, collate_fn=collate),
            plain.set_epoch,
        )
    }
    loaders = {
        "plain DataLoader (no task labels: Naive, EWC, LwF, AGEM)": (
            False,
            lambda d, m: DataLoader(d, batch_size=batch_size, shuffle=True),
        ),
        "TaskBalancedDataLoader (task labels), as made": (
            True,
            lambda d, m: TaskBalancedDataLoader(
                d, batch_size=batch_size, shuffle=True, oversample_small_groups=True
            ),
        ),
        "TaskBalancedDataLoader, batched by GraspPlugin": (
            True,
            lambda d, m: batched_loader(
                TaskBalancedDataLoader(
                    d, batch_size=batch_size, shuffle=True, oversample_small_groups=True
                )
            ),
        ),
        "ReplayDataLoader (Replay: + buffer), as made": (
            False,
            lambda d, m: ReplayDataLoader(
                d, m, batch_size=batch_size, batch_size_mem=batch_size, shuffle=True
            ),
        ),
        "ReplayDataLoader, batched by GraspPlugin": (
            False,
            lambda d, m: batched_loader(
                ReplayDataLoader(
                    d, m, batch_size=batch_size, batch_size_mem=batch_size, shuffle=True
                )
            ),
        ),
        "eval loader (SingleDatasetDataLoader), as made": (
            False,
            lambda d, m: SingleDatasetDataLoader(d.eval(), batch_size=batch_size),
        ),
        "eval loader, batched by GraspPlugin": (
            False,
            lambda d, m: batched_loader(SingleDatasetDataLoader(d.eval(), batch_size=batch_size)),
        ),
    }
    benchmarks = {
        labels: grasp_benchmark(build, order, task_labels=labels) for labels in (False, True)
    }
    for name, (task_labels, make) in loaders.items():
        benchmark = benchmarks[task_labels]
        dataset = benchmark.train_stream[1].dataset.train()
        memory = benchmark.train_stream[0].dataset.train()
        clock = benchmark._grasp_clock

        def set_epoch(epoch, clock=clock):
            clock.epoch = epoch

        runs[name] = (lambda d=dataset, m=memory, make=make: make(d, m), set_epoch)
    return best_rates(runs, epochs, repeats)


class _Oracle(torch.nn.Module):
    """Returns the packed ground-truth maps (and one-hot logits) of the test stream, batch by batch."""

    def __init__(self, outputs):
        super().__init__()
        self.outputs, self.next = outputs, 0
        self.weight = torch.nn.Parameter(torch.zeros(1))  # an optimizer needs a parameter

    def forward(self, x):
        out = self.outputs[self.next % len(self.outputs)]
        self.next += 1
        return out


def evaluation_times(build, batch_size: int, repeats: int, tmp: Path) -> dict:
    from avalanche.training import Naive
    from avalanche.training.plugins import EvaluationPlugin
    from jacquard_cl_gen.avalanche import (
        GraspCriterion,
        GraspPlugin,
        grasp_benchmark,
        grasp_evaluator,
    )
    from jacquard_cl_gen.score import score_predictions, write_predictions

    benchmark = grasp_benchmark(build, 0)
    info = benchmark.grasp_info
    outputs, sets = [], {}
    for task_id in info.order:
        maps = []
        dataset = GraspDataset(build, task_id, "test")
        for batch in DataLoader(dataset, batch_size=batch_size, collate_fn=collate):
            logits = torch.nn.functional.one_hot(batch["label"], info.n_classes).float()
            outputs.append(torch.cat([logits, batch["maps"].flatten(1)], 1))
            maps.append(batch["maps"].numpy())
        maps = np.concatenate(maps)
        sets[task_id] = {
            "quality": maps[:, 0],
            "cos": maps[:, 1],
            "sin": maps[:, 2],
            "width": maps[:, 3],
            "sample_id": dataset.sample_ids,
            "class_logits": np.eye(info.n_classes, dtype=np.float32)[dataset.labels],
        }
    predictions = write_predictions(tmp / "oracle.h5", sets)

    def eval_seconds(evaluator) -> float:
        model = _Oracle(outputs)
        strategy = Naive(
            model=model,
            optimizer=torch.optim.SGD(model.parameters(), lr=0.1),
            criterion=GraspCriterion(),
            eval_mb_size=batch_size,
            device="cpu",
            evaluator=evaluator,
            plugins=[GraspPlugin(benchmark)],
        )
        started = time.perf_counter()
        strategy.eval(benchmark.test_stream)
        return time.perf_counter() - started

    times = {"with": [], "without": [], "score": []}
    check = None
    for _ in range(repeats):
        with warnings.catch_warnings():  # "No loggers specified": none are wanted here
            warnings.simplefilter("ignore", UserWarning)
            bare = EvaluationPlugin(loggers=[])
        times["without"].append(eval_seconds(bare))
        evaluator = grasp_evaluator(benchmark, loggers=[])
        times["with"].append(eval_seconds(evaluator))
        started = time.perf_counter()
        scores = score_predictions(build, predictions)
        times["score"].append(time.perf_counter() - started)
        ours = {r["task"]: r["one_grasp"] for r in evaluator.grasp_metrics.records}
        check = ours == {t: v["one_grasp"] for t, v in scores["tasks"].items()}
    best = {k: min(v) for k, v in times.items()}
    return {
        **best,
        "plugin": max(best["with"] - best["without"], 0.0),
        "same_scores": check,
        "images": sum(len(GraspDataset(build, t, "test")) for t in info.order),
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--build", type=Path, help="build folder or .h5 (default: the tiny recipe at --size)"
    )
    parser.add_argument("--size", type=int, default=224, help="image size of the default build")
    parser.add_argument("--task", default="T5")
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument(
        "--epochs", type=int, default=10, help="passes over the training split per rate"
    )
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        build = args.build or _loader_module().make_build(tmp, args.size)[1]
        build = data.build_file(build)
        with data.load(build, args.task, "train") as split:
            print(
                f"build {build.name}: {split.image_size} px, task {args.task}: {len(split)} training scenes, "
                f"batch {args.batch_size}, {args.epochs} epochs, best of {args.repeats}"
            )
        rates = stream_rates(build, args.task, args.batch_size, args.epochs, args.repeats)
        base = rates["GraspDataset + collate"]
        for name, rate in rates.items():
            print(f"  {name:<58} {rate:8.1f} samples/s   ratio {rate / base:.3f}")
        times = evaluation_times(build, 16, args.repeats, tmp)
        print(
            f"evaluation of the test stream ({times['images']} images, 10 tasks), best of {args.repeats}:"
        )
        print(f"  stock eval without grasp metrics               {times['without']:8.3f} s")
        print(f"  stock eval with GraspMetrics                   {times['with']:8.3f} s")
        print(f"  GraspMetrics' share (with - without)           {times['plugin']:8.3f} s")
        print(f"  score_predictions of the same maps             {times['score']:8.3f} s")
        print(
            f"  ratio GraspMetrics / score_predictions         {times['plugin'] / times['score']:8.3f}"
            f"   (same 1-GA per task: {times['same_scores']})"
        )


if __name__ == "__main__":
    main()
