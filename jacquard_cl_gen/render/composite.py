"""Compositing an object over a new background with its mask as a soft alpha.

The 1024² source is resized once per scene (:func:`prepare_scene`); every task
then costs one blend at the output size (:func:`composite`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from jacquard_cl_gen.render.pixels import times_plane, to_uint8
from jacquard_cl_gen.render.resample import area_float, area_sum


@dataclass(frozen=True)
class PreparedScene:
    """One scene resized to the output size ``S``, ready for every task.

    Attributes
    ----------
    rgb : (S, S, 3) uint8 — the source image resized (exact area mean), rounded: the original task.
    fg_premul : (S, S, 3) float32 in [0, 1] — the object's colour premultiplied by its alpha.
    alpha : (S, S) float32 in [0, 1] — object coverage (the resized mask).
    depth : (S, S) float32 — depth in metres, resized (area).
    mask : (S, S) uint8 — ``rint(alpha * 255)`` (ties to even).
    size : int — ``S``.
    """

    rgb: np.ndarray
    fg_premul: np.ndarray
    alpha: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    size: int

    @functools.cached_property
    def transparency(self) -> np.ndarray:
        """``(S, S, 3)`` float32 ``1 - alpha`` in every channel, made once for every composite."""
        plane = np.float32(1.0) - self.alpha
        return cv2.merge([plane, plane, plane])


def prepare_scene(rgb: np.ndarray, depth: np.ndarray, mask: np.ndarray, size: int) -> PreparedScene:
    """Resize one source scene once (exact area mean) to ``size``.

    The area weights are integers (:func:`~jacquard_cl_gen.render.resample.area_taps`), so
    the colour, the premultiplied colour and the mask are exact integer sums, each divided
    once in float64. ``fg_premul`` is ``sum(rgb · mask) / (n · 255²)`` and the colour
    ``sum(rgb) / (n · 255)``: where the object covers a whole output pixel (``alpha == 1``)
    the two are the same real number, so the same float, and a new background leaves the
    object's pixels exactly as in the original task. The 8-bit images are rounded with the
    one rule of :func:`~jacquard_cl_gen.render.pixels.to_uint8`.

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
    colour_sums, divisor = area_sum(rgb, size, size)
    colour = (colour_sums / float(divisor * 255)).astype(np.float32)
    premultiplied = np.zeros((size, size, 3), np.float32)
    alpha = np.zeros((size, size), np.float32)
    window = _object_window(mask, size)
    if window is not None:  # outside it the mask is 0, so are both sums: only the window is summed
        (src_rows, out_rows), (src_cols, out_cols) = window
        rgb_part, mask_part = rgb[src_rows, src_cols], mask[src_rows, src_cols]
        height, width = out_rows.stop - out_rows.start, out_cols.stop - out_cols.start
        # premultiply before resizing so the object's edge does not pick up the old background
        if cv2.countNonZero(cv2.inRange(mask_part, 1, 254)) == 0:  # integer comparisons: exact
            # rgb · mask / 255 is a masked copy (bitwise, exact): sum(rgb · [mask]) · 255 = sum(rgb · mask)
            premul_sums, _ = area_sum(
                cv2.bitwise_and(rgb_part, rgb_part, mask=mask_part), height, width
            )
            premultiplied[out_rows, out_cols] = premul_sums / float(divisor * 255)
        else:
            premul_sums, _ = area_sum(
                rgb_part * mask_part[:, :, None].astype(np.int32), height, width
            )
            premultiplied[out_rows, out_cols] = premul_sums / float(divisor * 255 * 255)
        alpha[out_rows, out_cols] = area_float(mask_part, height, width, per=255)
    depth_small = area_float(np.ascontiguousarray(depth, dtype=np.float32), size, size)
    return PreparedScene(
        rgb=to_uint8(colour),
        fg_premul=premultiplied,
        alpha=alpha,
        depth=depth_small,
        mask=to_uint8(alpha),
        size=int(size),
    )


def _object_window(mask: np.ndarray, size: int):
    """The smallest block of whole area-weight periods that holds every non-zero mask pixel.

    The area weights from ``n`` to ``size`` samples repeat every ``n / g`` source and
    ``size / g`` output samples (``g = gcd(n, size)``; 32 and 7 for 1024 → 224), so a block
    cut at those boundaries has exactly the weights, and the sums, it has in the whole image.

    Returns
    -------
    tuple or None
        ``((source rows, output rows), (source columns, output columns))`` as slices, or
        ``None`` for an empty mask.
    """
    left, top, width, height = cv2.boundingRect(mask)  # of the non-zero pixels: integers
    if width == 0 or height == 0:
        return None
    window = []
    for start, extent, n in ((top, height, mask.shape[0]), (left, width, mask.shape[1])):
        g = math.gcd(n, size)
        per_in, per_out = n // g, size // g
        first, stop = start // per_in, -(-(start + extent) // per_in)
        window.append(
            (slice(first * per_in, stop * per_in), slice(first * per_out, stop * per_out))
        )
    return tuple(window)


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
    return fg_premul + times_plane(background, np.float32(1.0) - alpha)


def composite_prepared(prepared: PreparedScene, background: np.ndarray) -> np.ndarray:
    """:func:`composite` of a prepared scene's object over ``background`` (the same products and
    sums, with the scene's ``1 - alpha`` merged once)."""
    return prepared.fg_premul + np.multiply(background, prepared.transparency, dtype=np.float32)
