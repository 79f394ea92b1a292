"""Trained weights with the config they were trained with: ``<out>/<run>.weights.pt``.

The file is the hashed container of ``checkpoint.py`` (kind ``weights``), its content
loadable with ``torch.load(weights_only=True)``::

    format          "jacquard-cl-weights", format_version 1
    config          every TrainConfig field (dict)
    model           GraspNet state_dict (float32 tensors)
    n_classes, in_channels, size, width_scale    what the network expects and outputs
    classes         class names of the training build, in label order
    build           name, version, recipe_sha256 of the training build
    tasks           task ids trained, in order; ``after`` = the 0-based position of the last
    tool_version, torch_version

``jcl-gen predict BUILD WEIGHTS`` runs such a file on any build with the same classes.
"""
import math
from pathlib import Path
from typing import Optional, Tuple

import torch

from .. import __version__
from .checkpoint import read_hashed, write_hashed
from .config import MAX_SIZE, TrainConfig, TrainError

WEIGHTS_FORMAT = "jacquard-cl-weights"
WEIGHTS_FORMAT_VERSION = 1


def weights_path(out_dir, name: str, after: Optional[int] = None) -> Path:
    """``<out>/<name>.weights.pt`` (final) or ``<out>/<name>.after<i>.weights.pt`` (after position i)."""
    suffix = "" if after is None else f".after{after}"
    return Path(out_dir) / f"{name}{suffix}.weights.pt"


def save_weights(path, model, config: TrainConfig, *, source, tasks, after: int,
                 width_scale: float) -> Path:
    """Write ``model``'s weights with ``config`` and what a predictor needs (see module doc)."""
    state = {k: v.detach().to("cpu", copy=True).contiguous() for k, v in model.state_dict().items()}
    content = {
        "format": WEIGHTS_FORMAT, "format_version": WEIGHTS_FORMAT_VERSION,
        "config": config.to_dict(), "model": state,
        "n_classes": int(source.n_classes), "in_channels": 4, "size": int(source.size),
        "width_scale": float(width_scale), "classes": list(source.classes),
        "build": {k: source.info[k] for k in ("build", "build_version", "recipe_sha256")},
        "tasks": list(tasks), "after": int(after),
        "tool_version": str(__version__), "torch_version": str(torch.__version__),
    }
    return write_hashed(path, content, "weights")


def load_weights(path, device=None) -> Tuple[torch.nn.Module, dict]:
    """The model of a weights file (eval mode, its precision switch applied) and the file's content.

    Raises
    ------
    TrainError
        Damaged, not a weights file, or of an unknown format version (one line).
    """
    from .model import GraspNet
    from .speed import SpeedSettings
    content = read_hashed(path, "weights", device)
    if not isinstance(content, dict) or content.get("format") != WEIGHTS_FORMAT:
        raise TrainError(f"{path}: not a jcl-gen weights file (format != {WEIGHTS_FORMAT!r})")
    if content.get("format_version") != WEIGHTS_FORMAT_VERSION:
        raise TrainError(f"{path}: weights format_version {content.get('format_version')} "
                         f"is not {WEIGHTS_FORMAT_VERSION}")
    _check_content(path, content)
    config = TrainConfig.from_dict(content["config"])
    model = GraspNet(n_classes=content["n_classes"], in_channels=content["in_channels"],
                     dropout=config.dropout)
    try:
        model.load_state_dict(content["model"])
    except (RuntimeError, KeyError) as exc:
        raise TrainError(f"{path}: weights do not fit the network "
                         f"({str(exc).splitlines()[0][:160]})") from None
    SpeedSettings(precision=config.precision, channels_last=config.channels_last).prepare_model(model)
    model.to(device or "cpu").eval()
    return model, {**content, "config": config}


def _check_content(path, content: dict) -> None:
    """What the network is built from, checked before anything is allocated (one line each).

    ``n_classes`` must be the row count of the stored class head and ``in_channels`` 4, so a
    file cannot ask for a network larger than the tensors it holds; ``size`` is a network input
    size the trainer accepts (a multiple of 4, at most ``MAX_SIZE``); ``width_scale`` a positive
    number of pixels.
    """
    missing = [k for k in ("config", "model", "n_classes", "in_channels", "size", "width_scale")
               if k not in content]
    if missing:
        raise TrainError(f"{path}: weights file lacks {', '.join(missing)}")
    if not isinstance(content["config"], dict) or not isinstance(content["model"], dict):
        raise TrainError(f"{path}: weights 'config' and 'model' must be dicts")
    for key in ("n_classes", "in_channels", "size"):
        value = content[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise TrainError(f"{path}: weights {key} must be an integer, got {type(value).__name__}")
    head = content["model"].get("classifier.weight")
    rows = head.shape[0] if isinstance(head, torch.Tensor) and head.ndim == 2 else None
    if content["n_classes"] < 1 or content["n_classes"] != rows:
        raise TrainError(f"{path}: weights n_classes {content['n_classes']} does not match the stored "
                         f"class head ({rows} rows)")
    if content["in_channels"] != 4:
        raise TrainError(f"{path}: weights in_channels {content['in_channels']}, expected 4 (depth, R, G, B)")
    size = content["size"]
    if not (4 <= size <= MAX_SIZE and size % 4 == 0):
        raise TrainError(f"{path}: weights size {size}: the network input size must be a multiple of 4 "
                         f"in 4..{MAX_SIZE}")
    scale = content["width_scale"]
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (math.isfinite(scale) and scale > 0):
        raise TrainError(f"{path}: weights width_scale must be a positive number of pixels, got {scale!r}")
