"""Learning without Forgetting (Li & Hoiem 2016), without and with memory.

The model as it was at the start of the task (the previous task's selected
checkpoint) is frozen in eval mode and labels the inputs: its four maps
(smooth-L1 targets) and its class logits (KL at temperature T = 2, × T²).
Without memory the inputs are the current batch; with memory (``lwf-mem``)
they are a buffer mini-batch. Loss = (1/t)·current + (1 − 1/t)·distillation,
t = tasks seen so far (the paper, after van de Ven & Tolias).
"""

import copy

import torch

from ..loss import distill_outputs
from .base import DistillOnMemory, Method, mix


def frozen_copy(model: torch.nn.Module) -> torch.nn.Module:
    """A deep copy in eval mode with gradients off: the "old model"."""
    old = copy.deepcopy(model)
    old.eval()
    for p in old.parameters():
        p.requires_grad_(False)
    return old


class LwF(Method):
    """LwF with the class distillation at softmax ``temperature`` (T); with memory,
    ``buffer_per_task`` images kept per finished task."""

    name = "lwf"

    def __init__(self, config, temperature: float, buffer_per_task=None):
        super().__init__(config, buffer_per_task)
        self.temperature = temperature
        self.old_model = None

    def before_task(self, ctx):
        self.old_model = frozen_copy(ctx.model) if ctx.position > 0 else None

    def distillation(self, model, old_model, inputs) -> torch.Tensor:
        """LwF term on ``inputs`` (B, 4, S, S): 0 when both models are equal."""
        new = model(inputs)
        with torch.no_grad():
            old = old_model(inputs)
        return distill_outputs(new, old, self.temperature, self.config.class_weight)

    def distill_inputs(self, ctx, batch):
        return batch["input"]

    def distillation_term(self, ctx, batch, outputs, inputs) -> torch.Tensor:
        """The distillation loss on ``inputs``; subclasses change the term, not the loop."""
        if inputs is batch["input"]:
            # reuse the forward pass already made on the current batch
            with torch.no_grad():
                old = self.old_model(inputs)
            return distill_outputs(outputs, old, self.temperature, self.config.class_weight)
        return self.distillation(ctx.model, self.old_model, inputs)

    def batch_loss(self, ctx, batch, outputs, loss):
        if self.old_model is None:
            return loss
        inputs = self.distill_inputs(ctx, batch)
        if inputs is None:
            return loss
        term = self.distillation_term(ctx, batch, outputs, inputs)
        ctx.extra["distill"] = float(term.detach())
        return mix(ctx.seen, loss, term)


class LwFMemory(DistillOnMemory, LwF):
    name = "lwf-mem"
