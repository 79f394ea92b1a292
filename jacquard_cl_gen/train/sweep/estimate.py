"""``jcl-gen sweep --dry-run``: the plan with an estimated cost per run from measured step times.

A training step (forward, backward, Adam) and an evaluation batch (forward only) of the
run's batch size and input size are timed on the device the runs would use (after one
warm-up step, best of three). A run's cost is then counted, not guessed: its steps and
evaluation batches from the build's split sizes and the config (epochs, tasks, subsets,
the λ grid's short runs), times the method's factor for the extra passes it makes per step
(its catalogue entry's ``step_cost``: memory batch x2, distillation forward x1.3), plus the
passes it makes after each task (``task_end_pass``: EWC's Fisher, one single-image backward
per training image). Data loading and checkpoints are not counted,
so a data-bound run takes longer than estimated.
"""

from __future__ import annotations

import math
import time
from typing import Dict, List, Tuple

from ..config import TrainConfig
from .plan import Run


def measure(config: TrainConfig, n_classes: int, size: int, device) -> Tuple[float, float]:
    """(seconds per training step, seconds per evaluation batch) for ``config`` at ``size``."""
    import torch
    from ..loss import config_loss
    from ..model import GraspNet
    from ..speed import SpeedSettings

    model = GraspNet(n_classes=n_classes, dropout=config.dropout).to(device)
    SpeedSettings(precision=config.precision, channels_last=config.channels_last).prepare_model(
        model
    )
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr)
    generator = torch.Generator().manual_seed(0)
    b = config.batch_size
    x = torch.rand(b, 4, size, size, generator=generator).to(device)
    maps = torch.rand(b, 4, size, size, generator=generator).to(device)
    labels = torch.zeros(b, dtype=torch.long, device=device)

    def sync():
        if device.type == "cuda":
            torch.cuda.synchronize(device)

    def step():
        loss = config_loss(model(x), maps, labels, config)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()

    def forward():
        with torch.no_grad():
            model(x)

    times = []
    for fn in (step, forward):
        fn()
        sync()
        best = math.inf
        for _ in range(3):
            started = time.perf_counter()
            fn()
            sync()
            best = min(best, time.perf_counter() - started)
        times.append(best)
    return times[0], times[1]


def split_sizes(build, config: TrainConfig, lengths=None) -> Dict[str, Dict[str, int]]:
    """Images per task and split that ``config`` trains / evaluates on; ``lengths`` (a dict)
    keeps the build's split lengths between calls, so that each split is opened once."""
    from ... import data
    from ..source import subset_indices

    lengths = {} if lengths is None else lengths
    order = data.orders(build)[config.order]
    tasks = order[: config.tasks] if config.tasks else order
    sizes = {}
    for task in tasks:
        sizes[task] = {}
        for split in ("train", "val", "test"):
            if (task, split) not in lengths:
                with data.load(build, task, split) as part:
                    lengths[task, split] = len(part)
            n = lengths[task, split]
            limit = config.max_train if split == "train" else config.max_eval
            sizes[task][split] = len(subset_indices(n, limit, config.seed, "subset", task, split))
    return sizes


def run_seconds(
    config: TrainConfig, sizes: Dict[str, Dict[str, int]], step: float, forward: float
) -> float:
    """Estimated seconds of one training run (no grid) from step / forward times."""
    b = config.batch_size
    batches = {t: {s: math.ceil(n / b) for s, n in v.items()} for t, v in sizes.items()}
    entry = config.entry
    stages = [list(sizes)] if entry.joint else [[t] for t in sizes]
    total = 0.0
    factor = entry.step_cost
    for stage in stages:
        train = sum(batches[t]["train"] for t in stage)
        val = sum(batches[t]["val"] for t in stage)
        total += config.epochs * (train * step * factor + val * forward)
        total += sum(batches[t]["test"] for t in sizes) * forward
        if entry.task_end_pass is not None:
            n = sum(sizes[t]["train"] for t in stage)
            total += entry.task_end_pass.images(config.hyperparameters, n) * step / b
    total += sum(batches[t]["val"] for t in sizes) * forward
    return total


def estimate(build, runs: List[Run], device: str = "auto") -> List[dict]:
    """Per run: ``steps`` and ``seconds`` (grid runs included) and the measured step times."""
    import dataclasses
    from ... import data
    from ..loop import resolve_device

    from ...progress import echo, progress

    dev = resolve_device(device)
    n_classes = len(data.classes(build))
    image_size = data.info(build).image_size
    measured: Dict[tuple, Tuple[float, float]] = {}
    lengths: dict = {}
    rows = []
    for run in progress(runs, desc="estimating", unit="run", leave=False):
        config = run.config
        size = config.size or image_size
        key = (size, config.batch_size, config.precision, config.channels_last)
        if key not in measured:
            echo(
                f"timing a training step on {dev} (batch {config.batch_size}, "
                f"{size}x{size}, {config.precision})"
            )
            measured[key] = measure(config, n_classes, size, dev)
        step, forward = measured[key]
        sizes = split_sizes(build, config, lengths)
        seconds = run_seconds(config, sizes, step, forward)
        if run.grid is not None:
            short = dataclasses.replace(config, epochs=min(config.epochs, run.grid_epochs))
            seconds += len(run.grid) * run_seconds(short, sizes, step, forward)
        steps = (
            sum(math.ceil(v["train"] / config.batch_size) for v in sizes.values()) * config.epochs
        )
        rows.append(
            {
                "run": run.id,
                "steps": steps,
                "seconds": seconds,
                "step_seconds": step,
                "forward_seconds": forward,
                "device": str(dev),
            }
        )
    return rows


def plan_lines(runs: List[Run], rows: List[dict]) -> Tuple[List[str], str]:
    """``--dry-run``: one line per run (id, steps, estimated time, result file, grid) and a
    summary with the total and the measured step time."""
    width = max(len(r.id) for r in runs)
    lines = []
    for run, row in zip(runs, rows):
        grid = f", grid {','.join(f'{v:g}' for v in run.grid)}" if run.grid else ""
        lines.append(
            f"{run.id:<{width}}  {row['steps']:>7} steps  ~{duration(row['seconds'])}"
            f"  {run.result_path}{grid}"
        )
    total = sum(r["seconds"] for r in rows)
    step = rows[0]["step_seconds"]
    return lines, (
        f"{len(runs)} runs, ~{duration(total)} in all on {rows[0]['device']} "
        f"(measured {1000 * step:.1f} ms per training step); nothing submitted"
    )


def duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
