"""What a predict callable returned, as decoded grasp rows and class logits (the recorder's input).

A predict callable (``jacquard_cl_gen.score.recorder``) returns maps ``(B, 4, S, S)``, a tuple
``(maps, class_logits)``, or a dict with ``"maps"``, the four map names or ``"grasps"``, and
optionally ``"class_logits"`` (and with ``"grasps"`` optionally ``"frame"``, the image size in
pixels the rows are in); numpy or anything ``numpy.asarray`` takes (torch tensors are detached
and copied to the CPU). :func:`decoded_output` checks it and decodes maps with the given
:class:`~jacquard_cl_gen.grasp.decode.DecodeConfig` through the evaluation core
(:func:`~.evaluation.decode_maps`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Optional

import numpy as np

from ..errors import RecorderError
from ..grasp.decode import DecodeConfig
from .evaluation import decode_maps

MAP_NAMES = ("quality", "cos", "sin", "width")


def _numpy(value) -> np.ndarray:
    """``value`` as a numpy array; torch tensors (grad, GPU) are detached and copied to the CPU."""
    if hasattr(value, "detach"):
        value = value.detach()
    if hasattr(value, "cpu") and not isinstance(value, np.ndarray):
        value = value.cpu()
    if hasattr(value, "numpy") and not isinstance(value, np.ndarray):
        value = value.numpy()
    return np.asarray(value)


def decoded_output(out: Any, n: int, size: int, config: DecodeConfig, where: str):
    """(rows, logits, frame) of one predict output for ``n`` images at size ``size``.

    Returns
    -------
    rows : list of (K_b, 5) float64 ndarray
        Decoded (or given) grasp rows per image, strongest first, pixels of ``frame``.
    logits : (n, C) ndarray or None
    frame : float
        The image size the rows' pixels belong to: ``size`` for decoded maps, the output's
        ``"frame"`` for given rows (``size`` when it declares none).

    Raises
    ------
    RecorderError
        A shape or type that is none of the accepted ones, non-finite values (one line,
        starting with ``where``).
    """
    logits = None
    if isinstance(out, tuple):
        if len(out) != 2:
            raise RecorderError(f"{where}: a tuple output must be (maps, class_logits)")
        out, logits = out
    if isinstance(out, Mapping):
        logits = out.get("class_logits", logits)
        if "grasps" in out:
            frame = _frame(out.get("frame", size), where)
            return _grasp_rows(out["grasps"], n, where), _logits(logits, n, where), frame
        if "maps" in out:
            maps = _numpy(out["maps"])
        else:
            missing = [k for k in MAP_NAMES if k not in out]
            if missing:
                raise RecorderError(
                    f"{where}: the output dict has neither 'maps', 'grasps' nor "
                    f"{', '.join(missing)}"
                )
            maps = np.stack([_numpy(out[k]) for k in MAP_NAMES], axis=1)
    else:
        maps = _numpy(out)
    expected = (n, 4, size, size)
    if maps.shape != expected:
        raise RecorderError(
            f"{where}: maps of shape {maps.shape}, expected {expected} "
            f"(quality, cos, sin, width at size {size})"
        )
    if maps.dtype.kind != "f" or not np.all(np.isfinite(maps)):
        raise RecorderError(f"{where}: maps must be finite floats")
    return decode_maps(maps, config), _logits(logits, n, where), size


def _frame(value, where: str) -> float:
    try:
        frame = float(value)
    except (TypeError, ValueError):
        frame = float("nan")
    if isinstance(value, bool) or not (np.isfinite(frame) and frame > 0):
        raise RecorderError(f"{where}: frame must be an image size in pixels, got {value!r}")
    return frame


def _grasp_rows(grasps, n: int, where: str) -> list:
    if len(grasps) != n:
        raise RecorderError(f"{where}: {len(grasps)} grasp row sets for {n} images")
    rows = []
    for b, g in enumerate(grasps):
        g = _numpy(g).astype(np.float64).reshape(-1, 5) if np.size(g) else np.zeros((0, 5))
        if not np.all(np.isfinite(g)):
            raise RecorderError(f"{where}: grasps of image {b} are not finite")
        rows.append(g)
    return rows


def _logits(logits, n: int, where: str) -> Optional[np.ndarray]:
    if logits is None:
        return None
    logits = _numpy(logits)
    if logits.ndim != 2 or len(logits) != n:
        raise RecorderError(f"{where}: class_logits of shape {logits.shape}, expected ({n}, C)")
    return logits
