"""Compositing an object over a new background with its mask as a soft alpha.

The 1024² source is resized once per scene (:func:`prepare_scene`); every task
then costs one blend at the output size (:func:`composite`).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from jacquard_cl_gen.render.pixels import times_plane


@dataclass(frozen=True)
class PreparedScene:
    """One scene resized to the output size ``S``, ready for every task.

    Attributes
    ----------
    rgb : (S, S, 3) uint8 — the source image resized (area), rounded: the original task.
    fg_premul : (S, S, 3) float32 in [0, 1] — the object's colour premultiplied by its alpha.
    alpha : (S, S) float32 in [0, 1] — object coverage (the resized mask).
    depth : (S, S) float32 — depth in metres, resized (area).
    mask : (S, S) uint8 — ``round(alpha * 255)``.
    size : int — ``S``.
    """

    rgb: np.ndarray
    fg_premul: np.ndarray
    alpha: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    size: int


def _area(image: np.ndarray, size: int) -> np.ndarray:
    return cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA)


def _premultiply(rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``rgb · mask / 255`` in uint8: exact (a masked copy) for the usual 0/255 masks, rounded else."""
    if cv2.countNonZero(cv2.inRange(mask, 1, 254)) == 0:
        return cv2.bitwise_and(rgb, rgb, mask=mask)
    return cv2.multiply(rgb, cv2.merge([mask, mask, mask]), scale=1.0 / 255.0)


def prepare_scene(rgb: np.ndarray, depth: np.ndarray, mask: np.ndarray, size: int) -> PreparedScene:
    """Resize one source scene once (area interpolation) to ``size``.

    The colour image and the premultiplied foreground are resized in 8 bits by the same
    OpenCV area filter, so wherever the object covers a whole output pixel (``alpha == 1``)
    ``fg_premul * 255`` equals ``rgb`` exactly and a new background leaves the object's pixels
    as in the original task.

    Parameters
    ----------
    rgb : numpy.ndarray
        ``(H, H, 3)`` uint8 RGB source (1024² in Jacquard).
    depth : numpy.ndarray
        ``(H, H)`` float32 depth in metres.
    mask : numpy.ndarray
        ``(H, H)`` uint8 object mask, 0 / 255 (intermediate values are taken as partial coverage).
    size : int
        Output side ``S`` in pixels.

    Returns
    -------
    PreparedScene
    """
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    mask = np.ascontiguousarray(mask, dtype=np.uint8)
    scale = np.float32(1.0 / 255.0)
    # premultiply before resizing so the object's edge does not pick up the old background
    fg_premul = _area(_premultiply(rgb, mask), size).astype(np.float32) * scale
    mask_small = _area(mask, size)
    alpha = mask_small.astype(np.float32) * scale
    depth_small = _area(np.ascontiguousarray(depth, dtype=np.float32), size)
    return PreparedScene(rgb=_area(rgb, size), fg_premul=fg_premul, alpha=alpha,
                         depth=depth_small.astype(np.float32, copy=False), mask=mask_small,
                         size=int(size))


def composite(fg_premul: np.ndarray, alpha: np.ndarray, background: np.ndarray) -> np.ndarray:
    """Premultiplied "over": ``fg_premul + (1 - alpha) * background``.

    Parameters
    ----------
    fg_premul : (S, S, 3) float32 in [0, 1]
    alpha : (S, S) float32 in [0, 1]
    background : (S, S, 3) float32 in [0, 1]

    Returns
    -------
    numpy.ndarray
        ``(S, S, 3)`` float32 in ``[0, 1]``.
    """
    return cv2.add(fg_premul, times_plane(background, np.float32(1.0) - alpha))
