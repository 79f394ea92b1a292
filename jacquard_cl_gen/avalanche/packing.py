"""The packed output and target of a stock Avalanche strategy on a grasp model.

A strategy hands the model's output (``mb_output``) to the criterion, to its plugins and to the
evaluator as one tensor: :class:`~jacquard_cl_gen.avalanche.GraspModel` returns
``cat([logits (B, C), maps.flatten(1) (B, 4·S·S)], 1)`` (:func:`split_output` undoes it). It moves
``batch[1]`` (``strategy.mb_y``) as one tensor and hands it to the criterion, so the maps travel in
the target, a :class:`GraspTarget` ``(B, 2 + 4·S·S)``::

    column 0          the class label (an integer in float32)
    column 1          the sample's position in its task's split (an integer in float32: exact
                      below 2**24), by which the evaluation places each prediction
    columns 2 ...     quality, cos 2φ, sin 2φ, width / W at the network size S, flattened

Some stock code treats ``mb_y`` as a vector of class labels instead of passing it to the
criterion: DER adds ``F.cross_entropy(output, mb_y)`` terms, ER_ACE's asymmetric loss takes
``torch.unique(mb_y)`` and ``F.one_hot(mb_y)``, MIR drops the classes of ``torch.unique(mb_y)``
from its buffer. A :class:`GraspTarget` answers those three calls in grasp terms and is an
ordinary tensor otherwise:

- ``F.cross_entropy(output, target)`` is the grasp loss of the packed output
  (:class:`~jacquard_cl_gen.avalanche.GraspCriterion` with its default weights);
- ``torch.unique(target)`` and ``F.one_hot(target, n)`` are those of the class labels.

Rows, batches and concatenations of a target stay targets (indexing, ``torch.stack``,
``torch.cat``, ``.to``, ``.clone``, ...); anything else gives a plain tensor.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from ..errors import ArgumentError
from ..train.loss import grasp_loss

#: columns before the maps: the class label, the sample's index
HEAD = 2


def target_width(size: int) -> int:
    """Columns of a packed target at network size ``size``: ``2 + 4·S·S``."""
    return HEAD + 4 * size * size


def target_size(target: torch.Tensor) -> int:
    """The network size ``S`` of a batch of packed targets ``(B, 2 + 4·S·S)``.

    Raises
    ------
    ArgumentError
        The width is not two columns and four square maps.
    """
    columns = target.shape[-1]
    size = int(round(((columns - HEAD) / 4) ** 0.5))
    if size < 1 or target_width(size) != columns:
        raise ArgumentError(
            f"target of {columns} columns is not a label, an index and 4 square maps"
        )
    return size


def empty_targets(count: int, size: int) -> GraspTarget:
    """An uninitialised ``(count, 2 + 4·S·S)`` float32 :class:`GraspTarget`."""
    return torch.Tensor._make_subclass(
        GraspTarget, torch.empty((count, target_width(size)), dtype=torch.float32)
    )


def split_output(output: torch.Tensor, size: int) -> dict:
    """``{"maps": (B, 4, S, S), "logits": (B, C)}`` of a packed output ``(B, C + 4·S·S)``."""
    output = _plain(output)
    classes = output.shape[1] - 4 * size * size
    if classes < 1:
        raise ArgumentError(
            f"output of {output.shape[1]} columns holds no logits besides 4 maps of {size}²"
        )
    return {"maps": output[:, classes:].reshape(-1, 4, size, size), "logits": output[:, :classes]}


def packed_grasp_loss(
    output: torch.Tensor,
    target: torch.Tensor,
    class_weight: float = 1.0,
    positive_weight: float = 0.0,
    reduction: str = "mean",
) -> torch.Tensor:
    """:func:`~jacquard_cl_gen.train.loss.grasp_loss` of a packed output and target (``S`` read
    from the target); ``reduction="none"``: one loss per sample, ``(B,)``."""
    size = target_size(target)
    maps, labels = split_target(target, size)
    return grasp_loss(
        split_output(output, size), maps, labels, class_weight, positive_weight, reduction
    )


def split_target(target: torch.Tensor, size: int) -> tuple:
    """``(maps (B, 4, S, S) float32, labels (B,) int64)`` of a batch of targets ``(B, 2 + 4·S·S)``."""
    plain = _plain(target)
    return plain[:, HEAD:].reshape(-1, 4, size, size), plain[:, 0].round().long()


def target_indices(target: torch.Tensor) -> torch.Tensor:
    """The samples' positions in their split, ``(B,)`` int64, of a batch of packed targets."""
    return _plain(target)[:, 1].round().long()


def target_labels(target: torch.Tensor) -> torch.Tensor:
    """The class labels, ``(B,)`` int64 (or ``()`` of one target row)."""
    return _plain(target)[..., 0].round().long()


class GraspTarget(torch.Tensor):
    """A packed target (see the module doc) that reads as its class labels in
    ``torch.unique`` and ``F.one_hot`` and as the grasp loss in ``F.cross_entropy``."""

    @classmethod
    def __torch_function__(cls, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if func in (torch.unique, torch.Tensor.unique):
            return torch.unique(target_labels(args[0]), *args[1:], **kwargs)
        if func is F.one_hot:
            return F.one_hot(target_labels(args[0]), *args[1:], **kwargs)
        if func is F.cross_entropy:
            return _grasp_cross_entropy(*args, **kwargs)
        with torch._C.DisableTorchFunctionSubclass():  # also for .shape: no recursion
            out = func(*args, **kwargs)
            keeps = (
                func in _KEEPS_LAYOUT
                and isinstance(out, torch.Tensor)
                and out.ndim in (1, 2)
                and out.shape[-1] == _width(args)
            )
        return out.as_subclass(cls) if keeps else out


#: operations whose result (a row, a batch, a concatenation) is still a packed target
_KEEPS_LAYOUT = frozenset(
    {
        torch.Tensor.__getitem__,
        torch.Tensor.to,
        torch.Tensor.cpu,
        torch.Tensor.cuda,
        torch.Tensor.clone,
        torch.Tensor.detach,
        torch.Tensor.contiguous,
        torch.Tensor.pin_memory,
        torch.Tensor.index_select,
        torch.index_select,
        torch.cat,
        torch.stack,
    }
)


def _plain(target: torch.Tensor) -> torch.Tensor:
    return target.as_subclass(torch.Tensor) if isinstance(target, GraspTarget) else target


def _width(args) -> int | None:
    for value in args:
        if isinstance(value, GraspTarget):
            return value.shape[-1]
        if isinstance(value, (list, tuple)):
            for item in value:
                if isinstance(item, GraspTarget):
                    return item.shape[-1]
    return None


def _grasp_cross_entropy(
    output, target, weight=None, *args, reduction: str = "mean", label_smoothing=0.0, **kwargs
):
    """``F.cross_entropy(output, target)`` of a packed output and target: the grasp loss with
    :class:`~jacquard_cl_gen.avalanche.GraspCriterion`'s default weights (class weight 1, no
    grasp-pixel terms). Class weights and label smoothing are refused (not silently dropped)."""
    if weight is not None or label_smoothing:
        raise ArgumentError(
            "F.cross_entropy of a GraspTarget is the grasp loss: it takes no class weight or "
            "label smoothing (use GraspCriterion(class_weight=...))"
        )
    return packed_grasp_loss(output, target, reduction=reduction)
