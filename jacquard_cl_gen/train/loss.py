"""Training loss and the distillation terms shared by LwF and PodNet.

All losses are means over pixels (maps) or samples (logits): scalar tensors.
"""

import torch
import torch.nn.functional as F

from ..errors import ArgumentError


def grasp_loss(
    outputs: dict,
    maps: torch.Tensor,
    labels: torch.Tensor,
    class_weight: float = 1.0,
    positive_weight: float = 0.0,
    reduction: str = "mean",
) -> torch.Tensor:
    """Map smooth-L1 losses + ``positive_weight`` × grasp-pixel terms + ``class_weight`` × CE.

    ``L = Σ_maps mean_all(smooth-L1) + positive_weight · Σ_{cos, sin, width} mean_pos(smooth-L1)
    + class_weight · CE``. The first sum is GR-ConvNet's public loss (a mean over every pixel
    and image of the batch). ``mean_pos`` is the mean over the pixels whose quality target is
    positive (the compact grasp regions of the whole batch; 0 when the batch has none): about
    1 % of the pixels, so in the first sum the angle and width targets of the grasps weigh
    ~100× less than the constant background (cos 1, sin 0, width 0) and the angle is learnt
    last, if at all (``docs/training.md``, *Why the reference loss did not learn angles*).

    Parameters
    ----------
    outputs : dict
        The network's output: ``maps`` (B, 4, S, S), ``logits`` (B, C).
    maps : (B, 4, S, S) float32
        Targets: quality, cos 2φ, sin 2φ, width / W.
    labels : (B,) int64
    class_weight : float
        Weight of the class cross-entropy (the paper's class head).
    positive_weight : float
        Weight of the grasp-pixel angle and width terms; 0 = the public loss alone.
    reduction : {"mean", "none"}
        ``"mean"``: the scalar above. ``"none"``: one loss per sample, ``(B,)``, each term a
        mean over that sample's pixels (its own grasp pixels for ``mean_pos``); their mean is
        the scalar when ``positive_weight`` is 0 (Avalanche's MIR ranks samples by it).
    """
    if reduction == "none":
        return _per_sample_grasp_loss(outputs, maps, labels, class_weight, positive_weight)
    if reduction != "mean":
        raise ArgumentError(f"grasp_loss: reduction must be 'mean' or 'none', got {reduction!r}")
    per_pixel = F.smooth_l1_loss(outputs["maps"], maps, reduction="none")
    loss = per_pixel.mean(dim=(0, 2, 3)).sum()
    if positive_weight:
        positive = (maps[:, :1] > 0).to(per_pixel.dtype)
        count = positive.sum().clamp(min=1.0)
        loss = loss + positive_weight * (per_pixel[:, 1:] * positive).sum() / count
    return loss + class_weight * F.cross_entropy(outputs["logits"], labels)


def _per_sample_grasp_loss(outputs, maps, labels, class_weight, positive_weight) -> torch.Tensor:
    per_pixel = F.smooth_l1_loss(outputs["maps"], maps, reduction="none")
    loss = per_pixel.mean(dim=(2, 3)).sum(dim=1)
    if positive_weight:
        positive = (maps[:, :1] > 0).to(per_pixel.dtype)
        count = positive.sum(dim=(1, 2, 3)).clamp(min=1.0)
        loss = loss + positive_weight * (per_pixel[:, 1:] * positive).sum(dim=(1, 2, 3)) / count
    return loss + class_weight * F.cross_entropy(outputs["logits"], labels, reduction="none")


def config_loss(outputs: dict, maps: torch.Tensor, labels: torch.Tensor, config) -> torch.Tensor:
    """:func:`grasp_loss` with the weights of a :class:`~.config.TrainConfig`."""
    return grasp_loss(outputs, maps, labels, config.class_weight, config.positive_weight)


def distill_outputs(
    new: dict, old: dict, temperature: float = 2.0, class_weight: float = 1.0
) -> torch.Tensor:
    """LwF distillation: smooth-L1 of the maps to the old maps + KL of tempered logits.

    ``old`` is treated as a constant target. The KL term is multiplied by T²
    (Hinton et al.) so that its gradient scale does not depend on T.
    """
    maps = F.smooth_l1_loss(new["maps"], old["maps"].detach(), reduction="none")
    maps = maps.mean(dim=(0, 2, 3)).sum()
    t = temperature
    kl = (
        F.kl_div(
            F.log_softmax(new["logits"] / t, dim=1),
            F.log_softmax(old["logits"].detach() / t, dim=1),
            reduction="batchmean",
            log_target=True,
        )
        * t
        * t
    )
    return maps + class_weight * kl


def _pod_embed(feature: torch.Tensor) -> torch.Tensor:
    """Width- and height-pooled sums of squares, concatenated and L2-normalised: (B, C·(H+W))."""
    squared = feature.pow(2)
    pooled = torch.cat([squared.sum(dim=3).flatten(1), squared.sum(dim=2).flatten(1)], dim=1)
    return F.normalize(pooled, dim=1)


def pod_spatial(new_features, old_features) -> torch.Tensor:
    """POD-spatial: mean over layers of the batch-mean L2 distance of pooled embeddings."""
    distances = [
        (_pod_embed(n) - _pod_embed(o.detach())).norm(dim=1).mean()
        for n, o in zip(new_features, old_features)
    ]
    return torch.stack(distances).mean()


def pod_flat(new_embedding: torch.Tensor, old_embedding: torch.Tensor) -> torch.Tensor:
    """POD-flat: batch mean of 1 − cosine similarity of the pooled (B, 128) embeddings."""
    return (1 - F.cosine_similarity(new_embedding, old_embedding.detach(), dim=1)).mean()
