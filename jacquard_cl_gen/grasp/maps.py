"""Training maps (GG-CNN style): quality, cos 2φ, sin 2φ and width.

Each rectangle paints its *compact* region (same centre and angle, the middle
third of the opening, the full jaw). A pixel ``(r, c)`` is inside when its
centre ``(c + ½, r + ½)`` lies inside the region (boundary included).
Rectangles are painted in the order given, the last one wins where they
overlap, as in the public code.

All rectangles are drawn at once, with no Python loop over them. Along one
image row both half-plane tests of a region are affine in the column and
evaluated in floating point monotonically, so the pixels inside form one run
of columns. Each end of the run is solved for, then settled by evaluating the
per-pixel test itself on the columns next to it: the runs hold exactly the
pixels the per-pixel test accepts. Rows too close to axis-aligned for that
(``cos 90° ≠ 0`` in floating point) are tested pixel by pixel. The runs are
expanded to pixels and each pixel keeps the largest region index covering it.
"""
from __future__ import annotations

from typing import NamedTuple, Optional

import numpy as np

from .rectangles import JAW, OPENING, X, Y, as_rows, axes, compact, corners, phi

#: Pixel candidates (bounding-box area) drawn per batch of rectangles: bounds the memory for huge ones.
BATCH_PIXELS = 1 << 22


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
    # so that rounding in the corners never hides a pixel from the exact test
    low = np.ceil(np.clip(region_corners.min(axis=1), -2.0, size + 2.0) - 0.5).astype(np.int64) - 1
    high = np.floor(np.clip(region_corners.max(axis=1), -2.0, size + 2.0) - 0.5).astype(np.int64) + 2
    low, high = np.clip(low, 0, size), np.clip(high, 0, size)
    # per-rectangle values, then the values outside every region: one 16-byte record per rectangle
    angle = 2.0 * phi(rows)
    table = np.empty((len(rows) + 1, 4), dtype=np.float32)
    table[:-1, 0], table[:-1, 1], table[:-1, 2] = 1.0, np.cos(angle), np.sin(angle)
    table[:-1, 3] = np.clip(rows[:, OPENING] / scale, 0.0, 1.0)
    table[-1] = (0.0, 1.0, 0.0, 0.0)
    maps = [np.empty((size, size), dtype=np.float32) for _ in range(4)]
    for values, outside in zip(maps, table[-1]):
        values.fill(outside)
    covered = _last_covering(regions, low, high)
    if covered is not None:
        (row, column), winner = covered
        window = (slice(row, row + winner.shape[0]), slice(column, column + winner.shape[1]))
        records = table.view(np.complex128)[:, 0].take(winner).view(np.float32).reshape(*winner.shape, 4)
        for k, values in enumerate(maps):
            values[window] = records[..., k]
    return GraspMaps(*maps)


def _expand(counts: np.ndarray):
    """For runs of ``counts[i]`` items: each item's run index and its position in the run."""
    owner = np.repeat(np.arange(len(counts)), counts)
    position = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)
    return owner, position


def _last_covering(regions: np.ndarray, low: np.ndarray, high: np.ndarray):
    """Index of the last region covering each pixel centre, -1 where none does.

    Parameters
    ----------
    regions : ndarray, (N, 5) float64
        Compact regions (rows).
    low, high : ndarray, (N, 2) int64
        Bounding boxes ``[low, high)`` in (column, row) pixel indices, clipped to the image.

    Returns
    -------
    tuple or None
        ``((row, column), winner)``: the union of the boxes, as its top-left
        pixel and the int64 region indices over it; None when every box is empty.
    """
    extent = np.maximum(high - low, 0)
    area = extent[:, 0] * extent[:, 1]
    used = area > 0
    if not used.any():
        return None
    first, stop = low[used].min(axis=0), high[used].max(axis=0)
    winner = np.full((stop - first)[::-1], -1, dtype=np.int64)
    u, v = axes(regions)
    # what each line needs of its region, one row per quantity (float64; the pixel indices are exact)
    columns = np.stack([regions[:, X], regions[:, Y], u[:, 0], u[:, 1], v[:, 0], v[:, 1],
                        np.abs(regions[:, OPENING]) / 2.0, np.abs(regions[:, JAW]) / 2.0,
                        low[:, 0], low[:, 1], high[:, 0] - 1])
    # batches of consecutive rectangles with at most BATCH_PIXELS candidates (one if larger)
    total, start = np.cumsum(area), 0
    while start < len(regions):
        before = total[start - 1] if start else 0
        end = max(int(np.searchsorted(total, before + BATCH_PIXELS, side="right")), start + 1)
        part = slice(start, end)
        _paint(winner, first, columns[:, part], extent[part], start)
        start = end
    return (int(first[1]), int(first[0])), winner


def _paint(winner, origin, columns, extent, offset) -> None:
    """Raise ``winner`` to ``offset + i`` on every pixel whose centre is inside region ``i``.

    Parameters
    ----------
    winner : ndarray, (h, w) int64
        Region indices over a window of the image, updated in place.
    origin : ndarray, (2,) int64
        Top-left pixel of the window, (column, row).
    columns : ndarray, (11, n) float64
        Per region: centre x, y; axes u, v (x, y each); half opening, half jaw;
        its bounding box's first column, first row and last column.
    extent : ndarray, (n, 2) int64
        Bounding box sizes, (columns, rows).
    offset : int
        Index of the first of these regions.
    """
    # one line per (region, image row) of a bounding box, both tests stacked as (along, across)
    region, position = _expand(extent[:, 1])
    x, y, u0, u1, v0, v1, half_opening, half_jaw, first, top, last = columns.take(region, axis=1)
    row = top + position
    dy = row + 0.5 - y
    dx0 = 0.5 - x
    step, half = np.stack([u0, v0]), np.stack([half_opening, half_jaw])
    base = np.stack([dx0 * u0 + dy * u1, dx0 * v0 + dy * v1])
    begin, end, fuzzy = _runs(step, base, half, first, last)
    counts = np.maximum(end - begin + 1.0, 0.0).astype(np.int64)
    # flat window index of column 0 of each line
    line_start = ((row - origin[1]) * winner.shape[1] - origin[0]).astype(np.int64)
    ends = np.cumsum(counts)
    pixel = np.repeat(line_start + begin.astype(np.int64) - (ends - counts), counts)
    pixel += np.arange(len(pixel))
    owner = np.repeat(region, counts)
    if fuzzy.any():
        # the per-pixel test itself, on every candidate pixel of those lines
        slow = np.flatnonzero(fuzzy)
        line, at = _expand((last[slow] - first[slow]).astype(np.int64) + 1)
        line = slow[line]
        column = first[line] + at
        inside = np.all(np.abs(column * step[:, line] + base[:, line]) <= half[:, line], axis=0)
        pixel = np.concatenate([pixel, line_start[line[inside]] + column[inside].astype(np.int64)])
        owner = np.concatenate([owner, region[line[inside]]])
    np.maximum.at(winner.reshape(-1), pixel, owner + offset)


def _runs(step, base, half, first, last):
    """Columns ``c`` in ``[first, last]`` with ``|c * step + base| <= half`` for both tests of a line.

    In float64, ``q(c) = fl(fl(c |step|) + sign(step) base)`` is exactly
    ``sign(step) fl(fl(c step) + base)`` and non-decreasing in the integer
    ``c``, so a test holds from ``min {c: q(c) >= -half}`` to
    ``max {c: q(c) <= half}``. Both ends are solved in real arithmetic, then set
    by evaluating ``q`` on the columns next to them: where ``|step|`` is not
    tiny against the magnitudes involved, the solution is within a thousandth
    of a column of where ``q`` crosses, so within one column of the end.

    Parameters
    ----------
    step, base, half : ndarray, (2, L) float64
        Slope, value at column 0 and half-width of each line's two tests.
    first, last : ndarray, (L,) float64
        Candidate columns of each line (integers).

    Returns
    -------
    begin, end : ndarray, (L,) float64
        The run ``[begin, end]`` (integers; empty when ``end < begin``), empty on fuzzy lines.
    fuzzy : ndarray, (L,) bool
        Lines whose run was not solved, to test pixel by pixel.
    """
    slope = np.abs(step)
    base = np.copysign(1.0, step) * base           # exact: a sign change commutes with rounding
    magnitude = np.abs(base)
    flat = slope == 0.0                            # the test is the same for every column
    solvable = slope > 1e-12 * (magnitude + half + np.maximum(np.abs(first), np.abs(last)) + 3.0)
    fuzzy = ~(flat | solvable)
    lowest, highest = first - 1.0, last + 1.0
    scale = 1.0 / (slope + ~solvable)
    width = (half + flat * 1e300) * scale          # flat: the whole line, unless it is empty (below)
    centre = base * scale
    begin = np.ceil(np.minimum(np.maximum(-width - centre, lowest), highest))
    end = np.floor(np.minimum(np.maximum(width - centre, lowest), highest))
    # q is non-decreasing: begin - 1, begin or begin + 1 is the first column with q >= -half
    begin += ((begin - 1.0) * slope + base < -half) + (begin * slope + base < -half) - 1.0
    end -= ((end + 1.0) * slope + base > half) + (end * slope + base > half) - 1.0
    skip = (fuzzy | (flat & (magnitude > half))).any(axis=0)
    begin = np.maximum(np.maximum(begin[0], begin[1]), first)
    end = np.minimum(np.minimum(end[0], end[1]), last) - skip * 1e300
    return begin, end, fuzzy.any(axis=0)
