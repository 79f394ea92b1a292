"""Synaptic Intelligence (Zenke et al. 2017).

During a task, after every optimiser step, ``ω += −g · Δθ_step`` where g is the
gradient used by that step. At the task's end
``Ω += ω / (Δθ_task² + ξ)``, with Δθ_task the parameter change over the task
(from its start to the restored best checkpoint), clipped at 0; ω is reset
and θ* = θ.
The loss gains ``c · Σ Ω (θ − θ*)²``.
"""

import torch

from .base import Method, quadratic_penalty, snapshot


class SI(Method):
    """SI with strength ``si_c`` (c) and damping ``si_xi`` (ξ)."""

    name = "si"

    def __init__(self, config, si_c: float, si_xi: float):
        super().__init__(config)
        self.si_c, self.si_xi = si_c, si_xi
        self.omega = {}  # Ω: importances, updated only at task ends
        self.anchor = {}  # θ*
        self._path = {}  # ω: running path integral within the task
        self._start = {}
        self._before = {}
        self._grad = {}

    def penalty(self, model) -> torch.Tensor:
        return quadratic_penalty(model, self.omega, self.anchor)

    def before_task(self, ctx):
        self._start = snapshot(ctx.model)
        self._path = {n: torch.zeros_like(p) for n, p in self._start.items()}

    def batch_loss(self, ctx, batch, outputs, loss):
        if not self.omega:
            return loss
        penalty = self.penalty(ctx.model)
        ctx.extra["si_penalty"] = float(penalty.detach())
        return loss + self.si_c * penalty

    def after_backward(self, ctx):
        self._before = snapshot(ctx.model)
        self._grad = {
            n: p.grad.detach().clone()
            for n, p in ctx.model.named_parameters()
            if p.requires_grad and p.grad is not None
        }

    def after_step(self, ctx):
        for name, p in ctx.model.named_parameters():
            if name in self._grad:
                self._path[name] -= self._grad[name] * (p.detach() - self._before[name])

    def after_task(self, ctx):
        super().after_task(ctx)
        xi = self.si_xi
        for name, p in ctx.model.named_parameters():
            if name not in self._path:
                continue
            delta = p.detach() - self._start[name]
            # A negative path integral (momentum fighting the gradient) would
            # reward moving away from θ*; importances are clipped at 0.
            update = (self._path[name] / (delta.pow(2) + xi)).clamp(min=0)
            self.omega[name] = self.omega[name] + update if name in self.omega else update
        self._path = {n: torch.zeros_like(v) for n, v in self._path.items()}
        self.anchor = snapshot(ctx.model)

    def state_dict(self):
        state = super().state_dict()
        state.update(omega=self.omega, anchor=self.anchor)
        return state

    def load_state_dict(self, state):
        super().load_state_dict(state)
        self.omega = dict(state["omega"])
        self.anchor = dict(state["anchor"])

    def task_state_dict(self):
        return {"path": self._path}

    def load_task_state_dict(self, state):
        if set(state["path"]) != set(self._path):
            raise KeyError("path")
        self._path = dict(state["path"])
