"""The steps of one training run over one state object: prepare, resume, train one task, test
one row, finish (:func:`.loop.train_run` calls them in that order).

:class:`Run` holds what the steps share: the build's datasets, the network, the method, the
run's identity and its progress so far (:class:`~.state.Progress`, the timing). Only the
progress, the network's and the method's states and, inside a task, the
:class:`~.state.TaskState` reach the checkpoint (:class:`~.state.Checkpoint`).
"""

from __future__ import annotations

import os
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import torch

from .. import __version__, fileio
from ..progress import echo, progress
from ..score.results import METRIC_NAMES, RunResult, write_json, write_result
from .checkpoint import check_state_dict, checkpoint_path
from .config import TrainConfig, TrainError, derive_seed, describe_profile
from .epochs import RunClock, fit_task, set_rng_state
from .heads import ClassHeads
from .evaluate import decode_config_for
from .methods import make_method
from .methods.base import TaskContext
from .model import GraspNet
from .online import AnytimeCurve, anytime_record
from .source import BuildSource
from .speed import SpeedSettings, check_precision
from .state import Checkpoint, Progress, TaskState
from .weights import init_identity, load_init, save_weights, weights_path

WEIGHTS_CHOICES = ("none", "final", "tasks")

# what a checkpoint that does not fit the network or the method raises while it is applied
_MISFIT = (RuntimeError, KeyError, TypeError, ValueError, AttributeError)


def resolve_device(device: str = "auto") -> torch.device:
    """``auto`` → CUDA when available, else CPU; a one-line error for an unavailable CUDA."""
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise TrainError(f"--device {device}: CUDA is not available in this torch install")
    if device not in ("cpu",) and not device.startswith("cuda"):
        raise TrainError(f"--device {device}: expected auto, cpu or cuda[:N]")
    return torch.device(device)


def deterministic(device: torch.device) -> None:
    """Deterministic kernels (a run is a pure function of its build and config)."""
    if device.type == "cuda":
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        torch.backends.cudnn.benchmark = False
    torch.use_deterministic_algorithms(True, warn_only=True)


def timing_path(out_dir, name: str) -> Path:
    """``<out>/timing/<name>.json``: wall times per epoch, task and session (not in the result,
    so that the result file of a resumed run equals an uninterrupted run's)."""
    return Path(out_dir) / "timing" / f"{name}.json"


@dataclass
class Run:
    """One run's shared state between its steps (see the module doc)."""

    config: TrainConfig
    name: str
    out_dir: Path
    device: torch.device
    workers: int
    weights: str
    init: object
    source: BuildSource
    method: object
    stages: list  # (stage id, train dataset, val dataset) per training stage
    tests: list  # the test dataset of every task of the order
    model: torch.nn.Module
    identity: dict
    collate: Callable
    extra: dict = field(default_factory=dict)
    on_task_end: Optional[Callable[[int], None]] = None
    on_epoch_end: Optional[Callable[[int, int], None]] = None
    progress: Progress = None
    timing: dict = field(default_factory=dict)
    start: int = 0  # the first task this session trains
    resume_task: Optional[TaskState] = None  # the state inside task ``start``, when resumed
    started: float = field(default_factory=time.perf_counter)
    heads: Optional[ClassHeads] = None  # the class head of the build's scenario

    @property
    def ckpt(self) -> Path:
        return checkpoint_path(self.out_dir, self.name)

    @property
    def width_scale(self) -> float:
        return decode_config_for(self.tests[0]).width_scale

    def label(self, position: int) -> str:
        return f"[{self.config.method}] task {position + 1}/{len(self.stages)} ({self.stages[position][0]})"

    def save(self, done: int, task: Optional[TaskState] = None) -> None:
        """Write the checkpoint: ``done`` tasks finished, ``task`` the state inside the next."""
        Checkpoint(
            identity=self.identity,
            done=done,
            model=self.model.state_dict(),
            method=self.method.state_dict(),
            progress=self.progress,
            task=task,
            timing=self.timing,
        ).save(self.ckpt)


def _stages(source: BuildSource, joint: bool):
    """(stage id, train dataset, val dataset) per training stage; one joint stage for offline."""
    if not joint:
        return [(t, source.dataset(t, "train"), source.dataset(t, "val")) for t in source.task_ids]
    from ..torch_data import JointDataset

    return [
        (
            "joint",
            JointDataset([source.dataset(t, "train") for t in source.task_ids]),
            JointDataset([source.dataset(t, "val") for t in source.task_ids]),
        )
    ]


def prepare_run(
    build,
    config: TrainConfig,
    out_dir,
    *,
    device,
    workers,
    name,
    compile,
    weights,
    cache,
    init,
    **hooks,
) -> Run:
    """Step 1: the datasets, the seeded network, the method and the run's identity.

    ``hooks`` are :class:`Run`'s ``extra``, ``on_task_end`` and ``on_epoch_end``.
    """
    from ..torch_data import collate, retain_freed_memory

    if workers < 0:
        raise TrainError(f"--workers must be >= 0, got {workers}")
    if weights not in WEIGHTS_CHOICES:
        raise TrainError(f"--weights {weights}: choose one of {', '.join(WEIGHTS_CHOICES)}")
    retain_freed_memory()  # batches reuse freed memory instead of faulting in new pages
    fileio.make_own_folder(Path(out_dir) / "timing", "timing JSON", TrainError, create=False)
    dev = resolve_device(device)
    deterministic(dev)
    source = BuildSource(build, config, cache=cache)
    method = make_method(config)
    stages = _stages(source, method.joint)
    heads = ClassHeads(build, config, source.task_ids, method.joint)
    tests = [source.dataset(t, "test") for t in source.task_ids]
    torch.manual_seed(derive_seed(config.seed, "init"))
    model = GraspNet(
        n_classes=source.n_classes, dropout=config.dropout, task_heads=heads.task_heads()
    ).to(dev)
    check_precision(config.precision, dev)
    SpeedSettings(
        precision=config.precision, channels_last=config.channels_last, compile=compile
    ).prepare_model(model)
    return Run(
        config=config,
        name=name,
        out_dir=Path(out_dir),
        device=dev,
        workers=workers,
        weights=weights,
        init=init,
        source=source,
        method=method,
        stages=stages,
        tests=tests,
        model=model,
        identity=run_identity(config, source, init),
        collate=collate,
        progress=Progress.fresh(METRIC_NAMES, online=config.online),
        timing=_fresh_timing(),
        heads=heads,
        **hooks,
    )


def run_identity(config: TrainConfig, source: BuildSource, init) -> dict:
    """What a checkpoint must match to be resumed: the config, the tasks, the build and the
    ``init`` weights' hash."""
    identity = {
        "config": config.to_dict(),
        "tasks": source.task_ids,
        "recipe_sha256": source.info["recipe_sha256"],
        "build": source.info["build"],
    }
    if init is not None:
        identity["init"] = init_identity(init)
    return identity


def _fresh_timing() -> dict:
    return {"epochs": [], "task_seconds": [], "sessions": []}


def resume_run(run: Run) -> None:
    """Step 2: continue from the run's checkpoint if there is one, else start from ``init`` or
    the seeded weights."""
    state = Checkpoint.load(run.ckpt, run.identity, run.device)
    if state is not None and set(state.progress.rows) != set(METRIC_NAMES):
        echo(
            f"{run.ckpt}: written by an older jcl-gen (other metric names); starting {run.name} afresh"
        )
        state = None
    if state is None:
        if run.init is not None:
            load_init(run.model, run.init)
        return
    reference = run.model.state_dict()
    check_state_dict(run.ckpt, "model", state.model, reference)
    if state.task is not None:
        check_state_dict(run.ckpt, "best model", state.task.best_model, reference)
        check_state_dict(run.ckpt, "task start model", state.task.start_model, reference)
    try:
        run.model.load_state_dict(state.model)
        run.method.load_state_dict(state.method)
    except _MISFIT as exc:
        raise _misfit(run, exc) from None
    run.progress, run.start, run.resume_task = state.progress, state.done, state.task
    run.timing.update(
        {k: v for k, v in state.timing.items() if k in run.timing and isinstance(v, list)}
    )
    task = run.resume_task
    where = f"epoch {task.epoch} of task {run.start + 1}" if task else f"task {run.start}"
    echo(f"resuming {run.name} after {where}/{len(run.stages)} from {run.ckpt}")


def _misfit(run: Run, exc: Exception) -> TrainError:
    return TrainError(
        f"{run.ckpt}: checkpoint content does not fit this run "
        f"({type(exc).__name__}); delete it to start over"
    )


def _task_context(run: Run, position: int) -> TaskContext:
    stage, train, _ = run.stages[position]
    train_of = {s: dataset for s, dataset, _ in run.stages}
    return TaskContext(
        model=run.model,
        config=run.config,
        device=run.device,
        position=position,
        task_id=stage,
        train=train,
        rng=np.random.default_rng(derive_seed(run.config.seed, "memory", stage)),
        dataset_of=train_of.__getitem__,
        collate=run.collate,
        order=tuple(run.source.task_ids),
    )


def _begin_task(run: Run, ctx: TaskContext, resume: Optional[TaskState]) -> dict:
    """``before_task`` on the weights the task started from (also when resumed inside it, then
    the checkpoint's within-task state); returns those start weights."""
    model = run.model
    try:
        if resume is not None:
            current = {k: v.clone() for k, v in model.state_dict().items()}
            model.load_state_dict(resume.start_model)
        start_model = {k: v.detach().clone() for k, v in model.state_dict().items()}
        run.method.before_task(ctx)
        if resume is not None:
            model.load_state_dict(current)
            run.method.load_task_state_dict(resume.method)
            set_rng_state(ctx, resume.rng)
    except _MISFIT as exc:
        raise _misfit(run, exc) from None
    return start_model


def train_task(run: Run, position: int, clock: Optional[RunClock] = None) -> None:
    """Step 3: train the task at ``position``, test its row, checkpoint."""
    started = time.perf_counter()
    resume = run.resume_task if position == run.start else None
    torch.manual_seed(derive_seed(run.config.seed, "task", position))
    ctx = _task_context(run, position)
    run.heads.begin_stage(run.model, position)
    start_model = _begin_task(run, ctx, resume)
    spent = float(resume.seconds) if resume else 0.0
    curve = None
    if run.config.online:  # the points of the task so far: a checkpoint's when resumed
        curve = AnytimeCurve(run, position, list((resume.anytime if resume else None) or []))

    def save_epoch(task: TaskState) -> None:
        task.start_model, task.seconds = start_model, spent + time.perf_counter() - started
        task.anytime = curve.points if curve is not None else None
        run.save(position, task)
        if run.on_epoch_end is not None:
            run.on_epoch_end(position, task.epoch - 1)

    label = run.label(position)
    best, log, times = fit_task(
        run.model,
        run.method,
        ctx,
        run.stages[position][2],
        run.collate,
        run.config,
        run.workers,
        label,
        resume=resume,
        save=save_epoch,
        clock=clock,
        after_batch=curve.after_batch if curve is not None else None,
        heads=run.heads,
    )
    run.method.after_task(ctx)
    row = test_row(run, label, position)
    _record_task(run, row, best, log, times, spent + time.perf_counter() - started)
    if curve is not None:
        run.progress.anytime.extend(curve.end(row))
    run.save(position + 1)
    if run.weights == "tasks":
        seen = run.source.task_ids if run.method.joint else run.source.task_ids[: position + 1]
        _save_weights(run, weights_path(run.out_dir, run.name, position), seen, position)
    if run.on_task_end is not None:
        run.on_task_end(position)


def _record_task(run: Run, row: list, best: dict, log: list, times: list, seconds: float) -> None:
    """A finished task into the progress: its test row, its validation scores, its epochs."""
    for metric in METRIC_NAMES:
        run.progress.rows[metric].append([r[metric] for r in row])
        run.progress.validation[metric].append(best[metric])
    run.progress.epochs.append(log)
    run.timing["epochs"].append(times)
    run.timing["task_seconds"].append(seconds)


def test_row(run: Run, label: str, position: int) -> list:
    """Step 4: the accuracies on every task's test set (one row of the matrices) after the
    stage at ``position``, the class among the classes its cells allow (:mod:`.heads`)."""
    tests = progress(
        list(zip(run.source.task_ids, run.tests)), desc=f"{label} test", unit="task", leave=False
    )
    row = [
        run.heads.evaluate(run.model, test, task, position, run.collate, run.device, run.workers)
        for task, test in tests
    ]
    echo(f"{label} test 1-GA per task: " + ", ".join(f"{100 * r['one_grasp']:.1f}%" for r in row))
    return row


def _save_weights(run: Run, path: Path, tasks, after: int):
    return save_weights(
        path,
        run.model,
        run.config,
        source=run.source,
        tasks=tasks,
        after=after,
        width_scale=run.width_scale,
    )


def finish_run(run: Run) -> dict:
    """Step 5: the final validation, the weights, the result and timing files; the checkpoint
    goes. Returns the result as written, plus ``total_seconds``."""
    source, dev = run.source, run.device
    last = len(run.stages) - 1
    final_val = [
        run.heads.evaluate(
            run.model, source.dataset(t, "val"), t, last, run.collate, dev, run.workers
        )
        for t in source.task_ids
    ]
    recorded = {
        "final_validation": {m: [v[m] for v in final_val] for m in METRIC_NAMES},
        "epochs": run.progress.epochs,
        "timing": f"timing/{run.name}.json",
        "device": device_name(dev),
        "torch_version": torch.__version__,
    }
    if run.init is not None:
        recorded["init"] = run.identity["init"]
    if run.weights != "none":
        path = weights_path(run.out_dir, run.name)
        recorded["weights"] = _save_weights(run, path, source.task_ids, len(run.stages) - 1).name
    recorded.update(run.extra or {})
    result = _result(run, recorded)
    timing = run.timing
    timing["sessions"].append(time.perf_counter() - run.started)
    timing.update(
        name=run.name, device=device_name(dev), total_seconds=float(sum(timing["task_seconds"]))
    )
    fileio.make_own_folder(run.out_dir / "timing", "timing JSON", TrainError)  # still ours
    write_json(timing_path(run.out_dir, run.name), timing, "timing JSON")
    write_result(run.out_dir / f"{run.name}.json", result)
    run.ckpt.unlink(missing_ok=True)
    return {**result.to_dict(), "total_seconds": timing["total_seconds"]}


def _result(run: Run, recorded: dict) -> RunResult:
    config, source = run.config, run.source
    return RunResult(
        producer="jcl-gen train",
        name=run.name,
        method=config.method,
        order=config.order,
        quick=config.quick,
        joint=run.method.joint,
        profile=config.profile,
        epochs_per_task=config.epochs,
        protocol=describe_profile(config),
        config=config.to_dict(),
        decode=_decode_dict(run.tests[0]),
        build={k: v for k, v in source.info.items() if k != "orders"},
        size=source.size,
        tasks=tuple(source.task_ids),
        matrices=run.progress.rows,
        validation=run.progress.validation,
        tool_version=__version__,
        python=platform.python_version(),
        extra=recorded,
        anytime=anytime_record(run),
        scenario=run.heads.record(),
    )


def _decode_dict(dataset) -> dict:
    config = decode_config_for(dataset)
    return config.to_dict() if hasattr(config, "to_dict") else dict(vars(config))


def device_name(dev: torch.device) -> str:
    """``cuda: <GPU name>`` or ``cpu: <processor>, <N> threads`` (recorded in the result)."""
    if dev.type == "cuda":
        return f"cuda: {torch.cuda.get_device_name(dev)}"
    return f"cpu: {platform.processor() or platform.machine()}, {torch.get_num_threads()} threads"
