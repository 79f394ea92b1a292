"""Test / validation accuracies of a model on one dataset: 1-GA, 10-GA, 10-GA-any, Ac.

The model runs here (torch); its maps are scored by the evaluation core
(:mod:`jacquard_cl_gen.score.evaluation`), as every other door scores them: decoded at the
network size with the canonical config (its ``width_scale`` the dataset's, so the width map
is read back with the W it was trained with), scored in the build's pixels against the
build's stored rectangles of the dataset's samples.
"""

import dataclasses

import numpy as np
import torch
from torch.utils.data import DataLoader

from ..score import evaluation
from ..signals import check_stop
from .methods.base import to_device


def decode_config_for(dataset):
    """The canonical decode config with ``width_scale`` = the dataset's (pixels at its size)."""
    from ..grasp.decode import DEFAULT_DECODE

    width_scale = getattr(dataset, "width_scale", None)
    if width_scale is None and hasattr(dataset, "dataset"):
        width_scale = getattr(dataset.dataset, "width_scale", None)
    fields = {f.name for f in dataclasses.fields(DEFAULT_DECODE)}
    if width_scale is not None and "width_scale" in fields:
        return dataclasses.replace(DEFAULT_DECODE, width_scale=float(width_scale))
    return DEFAULT_DECODE


@torch.no_grad()
def predict(model, dataset, collate, device, batch_size: int = 16, workers: int = 0):
    """Run ``model`` (eval mode) over ``dataset``.

    Returns
    -------
    maps : (N, 4, S, S) float32 ndarray
    logits : (N, C) float32 ndarray
    labels : (N,) int64 ndarray
    grasps : list of (M_n, 5) float32 ndarrays
    """
    was_training = model.training
    model.eval()
    maps, logits, labels, grasps = [], [], [], []
    if hasattr(dataset, "preload"):  # --cache: fill it here, not in each worker
        dataset.preload()
    loader = DataLoader(
        dataset, batch_size=batch_size, shuffle=False, collate_fn=collate, num_workers=workers
    )
    for batch in loader:
        batch = to_device(batch, device)
        out = model(batch["input"])
        maps.append(out["maps"].float().cpu().numpy())
        logits.append(out["logits"].float().cpu().numpy())
        labels.append(batch["label"].cpu().numpy())
        grasps.extend(np.asarray(g, dtype=np.float32) for g in batch["grasps"])
        check_stop()
    check_stop()
    model.train(was_training)
    return np.concatenate(maps), np.concatenate(logits), np.concatenate(labels), grasps


def truth_of(dataset) -> evaluation.SplitTruth:
    """The ground truth of a dataset's samples in its order, in the build's pixels.

    A ``GraspDataset`` (read once and kept on it), a seeded subset of one (``--max-eval``) or
    a ``JointDataset`` of several (a joint run's validation).
    """
    parts = getattr(dataset, "datasets", None)
    if parts is not None:
        return evaluation.join_truths([truth_of(part) for part in parts])
    if hasattr(dataset, "indices") and hasattr(dataset, "dataset"):
        return truth_of(dataset.dataset).subset(dataset.indices)
    truth = getattr(dataset, "_evaluation_truth", None)
    if truth is None:
        truth = evaluation.read_truth(dataset.path, dataset.task, dataset.split)
        dataset._evaluation_truth = truth
    return truth


def evaluate(
    model, dataset, collate, device, batch_size: int = 16, workers: int = 0, allowed=None
) -> dict:
    """Accuracies of ``model`` on ``dataset`` in [0, 1], named by the evaluation core:
    ``{"one_grasp", "ten_grasp", "ten_grasp_any", "class_accuracy"}``; the class prediction
    among the ``allowed`` classes (:func:`~jacquard_cl_gen.score.evaluation.allowed_classes`;
    None = all)."""
    maps, logits, _, _ = predict(model, dataset, collate, device, batch_size, workers)
    scores = evaluation.score_maps(
        truth_of(dataset), maps, decode_config_for(dataset), logits, allowed
    )
    return {m: scores[m] for m in evaluation.METRIC_NAMES}
