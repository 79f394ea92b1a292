"""Online EWC (Schwarz et al. 2018 form of Kirkpatrick et al. 2017).

After each task, the empirical diagonal Fisher of the training loss,
``F_new = mean_n (∂L_n/∂θ)²`` over the task's training images (one image per
backward pass, BN in eval mode), is folded into a running sum
``F ← γ·F + F_new`` and the anchor becomes θ* = θ. During later tasks the loss
gains ``λ · Σ F (θ − θ*)²``.
"""

import numpy as np
import torch

from ..config import derive_seed
from ..loss import grasp_loss
from .base import Method, quadratic_penalty, snapshot, to_device, trainable


def empirical_fisher(
    model, dataset, collate, device, class_weight: float, indices, positive_weight: float = 0.0
) -> dict:
    """Mean squared per-image gradient of the training loss, by parameter name."""
    was_training = model.training
    model.eval()
    names = [n for n, p in model.named_parameters() if p.requires_grad]
    fisher = {n: torch.zeros_like(p) for n, p in model.named_parameters() if p.requires_grad}
    for i in indices:
        batch = to_device(collate([dataset[int(i)]]), device)
        model.zero_grad(set_to_none=True)
        outputs = model(batch["input"])
        grasp_loss(outputs, batch["maps"], batch["label"], class_weight, positive_weight).backward()
        for name, p in zip(names, trainable(model)):
            if p.grad is not None:
                fisher[name] += p.grad.detach().pow(2)
    model.zero_grad(set_to_none=True)
    model.train(was_training)
    return {n: f / max(len(indices), 1) for n, f in fisher.items()}


class EWC(Method):
    """Online EWC with strength ``ewc_lambda`` (λ), Fisher decay ``ewc_gamma`` (γ) and
    ``ewc_fisher_samples`` training images per Fisher (None: all)."""

    name = "ewc"

    def __init__(self, config, ewc_lambda: float, ewc_gamma: float, ewc_fisher_samples=None):
        super().__init__(config)
        self.ewc_lambda, self.ewc_gamma = ewc_lambda, ewc_gamma
        self.fisher_samples = ewc_fisher_samples
        self.fisher = {}
        self.anchor = {}

    def penalty(self, model) -> torch.Tensor:
        """Σ F (θ − θ*)² (without λ)."""
        return quadratic_penalty(model, self.fisher, self.anchor)

    def batch_loss(self, ctx, batch, outputs, loss):
        if not self.fisher:
            return loss
        penalty = self.penalty(ctx.model)
        ctx.extra["ewc_penalty"] = float(penalty.detach())
        return loss + self.ewc_lambda * penalty

    def after_task(self, ctx):
        super().after_task(ctx)
        n = len(ctx.train)
        limit = self.fisher_samples
        if limit is None or limit >= n:
            indices = np.arange(n)
        else:
            rng = np.random.default_rng(derive_seed(self.config.seed, "fisher", ctx.task_id))
            indices = np.sort(rng.choice(n, size=limit, replace=False))
        new = empirical_fisher(
            ctx.model,
            ctx.train,
            ctx.collate,
            ctx.device,
            self.config.class_weight,
            indices,
            self.config.positive_weight,
        )
        gamma = self.ewc_gamma
        self.fisher = {
            k: (gamma * self.fisher[k] + v if k in self.fisher else v) for k, v in new.items()
        }
        self.anchor = snapshot(ctx.model)

    def state_dict(self):
        state = super().state_dict()
        state.update(fisher=self.fisher, anchor=self.anchor)
        return state

    def load_state_dict(self, state):
        super().load_state_dict(state)
        self.fisher = dict(state["fisher"])
        self.anchor = dict(state["anchor"])
