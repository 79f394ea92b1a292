"""PodNet's distillation (Douillard et al. 2020), without and with memory.

POD-spatial on the intermediate features (encoder convs 1–3, residual blocks
1, 3, 5, decoder transposed convs 1–2: ``model.FEATURE_NAMES``): each feature
(B, C, H, W) → squares summed along width and along height, concatenated,
L2-normalised per image; L2 distance to the frozen previous model's, averaged
over the batch and the layers. POD-flat: 1 − cosine of the pooled (B, 128)
embeddings. Distillation = POD-spatial + POD-flat; loss = (1/t)·current +
(1 − 1/t)·distillation, on the current batch (``podnet``) or on a buffer
mini-batch (``podnet-mem``).
"""

import torch

from ..loss import pod_flat, pod_spatial
from .base import DistillOnMemory
from .lwf import LwF


def pod_distillation(model, old_model, inputs) -> torch.Tensor:
    """POD-spatial + POD-flat between ``model`` and ``old_model`` on ``inputs``."""
    new = model(inputs, return_features=True)
    with torch.no_grad():
        old = old_model(inputs, return_features=True)
    return pod_spatial(new["features"], old["features"]) + pod_flat(
        new["embedding"], old["embedding"]
    )


class PodNet(LwF):
    """LwF's frozen previous model, with PodNet's pooled-feature term instead of LwF's (no
    temperature)."""

    name = "podnet"

    def __init__(self, config, buffer_per_task=None):
        super().__init__(config, temperature=None, buffer_per_task=buffer_per_task)

    def distillation_term(self, ctx, batch, outputs, inputs) -> torch.Tensor:
        # needs the intermediate features, so it always runs its own forward pass
        return pod_distillation(ctx.model, self.old_model, inputs)


class PodNetMemory(DistillOnMemory, PodNet):
    name = "podnet-mem"
