"""Training maps (GG-CNN style): quality, cos 2φ, sin 2φ and width.

Each rectangle paints its *compact* region (same centre and angle, the middle
third of the opening, the full jaw). A pixel ``(r, c)`` is inside when its
centre ``(c + ½, r + ½)`` lies inside the region (boundary included).
Rectangles are painted in the order given, the last one wins where they
overlap, as in the public code. The work per rectangle is confined to its
bounding box and vectorised there.
"""
from __future__ import annotations

from typing import NamedTuple, Optional

import numpy as np

from .rectangles import JAW, OPENING, X, Y, as_rows, axes, compact, corners, phi


class GraspMaps(NamedTuple):
    """The four training maps of one image, each ``(S, S)`` float32.

    Attributes
    ----------
    quality : ndarray
        1 inside a compact region, 0 elsewhere.
    cos, sin : ndarray
        ``cos 2φ`` and ``sin 2φ`` of the rectangle painted last at the pixel
        (φ counter-clockwise, radians); 1 and 0 outside every region.
    width : ndarray
        Opening (pixels at size ``S``) divided by ``width_scale``, clipped to
        [0, 1]; 0 outside.
    """

    quality: np.ndarray
    cos: np.ndarray
    sin: np.ndarray
    width: np.ndarray


def draw_maps(grasps, size: int, width_scale: Optional[float] = None) -> GraspMaps:
    """Draw the training maps of one image from its grasp rectangles.

    Parameters
    ----------
    grasps : array_like, (N, 5)
        Rows ``x, y, theta_deg, opening, jaw`` in pixels at size ``size``,
        Jacquard convention; painted in this order (last wins).
    size : int
        Map side ``S`` in pixels.
    width_scale : float, optional
        ``W``: the opening that maps to width 1. Default ``size / 2``.

    Returns
    -------
    GraspMaps
        Four ``(size, size)`` float32 maps.
    """
    size = int(size)
    scale = size / 2.0 if width_scale is None else float(width_scale)
    if scale <= 0:
        raise ValueError(f"width_scale must be positive, got {width_scale}")
    rows = as_rows(grasps)
    if not np.all(np.isfinite(rows)):
        raise ValueError("grasp rows must be finite")
    regions = compact(rows)
    region_corners = corners(regions)
    # bounding boxes (pixel indices) of the pixel centres that can be inside, one pixel of margin
    # so that rounding in the corners never hides a pixel from the exact test below
    low = np.ceil(np.clip(region_corners.min(axis=1), -2.0, size + 2.0) - 0.5).astype(np.int64) - 1
    high = np.floor(np.clip(region_corners.max(axis=1), -2.0, size + 2.0) - 0.5).astype(np.int64) + 2
    low, high = np.clip(low, 0, size), np.clip(high, 0, size)
    winner = _last_covering(regions, low, high, size)
    # per-rectangle values with the outside value appended: index -1 reads it
    angle = 2.0 * phi(rows)
    quality = np.append(np.ones(len(rows)), 0.0).astype(np.float32)[winner]
    cos = np.append(np.cos(angle), 1.0).astype(np.float32)[winner]
    sin = np.append(np.sin(angle), 0.0).astype(np.float32)[winner]
    width = np.append(np.clip(rows[:, OPENING] / scale, 0.0, 1.0), 0.0).astype(np.float32)[winner]
    return GraspMaps(quality, cos, sin, width)


def _expand(counts: np.ndarray):
    """For runs of ``counts[i]`` items: each item's run index and its position in the run."""
    owner = np.repeat(np.arange(len(counts)), counts)
    position = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)
    return owner, position


def _last_covering(regions: np.ndarray, low: np.ndarray, high: np.ndarray, size: int) -> np.ndarray:
    """Index of the last region covering each pixel centre, -1 where none does.

    Every candidate pixel of every region's bounding box is tested at once: the
    boxes are flattened into runs of rows, the rows into runs of pixels, and
    the half-plane tests are affine in the column within a row.

    Parameters
    ----------
    regions : ndarray, (N, 5) float64
        Compact regions (rows).
    low, high : ndarray, (N, 2) int64
        Bounding boxes ``[low, high)`` in (column, row) pixel indices, clipped to the image.
    size : int
        Image side.

    Returns
    -------
    ndarray, (size, size) int64
    """
    extent = np.maximum(high - low, 0)
    winner = np.full(size * size, -1, dtype=np.int64)
    if not np.any(extent[:, 0] * extent[:, 1]):
        return winner.reshape(size, size)
    u, v = axes(regions)
    # one entry per (region, image row) of a bounding box
    region, position = _expand(extent[:, 1])
    row = low[region, 1] + position
    dy = row + 0.5 - regions[region, Y]
    dx0 = 0.5 - regions[region, X]
    along_base = dx0 * u[region, 0] + dy * u[region, 1]
    across_base = dx0 * v[region, 0] + dy * v[region, 1]
    along_step, across_step = u[region, 0], v[region, 0]
    half_opening = np.abs(regions[region, OPENING]) / 2.0
    half_jaw = np.abs(regions[region, JAW]) / 2.0
    # one entry per candidate pixel of each of those rows
    line, offset = _expand(extent[region, 0])
    column = low[region, 0].take(line) + offset
    along = np.abs(column * along_step.take(line) + along_base.take(line))
    across = np.abs(column * across_step.take(line) + across_base.take(line))
    inside = (along <= half_opening.take(line)) & (across <= half_jaw.take(line))
    pixel = row.take(line[inside]) * size + column[inside]
    # later rectangles win: the largest region index covering a pixel
    np.maximum.at(winner, pixel, region.take(line[inside]))
    return winner.reshape(size, size)
