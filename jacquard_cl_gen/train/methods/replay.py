"""Memory replay: fine-tuning plus a buffer mini-batch at every step.

Loss = (1/t)·L(current batch) + (1 − 1/t)·L(buffer batch), t = tasks seen so
far; the buffer keeps ``buffer_per_task`` random training images of each
finished task.
"""

from ..loss import config_loss
from .base import Method, mix


class Replay(Method):
    name = "replay"

    def batch_loss(self, ctx, batch, outputs, loss):
        memory = self.memory_batch(ctx)
        if memory is None:
            return loss
        out = ctx.model(memory["input"], task=memory.get("task"))
        memory_loss = config_loss(out, memory["maps"], memory["label"], self.config)
        ctx.extra["memory_loss"] = float(memory_loss.detach())
        return mix(ctx.seen, loss, memory_loss)
