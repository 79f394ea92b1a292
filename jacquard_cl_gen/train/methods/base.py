"""The plugin interface: named hooks around the one training loop.

The loop (``train/loop.py``) calls, for each task::

    before_task(ctx)
    for each step:  loss = batch_loss(ctx, batch, outputs, loss)   # add a term
                    loss.backward(); after_backward(ctx)           # gradient surgery
                    optimiser.step(); after_step(ctx)
    (best-validation checkpoint restored)
    after_task(ctx)

A method keeps whatever it needs between tasks and returns it from
``state_dict`` so that a run resumes exactly; what it accumulates inside a
task (SI's path integral) it returns from ``task_state_dict``, which the
loop stores in each epoch's checkpoint. Anything derivable from the model at
the start of a task (LwF's frozen previous model, SI's start weights) is
rebuilt in ``before_task`` instead of being stored: a run resumed inside a
task calls ``before_task`` on the task's start weights, then
``load_task_state_dict``. States hold tensors, containers, numbers and
strings only (checkpoints are read with ``weights_only=True``).
"""

from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np
import torch

from ..buffer import ReplayBuffer
from ..config import TrainConfig


@dataclass
class TaskContext:
    """What a hook may look at. ``position`` is 0-based; ``seen`` = position + 1 (the paper's t)."""

    model: torch.nn.Module
    config: TrainConfig
    device: torch.device
    position: int
    task_id: str
    train: object
    rng: np.random.Generator
    dataset_of: object  # task id -> that task's training dataset
    collate: object
    order: tuple = ()  # the run's task ids in training order (a task's head is its position)
    step: int = 0
    extra: Dict[str, float] = field(default_factory=dict)

    @property
    def seen(self) -> int:
        return self.position + 1


def to_device(batch: dict, device: torch.device) -> dict:
    """Move the stacked tensors of a collated batch to ``device``."""
    return {
        k: (v.to(device, non_blocking=True) if torch.is_tensor(v) else v) for k, v in batch.items()
    }


def trainable(model: torch.nn.Module) -> List[torch.nn.Parameter]:
    return [p for p in model.parameters() if p.requires_grad]


def snapshot(model: torch.nn.Module) -> Dict[str, torch.Tensor]:
    """Detached copies of the trainable parameters, by name."""
    return {n: p.detach().clone() for n, p in model.named_parameters() if p.requires_grad}


def quadratic_penalty(
    model: torch.nn.Module, importance: Dict[str, torch.Tensor], anchor: Dict[str, torch.Tensor]
) -> torch.Tensor:
    """Σ importance · (θ − θ*)² over the parameters named in ``importance`` (EWC, SI)."""
    total = None
    for name, p in model.named_parameters():
        if name in importance:
            term = (importance[name] * (p - anchor[name]).pow(2)).sum()
            total = term if total is None else total + term
    if total is None:
        return torch.zeros((), device=next(model.parameters()).device)
    return total


class Method:
    """Fine-tuning: every hook does nothing. Subclasses override the hooks they need.

    A plugin is built as ``Plugin(config, **hyperparameters)``: the run's config and the values
    of the hyperparameters its catalogue entry declares, as keywords (a memory method's
    ``buffer_per_task`` reaches this constructor, which makes the replay buffer).
    """

    name = "finetune"

    def __init__(self, config: TrainConfig, buffer_per_task: Optional[int] = None):
        self.config = config
        self.buffer: Optional[ReplayBuffer] = (
            ReplayBuffer(buffer_per_task, config.seed) if buffer_per_task is not None else None
        )

    @property
    def joint(self) -> bool:
        """One training stage over all tasks at once (the catalogue entry's ``joint``)."""
        return self.config.entry.joint

    # hooks --------------------------------------------------------------
    def before_task(self, ctx: TaskContext) -> None:
        pass

    def batch_loss(
        self, ctx: TaskContext, batch: dict, outputs: dict, loss: torch.Tensor
    ) -> torch.Tensor:
        return loss

    def after_backward(self, ctx: TaskContext) -> None:
        pass

    def after_step(self, ctx: TaskContext) -> None:
        pass

    def after_task(self, ctx: TaskContext) -> None:
        if self.buffer is not None:
            self.buffer.add_task(ctx.task_id, len(ctx.train))

    # helpers -------------------------------------------------------------
    def memory_batch(self, ctx: TaskContext) -> Optional[dict]:
        """A collated mini-batch from the buffer on ``ctx.device``, or None when it is empty;
        for a multi-head model with ``task``, each sample's head (``model(x, task=...)``)."""
        if self.buffer is None or len(self.buffer) == 0:
            return None
        tasks: list = []
        items = self.buffer.sample(ctx.rng, self.config.batch_size, ctx.dataset_of, tasks=tasks)
        batch = ctx.collate(items)
        if getattr(ctx.model, "task_heads", None) is not None:  # each sample's own task head
            batch["task"] = torch.tensor([ctx.order.index(t) for t in tasks], dtype=torch.int64)
        return to_device(batch, ctx.device)

    # state ---------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"buffer": self.buffer.state_dict() if self.buffer is not None else None}

    def load_state_dict(self, state: dict) -> None:
        if self.buffer is not None and state.get("buffer") is not None:
            self.buffer.load_state_dict(state["buffer"])

    def task_state_dict(self) -> dict:
        """What the method accumulated since ``before_task`` (nothing by default)."""
        return {}

    def load_task_state_dict(self, state: dict) -> None:
        """Restore :meth:`task_state_dict` after ``before_task`` on a resumed task."""


class DistillOnMemory:
    """Mixin for the *with memory* variants: the old model labels buffer samples (old data)."""

    def distill_inputs(self, ctx: TaskContext, batch: dict):
        memory = self.memory_batch(ctx)
        return None if memory is None else memory["input"]


def mix(seen: int, current: torch.Tensor, other: torch.Tensor) -> torch.Tensor:
    """The paper's weighting (van de Ven & Tolias): (1/t)·current + (1 − 1/t)·other."""
    return current / seen + (1.0 - 1.0 / seen) * other
