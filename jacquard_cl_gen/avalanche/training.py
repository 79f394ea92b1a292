"""What a stock Avalanche strategy needs to train a grasp model: one output tensor with a
features method, the grasp loss on the packed targets, and the augmentation of each epoch.

A strategy hands the model's output (``mb_output``) to the criterion, to its own plugins
(LwF slices it as ``out[:, classes]``, the accuracy metrics take its argmax) and to the
evaluator, so the model's output is one tensor too: :class:`GraspModel` returns
``cat([logits (B, C), maps.flatten(1) (B, 4·S·S)], 1)`` (:mod:`.packing`). Its leading columns
are the class logits, which is what Avalanche's classification code expects of an output; LwF
therefore distils the class head (Avalanche's LwF is a classifier's) and not the maps, unlike
``jcl-gen train --method lwf``.
"""

from __future__ import annotations

import torch
from torch import nn

from avalanche.core import SupervisedPlugin
from avalanche.models.base_model import BaseModel

from .benchmark import batched_loader
from .packing import packed_grasp_loss, split_output

__all__ = ["GraspModel", "GraspCriterion", "GraspPlugin", "split_output"]


class GraspModel(nn.Module, BaseModel):
    """A grasp network whose output is one tensor (logits, then the four maps flattened).

    Parameters
    ----------
    model : nn.Module
        Returns a dict with ``maps`` (B, 4, S, S) and ``logits`` (B, C), as
        :class:`jacquard_cl_gen.train.model.GraspNet` does.

    The wrapped network is ``self.model`` (its ``state_dict()`` is the one
    ``jcl-gen`` weights files hold); :func:`split_output` undoes the packing. As an Avalanche
    ``BaseModel`` it has :meth:`get_features` (what LFL keeps close to the previous model's).
    """

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.model(x)
        return torch.cat([out["logits"], out["maps"].flatten(1)], dim=1)

    def get_features(self, x: torch.Tensor) -> torch.Tensor:
        """The features both heads read, ``(B, F)``: the wrapped network's own ``get_features``
        where it has one, else GraspNet's last residual block (``return_features=True``,
        feature ``res5``, ``(B, 128, S/4, S/4)``) flattened."""
        own = getattr(self.model, "get_features", None)
        if callable(own):
            return own(x)
        from ..train.model import FEATURE_NAMES

        features = self.model(x, return_features=True)["features"]
        return features[FEATURE_NAMES.index("res5")].flatten(1)


class GraspCriterion(nn.Module):
    """The trainer's loss (:func:`jacquard_cl_gen.train.loss.grasp_loss`) on packed outputs and targets.

    Parameters
    ----------
    class_weight : float
        Weight of the class cross-entropy (``jcl-gen train --class-weight``, default 1).
    positive_weight : float
        Weight of the grasp-pixel angle and width terms (default 0, the public loss).
    reduction : {"mean", "none"}
        ``"none"`` gives one loss per sample, ``(B,)``: Avalanche's MIR sets it to rank its
        buffer, as it would on ``CrossEntropyLoss``.

    ``criterion(output (B, C + 4·S·S), target (B, 2 + 4·S·S))`` -> scalar: ``S`` is read from
    the target, ``C`` from the output.
    """

    def __init__(
        self, class_weight: float = 1.0, positive_weight: float = 0.0, reduction: str = "mean"
    ):
        super().__init__()
        self.class_weight = float(class_weight)
        self.positive_weight = float(positive_weight)
        self.reduction = reduction

    def forward(self, output: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return packed_grasp_loss(
            output, target, self.class_weight, self.positive_weight, self.reduction
        )


class GraspPlugin(SupervisedPlugin):
    """Draws the augmentation of the strategy's epoch before each training epoch, and makes
    the strategy's loaders fetch whole batches.

    Without it every epoch of a task would see the same rotations and zooms. The epoch is the
    one within the experience (``strategy.clock.train_exp_epochs``), as in ``jcl-gen train``.
    The training loader (once the other plugins, Replay's among them, have made theirs) and
    the evaluation loader go through :func:`~jacquard_cl_gen.avalanche.benchmark.batched_loader`:
    Avalanche's own loaders would otherwise draw every item's maps alone.
    """

    def __init__(self, benchmark):
        super().__init__()
        self.clock = benchmark._grasp_clock

    def before_training_epoch(self, strategy, **kwargs):
        self.clock.epoch = int(strategy.clock.train_exp_epochs)
        batched_loader(getattr(strategy, "dataloader", None))

    def before_eval_exp(self, strategy, **kwargs):
        batched_loader(getattr(strategy, "dataloader", None))
