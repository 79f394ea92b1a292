"""One task's training: epochs of steps around the method's hooks, best-validation selection.

:func:`fit_task` is step 3 of :func:`.loop.train_run` (train one task). Per epoch: the learning
rate ``lr * lr_decay ** epoch``, a seeded shuffle of the task's training set, one
:func:`train_step` per batch (``batch_loss`` → backward → ``after_backward`` → Adam step →
``after_step``), the current task's validation 1-GA (:func:`validate`), a
:class:`~.state.TaskState` handed to ``save`` (the epoch checkpoint). The best epoch's weights
(first best on ties) are restored at the end.
"""

from __future__ import annotations

import copy
import time
from typing import Callable, Optional

import numpy as np
import torch
from torch.utils.data import DataLoader

from ..progress import echo, progress
from ..signals import check_stop
from .config import TrainConfig, TrainError, derive_seed
from .evaluate import evaluate
from .loss import config_loss
from .methods.base import TaskContext, to_device
from .state import TaskState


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


def train_step(model, method, ctx: TaskContext, optimiser, batch: dict) -> float:
    """One optimiser step on ``batch`` with the method's hooks; returns the step's total loss."""
    batch = to_device(batch, ctx.device)
    ctx.extra = {}
    outputs = model(batch["input"])
    loss = config_loss(outputs, batch["maps"], batch["label"], ctx.config)
    total = method.batch_loss(ctx, batch, outputs, loss)
    optimiser.zero_grad(set_to_none=True)
    total.backward()
    method.after_backward(ctx)
    optimiser.step()
    method.after_step(ctx)
    ctx.step += 1
    return float(total.detach())


def validate(model, dataset, collate, device: torch.device, workers: int) -> dict:
    """Accuracies of ``model`` on one validation or test set (:func:`.evaluate.evaluate`)."""
    return evaluate(model, dataset, collate, device, workers=workers)


def _optimiser(model, config: TrainConfig, resume: Optional[TaskState]):
    """A fresh Adam, or the one of the checkpoint's task state."""
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr)
    if resume is not None:
        try:
            optimiser.load_state_dict(resume.optimiser)
        except (RuntimeError, KeyError, TypeError, ValueError, IndexError) as exc:
            raise TrainError(
                f"checkpoint optimiser state does not fit this run "
                f"({type(exc).__name__}); delete the checkpoint to start over"
            ) from None
    return optimiser


def train_epoch(
    model, method, ctx: TaskContext, optimiser, collate, workers: int, epoch: int, desc: str,
    after_batch: Optional[Callable[[int], None]] = None,
) -> tuple:  # fmt: skip
    """One pass over the task's training set in its seeded order for ``epoch``.

    ``after_batch(images)`` is called after each step with the images it trained on (the online
    protocol measures its curve there). Returns (learning rate, mean loss or None, seconds).
    """
    config, train = ctx.config, ctx.train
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
    batches = progress(
        _loader(train, collate, config, order, workers), desc=desc, unit="batch", leave=False
    )
    for batch in batches:
        losses.append(train_step(model, method, ctx, optimiser, batch))
        if after_batch is not None:
            after_batch(len(batch["label"]))
        check_stop()
    check_stop()  # a stop signal dropped while the loader shut its workers down
    if ctx.device.type == "cuda":
        torch.cuda.synchronize(ctx.device)
    seconds = time.perf_counter() - started
    return lr, (float(np.mean(losses)) if losses else None), seconds


def _eta(clock: Optional[RunClock]) -> str:
    return clock.eta() if clock is not None else ""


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
    resume: "TaskState | dict | None" = None,
    save: Optional[Callable[[TaskState], None]] = None,
    clock: Optional[RunClock] = None,
    after_batch: Optional[Callable[[int], None]] = None,
    heads=None,
):
    """Train one task; restore its best-validation weights.

    ``resume`` is the task state of a checkpoint (continue after its last epoch);
    ``save(task_state)`` is called after each epoch with the :class:`~.state.TaskState`;
    ``clock``, the run's :class:`RunClock`, shows its estimate of the whole run's remaining
    time in the epoch lines; ``after_batch`` is passed to :func:`train_epoch`; ``heads``, the
    run's :class:`~.heads.ClassHeads`, scores the validation by the build's class head.

    Returns
    -------
    (best val scores, epoch log, epoch timings)
    """
    if isinstance(resume, dict):
        resume = TaskState.from_dict(resume)
    optimiser = _optimiser(model, config, resume)
    state = resume or TaskState(0, {}, None, None, [], [], {}, {})
    state.log, state.times = list(state.log), list(state.times)
    for epoch in range(state.epoch, config.epochs):
        check_stop()
        eta = _eta(clock)
        desc = f"{label} epoch {epoch + 1}/{config.epochs}" + (f" ({eta})" if eta else "")
        lr, loss, seconds = train_epoch(
            model, method, ctx, optimiser, collate, workers, epoch, desc, after_batch
        )
        scores = (
            heads.evaluate(model, val, ctx.task_id, ctx.position, collate, ctx.device, workers)
            if heads is not None
            else validate(model, val, collate, ctx.device, workers)
        )
        state.log.append({"epoch": epoch, "lr": lr, "loss": loss, "val": scores})
        speed = len(ctx.train) / max(seconds, 1e-9)
        state.times.append({"epoch": epoch, "seconds": seconds, "images_per_second": speed})
        if clock is not None:
            clock.tick()
        eta = _eta(clock)
        echo(
            f"{label} epoch {epoch + 1}/{config.epochs}: loss {loss:.4f}, "
            f"val 1-GA {100 * scores['one_grasp']:.1f}%, {seconds:.2f} s/epoch, "
            f"{speed:.1f} images/s" + (f", {eta}" if eta else "")
        )
        if state.best is None or scores["one_grasp"] > state.best["one_grasp"]:
            state.best, state.best_model = scores, copy.deepcopy(model.state_dict())
        state.epoch = epoch + 1
        if save is not None:
            state.optimiser, state.rng = optimiser.state_dict(), rng_state(ctx)
            state.method = method.task_state_dict()
            save(state)
    model.load_state_dict(state.best_model)
    return state.best, state.log, state.times
