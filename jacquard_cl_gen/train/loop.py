"""The one training loop: tasks in order, method hooks, best-val selection, tests.

:func:`train_run` is what ``jcl-gen train`` calls. Per task (position i):

1. ``before_task``; a fresh Adam (lr ``config.lr``), lr × ``lr_decay`` per epoch;
2. ``epochs`` epochs over the task's (augmented) training set, each step
   ``batch_loss`` → backward → ``after_backward`` → step → ``after_step``;
3. after each epoch, 1-GA on the current task's validation set; the weights of
   the best epoch (first best on ties) are restored;
4. ``after_task``; test on every task of the order → row i of the 1-GA,
   10-GA and Ac matrices; checkpoint.

A checkpoint is also written after every epoch (``train/checkpoint.py``), with
everything the rest of the task depends on, so that a run killed or preempted
anywhere loses at most the epoch it was in, and a resumed run writes the same
result file, byte for byte, as an uninterrupted one. Wall-clock measurements,
which differ between any two runs, are kept out of the result file: they go to
``<out>/timing/<name>.json``.
"""

import copy
import os
import platform
import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import torch
from torch.utils.data import DataLoader

from .. import __version__, fileio
from ..progress import echo, progress
from .checkpoint import check_state_dict, checkpoint_path, load_checkpoint, save_checkpoint
from .config import TrainConfig, TrainError, derive_seed, describe_profile
from .evaluate import decode_config_for, evaluate
from .heads import ClassHeads
from .loss import config_loss
from .methods import make_method
from .methods.base import TaskContext, to_device
from .model import GraspNet
from ..score.results import METRIC_NAMES, RunResult, write_json, write_result
from .source import BuildSource
from .speed import SpeedSettings, check_precision
from .weights import init_identity, load_init, save_weights, weights_path

WEIGHTS_CHOICES = ("none", "final", "tasks")


def resolve_device(device: str = "auto") -> torch.device:
    """``auto`` → CUDA when available, else CPU; a one-line error for an unavailable CUDA."""
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise TrainError(f"--device {device}: CUDA is not available in this torch install")
    if device not in ("cpu",) and not device.startswith("cuda"):
        raise TrainError(f"--device {device}: expected auto, cpu or cuda[:N]")
    return torch.device(device)


def _deterministic(device: torch.device) -> None:
    if device.type == "cuda":
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        torch.backends.cudnn.benchmark = False
    torch.use_deterministic_algorithms(True, warn_only=True)


def preload(dataset) -> None:
    """Fill the in-memory caches (``--cache``) in this process, before workers fork from it."""
    parts = getattr(dataset, "datasets", [dataset])  # JointDataset
    for part in parts:
        if hasattr(part, "preload"):
            part.preload()


def _loader(dataset, collate, config: TrainConfig, order, workers: int):
    preload(dataset)
    return DataLoader(
        dataset,
        batch_size=config.batch_size,
        sampler=list(order),
        collate_fn=collate,
        num_workers=workers,
        drop_last=False,
        persistent_workers=False,
    )


class RunClock:
    """The whole run's remaining time, from the mean wall time of the epochs done so far.

    An epoch's time includes its validation; tasks of a run have the same size, so the mean
    of the epochs so far times the epochs left is the estimate (shown after the first epoch).
    """

    def __init__(self, epochs_left: int):
        self.started, self.done, self.left = time.perf_counter(), 0, int(epochs_left)

    def tick(self) -> None:
        self.done, self.left = self.done + 1, max(0, self.left - 1)

    def eta(self) -> str:
        """``"run ~1 h 02 min left"``, or "" before the first epoch ends."""
        if not self.done:
            return ""
        seconds = (time.perf_counter() - self.started) / self.done * self.left
        minutes = int(seconds // 60 + 0.5)
        text = (
            f"{minutes // 60} h {minutes % 60:02d} min"
            if minutes >= 60
            else (f"{minutes} min" if minutes else f"{int(seconds + 0.5)} s")
        )
        return f"run ~{text} left"


def rng_state(ctx: TaskContext) -> dict:
    """Every random state the rest of a task draws from (torch CPU / CUDA, the memory sampler)."""
    state = {
        "torch": torch.get_rng_state(),
        "memory": ctx.rng.bit_generator.state,
        "step": ctx.step,
    }
    if ctx.device.type == "cuda":
        state["cuda"] = torch.cuda.get_rng_state(ctx.device)
    return state


def set_rng_state(ctx: TaskContext, state: dict) -> None:
    torch.set_rng_state(state["torch"])
    if ctx.device.type == "cuda" and "cuda" in state:
        torch.cuda.set_rng_state(state["cuda"], ctx.device)
    ctx.rng.bit_generator.state = state["memory"]
    ctx.step = int(state["step"])


def fit_task(
    model,
    method,
    ctx: TaskContext,
    val,
    collate,
    config: TrainConfig,
    workers: int,
    label: str,
    *,
    resume: Optional[dict] = None,
    save: Optional[Callable[[dict], None]] = None,
    clock: "RunClock | None" = None,
    heads: Optional[ClassHeads] = None,
):
    """Train one task; restore its best-validation weights.

    ``resume`` is the ``task`` entry of a checkpoint (continue after its last epoch);
    ``save(task_state)`` is called after each epoch with that entry; ``clock``, the run's
    :class:`RunClock`, shows its estimate of the whole run's remaining time in the epoch lines.

    Returns
    -------
    (best val scores, epoch log, epoch timings)
    """
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr)
    best, best_state, log, times, first = None, None, [], [], 0
    if resume is not None:
        try:
            optimiser.load_state_dict(resume["optimiser"])
        except (RuntimeError, KeyError, TypeError, ValueError, IndexError) as exc:
            raise TrainError(
                f"checkpoint optimiser state does not fit this run "
                f"({type(exc).__name__}); delete the checkpoint to start "
                f"over"
            ) from None
        best, best_state = resume["best"], resume["best_model"]
        log, times, first = list(resume["log"]), list(resume["times"]), int(resume["epoch"])
    train = ctx.train
    for epoch in range(first, config.epochs):
        lr = config.lr * config.lr_decay**epoch
        for group in optimiser.param_groups:
            group["lr"] = lr
        if hasattr(train, "set_epoch"):
            train.set_epoch(epoch)
        order = np.random.default_rng(
            derive_seed(config.seed, "shuffle", ctx.task_id, epoch)
        ).permutation(len(train))
        model.train()
        started, losses = time.perf_counter(), []
        eta = clock.eta() if clock is not None else ""
        batches = progress(
            _loader(train, collate, config, order, workers),
            desc=f"{label} epoch {epoch + 1}/{config.epochs}" + (f" ({eta})" if eta else ""),
            unit="batch",
            leave=False,
        )
        for batch in batches:
            batch = to_device(batch, ctx.device)
            ctx.extra = {}
            outputs = model(batch["input"])
            loss = config_loss(outputs, batch["maps"], batch["label"], config)
            total = method.batch_loss(ctx, batch, outputs, loss)
            optimiser.zero_grad(set_to_none=True)
            total.backward()
            method.after_backward(ctx)
            optimiser.step()
            method.after_step(ctx)
            ctx.step += 1
            losses.append(float(total.detach()))
        if ctx.device.type == "cuda":
            torch.cuda.synchronize(ctx.device)
        seconds = time.perf_counter() - started
        scores = (
            heads.evaluate(model, val, ctx.task_id, ctx.position, collate, ctx.device, workers)
            if heads is not None
            else evaluate(model, val, collate, ctx.device, workers=workers)
        )
        entry = {
            "epoch": epoch,
            "lr": lr,
            "loss": float(np.mean(losses)) if losses else None,
            "val": scores,
        }
        log.append(entry)
        times.append(
            {
                "epoch": epoch,
                "seconds": seconds,
                "images_per_second": len(train) / max(seconds, 1e-9),
            }
        )
        if clock is not None:
            clock.tick()
        eta = clock.eta() if clock is not None else ""
        echo(
            f"{label} epoch {epoch + 1}/{config.epochs}: loss {entry['loss']:.4f}, "
            f"val 1-GA {100 * scores['one_grasp']:.1f}%, {seconds:.2f} s/epoch, "
            f"{times[-1]['images_per_second']:.1f} images/s" + (f", {eta}" if eta else "")
        )
        if best is None or scores["one_grasp"] > best["one_grasp"]:
            best = scores
            best_state = copy.deepcopy(model.state_dict())
        if save is not None:
            save(
                {
                    "epoch": epoch + 1,
                    "optimiser": optimiser.state_dict(),
                    "best": best,
                    "best_model": best_state,
                    "log": log,
                    "times": times,
                    "rng": rng_state(ctx),
                    "method": method.task_state_dict(),
                }
            )
    model.load_state_dict(best_state)
    return best, log, times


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


def train_run(
    build,
    config: TrainConfig,
    out_dir,
    *,
    device: str = "auto",
    workers: int = 0,
    name: Optional[str] = None,
    on_task_end: Optional[Callable[[int], None]] = None,
    extra: Optional[dict] = None,
    compile: bool = False,
    weights: str = "final",
    cache: bool = False,
    init=None,
    on_epoch_end: Optional[Callable[[int, int], None]] = None,
) -> dict:
    """Train one method on one task order of a build; write ``<out_dir>/<name>.json``.

    Parameters
    ----------
    build : str or Path
        Build folder or ``.h5``.
    config : TrainConfig
    out_dir : str or Path
        Results folder; the checkpoint ``.<name>.ckpt`` lives there until the run ends.
    device : {"auto", "cpu", "cuda", "cuda:N"}
    workers : int
        DataLoader worker processes (training batches and evaluation); results do not
        depend on it.
    name : str, optional
        File stem; default ``config.run_name()``.
    on_task_end : callable(position), optional
        Called after each task's checkpoint is written (tests use it to interrupt a run).
    on_epoch_end : callable(position, epoch), optional
        Called after each epoch's checkpoint is written.
    extra : dict, optional
        Merged into the result JSON (e.g. the λ grid that chose the config).
    compile : bool
        ``torch.compile`` the network (a speed switch, ``train/speed.py``; results do not
        depend on it beyond float rounding).
    weights : {"final", "tasks", "none"}
        Save the final weights as ``<out_dir>/<name>.weights.pt`` (``train/weights.py``);
        ``tasks`` also after each task (``<name>.after<i>.weights.pt``).
    cache : bool
        Keep each dataset's decoded arrays in memory once read (``GraspDataset(cache=True)``;
        filled before DataLoader workers fork); the result does not depend on it.
    init : str or Path, optional
        A GR-ConvNet state dict to start from (``train/weights.py``, :func:`~.weights.load_init`);
        its sha256 is part of the run's identity and recorded under ``init``.

    Returns
    -------
    dict
        The result, as written, plus ``total_seconds`` (from the timing file).
    """
    from ..torch_data import collate

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fileio.make_own_folder(out_dir / "timing", "timing JSON", TrainError, create=False)
    name = name or config.run_name()
    dev = resolve_device(device)
    _deterministic(dev)
    source = BuildSource(build, config, cache=cache)
    method = make_method(config)
    stages = _stages(source, method.joint)
    heads = ClassHeads(build, config, source.task_ids, method.joint)
    tests = [source.dataset(t, "test") for t in source.task_ids]
    train_of = {stage: train for stage, train, _ in stages}

    torch.manual_seed(derive_seed(config.seed, "init"))
    model = GraspNet(
        n_classes=source.n_classes, dropout=config.dropout, task_heads=heads.task_heads()
    ).to(dev)
    check_precision(config.precision, dev)
    SpeedSettings(
        precision=config.precision, channels_last=config.channels_last, compile=compile
    ).prepare_model(model)
    if weights not in WEIGHTS_CHOICES:
        raise TrainError(f"--weights {weights}: choose one of {', '.join(WEIGHTS_CHOICES)}")
    width_scale = decode_config_for(tests[0]).width_scale
    identity = {
        "config": config.to_dict(),
        "tasks": source.task_ids,
        "recipe_sha256": source.info["recipe_sha256"],
        "build": source.info["build"],
    }
    if init is not None:
        identity["init"] = init_identity(init)
    ckpt = checkpoint_path(out_dir, name)
    partial = {
        "rows": {m: [] for m in METRIC_NAMES},
        "validation": {m: [] for m in METRIC_NAMES},
        "epochs": [],
    }
    timing = {"epochs": [], "task_seconds": [], "sessions": []}
    start, task_resume = 0, None
    state = load_checkpoint(ckpt, identity, dev)
    if state is not None and set(state["partial"]["rows"]) != set(METRIC_NAMES):
        echo(f"{ckpt}: written by an older jcl-gen (other metric names); starting {name} afresh")
        state = None
    if state is not None:
        reference = model.state_dict()
        check_state_dict(ckpt, "model", state["model"], reference)
        if state["task"] is not None:
            check_state_dict(ckpt, "best model", state["task"]["best_model"], reference)
            check_state_dict(ckpt, "task start model", state["task"]["start_model"], reference)
        try:
            model.load_state_dict(state["model"])
            method.load_state_dict(state["method"])
        except (RuntimeError, KeyError, TypeError, ValueError, AttributeError) as exc:
            raise TrainError(
                f"{ckpt}: checkpoint content does not fit this run "
                f"({type(exc).__name__}); delete it to start over"
            ) from None
        partial, start, task_resume = state["partial"], state["done"], state["task"]
        timing.update(
            {k: v for k, v in state["timing"].items() if k in timing and isinstance(v, list)}
        )
        where = (
            f"epoch {task_resume['epoch']} of task {start + 1}" if task_resume else f"task {start}"
        )
        echo(f"resuming {name} after {where}/{len(stages)} from {ckpt}")
    elif init is not None:
        load_init(model, init)

    echo(f"{name}: {describe_profile(config)}")
    run_started = time.perf_counter()
    clock = RunClock((len(stages) - start) * config.epochs)
    for position in range(start, len(stages)):
        stage, train, val = stages[position]
        task_started = time.perf_counter()
        resume = task_resume if position == start else None
        torch.manual_seed(derive_seed(config.seed, "task", position))
        ctx = TaskContext(
            model=model,
            config=config,
            device=dev,
            position=position,
            task_id=stage,
            train=train,
            rng=np.random.default_rng(derive_seed(config.seed, "memory", stage)),
            dataset_of=train_of.__getitem__,
            collate=collate,
            order=tuple(source.task_ids),
        )
        heads.begin_stage(model, position)
        try:
            if resume is not None:  # before_task sees the model the task started from
                current = {k: v.clone() for k, v in model.state_dict().items()}
                model.load_state_dict(resume["start_model"])
            start_model = {k: v.detach().clone() for k, v in model.state_dict().items()}
            method.before_task(ctx)
            if resume is not None:
                model.load_state_dict(current)
                method.load_task_state_dict(resume["method"])
                set_rng_state(ctx, resume["rng"])
        except (RuntimeError, KeyError, TypeError, ValueError, AttributeError) as exc:
            raise TrainError(
                f"{ckpt}: checkpoint content does not fit this run "
                f"({type(exc).__name__}); delete it to start over"
            ) from None
        spent = float(resume.get("seconds", 0.0)) if resume else 0.0

        def save_epoch(
            task_state,
            position=position,
            start_model=start_model,
            spent=spent,
            task_started=task_started,
        ):
            task_state.update(
                start_model=start_model, seconds=spent + time.perf_counter() - task_started
            )
            save_checkpoint(
                ckpt,
                identity=identity,
                done=position,
                model_state=model.state_dict(),
                method_state=method.state_dict(),
                partial=partial,
                task=task_state,
                timing=timing,
            )
            if on_epoch_end is not None:
                on_epoch_end(position, task_state["epoch"] - 1)

        label = f"[{config.method}] task {position + 1}/{len(stages)} ({stage})"
        best, log, times = fit_task(
            model,
            method,
            ctx,
            val,
            collate,
            config,
            workers,
            label,
            resume=resume,
            save=save_epoch,
            clock=clock,
            heads=heads,
        )
        method.after_task(ctx)
        row = [
            heads.evaluate(model, test, task_id, position, collate, dev, workers)
            for task_id, test in progress(
                list(zip(source.task_ids, tests)), desc=f"{label} test", unit="task", leave=False
            )
        ]
        echo(
            f"{label} test 1-GA per task: " + ", ".join(f"{100 * r['one_grasp']:.1f}%" for r in row)
        )
        for metric in METRIC_NAMES:
            partial["rows"][metric].append([r[metric] for r in row])
            partial["validation"][metric].append(best[metric])
        partial["epochs"].append(log)
        timing["epochs"].append(times)
        timing["task_seconds"].append(spent + time.perf_counter() - task_started)
        save_checkpoint(
            ckpt,
            identity=identity,
            done=position + 1,
            model_state=model.state_dict(),
            method_state=method.state_dict(),
            partial=partial,
            timing=timing,
        )
        if weights == "tasks":
            save_weights(
                weights_path(out_dir, name, position),
                model,
                config,
                source=source,
                tasks=source.task_ids[: position + 1] if not method.joint else source.task_ids,
                after=position,
                width_scale=width_scale,
            )
        if on_task_end is not None:
            on_task_end(position)

    final_val = [
        heads.evaluate(model, source.dataset(t, "val"), t, len(stages) - 1, collate, dev, workers)
        for t in source.task_ids
    ]
    recorded = {
        "final_validation": {m: [v[m] for v in final_val] for m in METRIC_NAMES},
        "epochs": partial["epochs"],
        "timing": f"timing/{name}.json",
        "device": _device_name(dev),
        "torch_version": torch.__version__,
    }
    if init is not None:
        recorded["init"] = identity["init"]
    if weights != "none":
        saved = save_weights(
            weights_path(out_dir, name),
            model,
            config,
            source=source,
            tasks=source.task_ids,
            after=len(stages) - 1,
            width_scale=width_scale,
        )
        recorded["weights"] = saved.name
    recorded.update(extra or {})
    result = RunResult(
        producer="jcl-gen train",
        name=name,
        method=config.method,
        order=config.order,
        quick=config.quick,
        joint=method.joint,
        profile=config.profile,
        epochs_per_task=config.epochs,
        protocol=describe_profile(config),
        config=config.to_dict(),
        decode=_decode_dict(tests[0]),
        build={k: v for k, v in source.info.items() if k != "orders"},
        size=source.size,
        tasks=tuple(source.task_ids),
        matrices=partial["rows"],
        validation=partial["validation"],
        tool_version=__version__,
        python=platform.python_version(),
        extra=recorded,
        scenario=heads.record(),
    )
    timing["sessions"].append(time.perf_counter() - run_started)
    timing.update(
        name=name, device=_device_name(dev), total_seconds=float(sum(timing["task_seconds"]))
    )
    fileio.make_own_folder(out_dir / "timing", "timing JSON", TrainError)  # still ours
    write_json(timing_path(out_dir, name), timing, "timing JSON")
    write_result(out_dir / f"{name}.json", result)
    ckpt.unlink(missing_ok=True)
    return {**result.to_dict(), "total_seconds": timing["total_seconds"]}


def timing_path(out_dir, name: str) -> Path:
    """``<out>/timing/<name>.json``: wall times per epoch, task and session (not in the result,
    so that the result file of a resumed run equals an uninterrupted run's)."""
    return Path(out_dir) / "timing" / f"{name}.json"


def _decode_dict(dataset) -> dict:
    config = decode_config_for(dataset)
    return config.to_dict() if hasattr(config, "to_dict") else dict(vars(config))


def _device_name(dev: torch.device) -> str:
    if dev.type == "cuda":
        return f"cuda: {torch.cuda.get_device_name(dev)}"
    return f"cpu: {platform.processor() or platform.machine()}, {torch.get_num_threads()} threads"
