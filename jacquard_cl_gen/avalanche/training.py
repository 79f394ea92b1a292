"""What a stock Avalanche strategy needs to train a grasp model: one output tensor, the grasp
loss on the flat targets, and the augmentation of each epoch.

A strategy hands the model's output (``mb_output``) to the criterion, to its own plugins
(LwF slices it as ``out[:, classes]``, the accuracy metrics take its argmax) and to the
evaluator, so the model's output is one tensor too: :class:`GraspModel` returns
``cat([logits (B, C), maps.flatten(1) (B, 4·S·S)], 1)``. Its leading columns are the class
logits, which is what Avalanche's classification code expects of an output; LwF therefore
distils the class head (Avalanche's LwF is a classifier's) and not the maps, unlike
``jcl-gen train --method lwf``.
"""

from __future__ import annotations

import torch
from torch import nn

from avalanche.core import SupervisedPlugin

from ..train.loss import grasp_loss
from .benchmark import batched_loader, split_target


class GraspModel(nn.Module):
    """A grasp network whose output is one tensor (logits, then the four maps flattened).

    Parameters
    ----------
    model : nn.Module
        Returns a dict with ``maps`` (B, 4, S, S) and ``logits`` (B, C), as
        :class:`jacquard_cl_gen.train.model.GraspNet` does.

    The wrapped network is ``self.model`` (its ``state_dict()`` is the one
    ``jcl-gen`` weights files hold); :func:`split_output` undoes the packing.
    """

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.model(x)
        return torch.cat([out["logits"], out["maps"].flatten(1)], dim=1)


def split_output(output: torch.Tensor, size: int) -> dict:
    """``{"maps": (B, 4, S, S), "logits": (B, C)}`` of a :class:`GraspModel` output ``(B, C + 4·S·S)``."""
    classes = output.shape[1] - 4 * size * size
    if classes < 1:
        raise ValueError(
            f"output of {output.shape[1]} columns holds no logits besides 4 maps of {size}²"
        )
    return {"maps": output[:, classes:].reshape(-1, 4, size, size), "logits": output[:, :classes]}


class GraspCriterion(nn.Module):
    """The trainer's loss (:func:`jacquard_cl_gen.train.loss.grasp_loss`) on packed outputs and targets.

    Parameters
    ----------
    class_weight : float
        Weight of the class cross-entropy (``jcl-gen train --class-weight``, default 1).
    positive_weight : float
        Weight of the grasp-pixel angle and width terms (default 0, the public loss).

    ``criterion(output (B, C + 4·S·S), target (B, 1 + 4·S·S))`` -> scalar: ``S`` is read from
    the target, ``C`` from the output.
    """

    def __init__(self, class_weight: float = 1.0, positive_weight: float = 0.0):
        super().__init__()
        self.class_weight = float(class_weight)
        self.positive_weight = float(positive_weight)

    def forward(self, output: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        size = int(round(((target.shape[1] - 1) / 4) ** 0.5))
        if 1 + 4 * size * size != target.shape[1]:
            raise ValueError(
                f"target of {target.shape[1]} columns is not a label and 4 square maps"
            )
        maps, labels = split_target(target, size)
        return grasp_loss(
            split_output(output, size), maps, labels, self.class_weight, self.positive_weight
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
