"""A-GEM (Chaudhry et al. 2019).

After the backward pass of the current batch, a reference gradient g_ref is
computed on a buffer mini-batch; when g·g_ref < 0 the update is projected,
``g ← g − (g·g_ref / g_ref·g_ref) g_ref``, over all trainable parameters
flattened into one vector. No hyperparameter besides the buffer.
"""

import torch

from ..loss import config_loss
from .base import Method, trainable


def agem_project(g: torch.Tensor, g_ref: torch.Tensor) -> torch.Tensor:
    """Project the flat gradient ``g`` (P,) so that it does not oppose ``g_ref`` (P,)."""
    dot = torch.dot(g, g_ref)
    if dot >= 0:
        return g
    return g - (dot / torch.dot(g_ref, g_ref).clamp_min(1e-30)) * g_ref


def _flat_grad(params) -> torch.Tensor:
    return torch.cat(
        [(p.grad if p.grad is not None else torch.zeros_like(p)).flatten() for p in params]
    )


class AGEM(Method):
    name = "agem"

    def after_backward(self, ctx):
        memory = self.memory_batch(ctx)
        if memory is None:
            return
        params = trainable(ctx.model)
        g = _flat_grad(params)
        ctx.model.zero_grad(set_to_none=True)
        out = ctx.model(memory["input"], task=memory.get("task"))
        config_loss(out, memory["maps"], memory["label"], self.config).backward()
        g_ref = _flat_grad(params)
        projected = agem_project(g, g_ref)
        ctx.extra["agem_projected"] = float(not torch.equal(projected, g))
        offset = 0
        for p in params:
            n = p.numel()
            p.grad = projected[offset : offset + n].view_as(p).clone()
            offset += n
