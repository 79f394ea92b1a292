"""Test / validation accuracies of a model on one dataset: 1-GA, 10-GA, Ac.

Predicted maps are decoded and scored by ``jacquard_cl_gen.grasp`` with the
canonical decoding config (its ``width_scale`` set to the dataset's, so the
width map is read back with the W it was trained with).
"""

import dataclasses

import numpy as np
import torch
from torch.utils.data import DataLoader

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
    model.train(was_training)
    return np.concatenate(maps), np.concatenate(logits), np.concatenate(labels), grasps


def evaluate(model, dataset, collate, device, batch_size: int = 16, workers: int = 0) -> dict:
    """Accuracies of ``model`` on ``dataset`` in [0, 1], named as the score file names them:
    ``{"one_grasp", "ten_grasp", "ten_grasp_any", "class_accuracy"}``."""
    from ..grasp.metric import class_accuracy, score_maps

    maps, logits, labels, grasps = predict(model, dataset, collate, device, batch_size, workers)
    scores = score_maps(
        maps[:, 0], maps[:, 1], maps[:, 2], maps[:, 3], grasps, config=decode_config_for(dataset)
    )
    return {
        "one_grasp": float(scores["one_grasp"]),
        "ten_grasp": float(scores["ten_grasp"]),
        "ten_grasp_any": float(scores["ten_grasp_any"]),
        "class_accuracy": float(class_accuracy(logits, labels)),
    }
