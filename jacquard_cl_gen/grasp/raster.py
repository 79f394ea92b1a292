"""Which region covers each pixel centre: the exact rasteriser behind the training maps.

All rectangles are drawn at once, with no Python loop over them. Along one
image row both half-plane tests of a region are affine in the column and
evaluated in floating point monotonically, so the pixels inside form one run
of columns. Each end of the run is solved for, then settled by evaluating the
per-pixel test itself on the columns next to it: the runs hold exactly the
pixels the per-pixel test accepts. Regions too close to axis-aligned for that
(axis-aligned ones included: ``cos 90°`` is not 0 in float64) are tested pixel
by pixel. The runs are expanded to pixels and each pixel keeps the largest
region index covering it (the last rectangle wins).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from .rectangles import JAW, OPENING, THETA, X, Y

#: Pixel candidates (bounding-box area) drawn per batch of rectangles: bounds the memory for huge ones.
BATCH_PIXELS = 1 << 22


def per_image(function, values: np.ndarray, spans: Optional[np.ndarray]) -> np.ndarray:
    """``function`` (a numpy transcendental) applied to each image's slice of ``values`` on its
    own, as a one-image call would: a batch then gives every image the values it gets alone,
    whatever a SIMD loop does with the start or the end of an array. ``spans`` None: one image."""
    if spans is None or len(spans) <= 1:
        return function(values)
    result = np.empty_like(values)
    for start, stop in zip(np.concatenate(([0], spans[:-1])), spans):
        if stop > start:
            function(values[start:stop], out=result[start:stop])
    return result


def _expand(counts: np.ndarray):
    """For runs of ``counts[i]`` items: each item's run index and its position in the run."""
    owner = np.repeat(np.arange(len(counts)), counts)
    position = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)
    return owner, position


def last_covering(
    regions: np.ndarray,
    size: int,
    image: Optional[np.ndarray] = None,
    count: int = 1,
    spans: Optional[np.ndarray] = None,
):
    """Index of the last region covering each pixel centre, -1 where none does.

    Parameters
    ----------
    regions : ndarray, (N, 5) float64
        Compact regions (rows), those of each image consecutive.
    size : int
        Image side.
    image : ndarray, (N,) float64, optional
        The image (0 … ``count - 1``) of each region; None: all in image 0.
    count : int
        Number of images.
    spans : ndarray, (count,) int64, optional
        End of each image's regions in ``regions`` (see :func:`per_image`).

    Returns
    -------
    tuple or None
        ``(winner, boxes)``: ``boxes`` lists ``(image, top, left, bottom, right,
        offset)`` for each image with a box in the image: the union of its
        regions' bounding boxes, whose int64 region indices are
        ``winner[offset:offset + (bottom - top) * (right - left)]`` row after
        row. None when no box meets the image.
    """
    # the axes u = (cos, sin) along the grasp and v = (-sin, cos) across it, as rectangles.axes
    theta = np.deg2rad(regions[:, THETA])
    cos, sin = per_image(np.cos, theta, spans), per_image(np.sin, theta, spans)
    half_opening, half_jaw = np.abs(regions[:, OPENING]) / 2.0, np.abs(regions[:, JAW]) / 2.0
    # bounding boxes [low, high) in (column, row) pixel indices of the pixel centres that can be
    # inside, with one pixel of margin so that rounding never hides a pixel from the exact tests
    abs_cos, abs_sin = np.abs(cos), np.abs(sin)
    reach = np.empty((len(regions), 2))
    np.add(half_opening * abs_cos, half_jaw * abs_sin, out=reach[:, 0])
    np.add(half_opening * abs_sin, half_jaw * abs_cos, out=reach[:, 1])
    centre = regions[:, :2]
    low = (
        np.ceil(np.minimum(np.maximum(centre - reach, -2.0), size + 2.0) - 0.5).astype(np.int64) - 1
    )
    high = (
        np.floor(np.minimum(np.maximum(centre + reach, -2.0), size + 2.0) - 0.5).astype(np.int64)
        + 2
    )
    low, high = np.minimum(np.maximum(low, 0), size), np.minimum(np.maximum(high, 0), size)
    extent = np.maximum(high - low, 0)
    area = extent[:, 0] * extent[:, 1]
    used = area > 0
    if not used.any():
        return None
    # each image's own box, the union of its regions' boxes (for the images any box meets);
    # the boxes lie one after the other in one flat array of region indices
    if image is None:
        if used.all():
            held, first, last = np.zeros(1, np.int64), low.min(axis=0)[None], high.max(axis=0)[None]
        else:
            held, first, last = (
                np.zeros(1, np.int64),
                low[used].min(axis=0)[None],
                high[used].max(axis=0)[None],
            )
    else:
        held = image[used].astype(np.int64)
        starts = np.flatnonzero(np.r_[True, held[1:] != held[:-1]])
        held = held[starts]
        first, last = (
            np.minimum.reduceat(low[used], starts),
            np.maximum.reduceat(high[used], starts),
        )
    width = last[:, 0] - first[:, 0]
    sizes = width * (last[:, 1] - first[:, 1])
    offset = np.cumsum(sizes) - sizes
    boxes = list(
        zip(
            held.tolist(),
            first[:, 1].tolist(),
            first[:, 0].tolist(),
            last[:, 1].tolist(),
            last[:, 0].tolist(),
            offset.tolist(),
        )
    )
    winner = np.empty(int(sizes.sum()), dtype=np.int64)
    winner.fill(-1)
    # per image: the index in winner of its pixel (0, 0) and its box's width (0 without a box)
    origin, stride = np.zeros(count), np.zeros(count)
    origin[held] = offset - first[:, 1] * width - first[:, 0]
    stride[held] = width
    # axes turned so that both tests rise along a row: |c u0 + b| is then |c |u0| + b'| exactly
    turn_u, turn_v = np.copysign(1.0, cos), np.copysign(1.0, -sin)
    # what each line needs of its region, one row per quantity (float64; pixel indices are exact)
    columns = np.empty((16, len(regions)))
    u0, v0, u1, v1 = columns[3], columns[4], columns[5], columns[6]
    np.multiply(turn_u, cos, out=u0)
    np.multiply(turn_v, -sin, out=v0)
    np.multiply(turn_u, sin, out=u1)
    np.multiply(turn_v, cos, out=v1)
    # rows whose run ends can be solved (see _run): slopes not tiny against every magnitude involved
    solvable = np.minimum(u0, v0) > 1e-12 * (np.abs(regions).sum(axis=1) + 2.0 * size + 5.0)
    inverse = 1.0 / np.where(solvable, u0 * v0, 1.0)
    # the along- and across-test quantities in adjacent rows: both tests then run as one
    dx0 = 0.5 - regions[:, X]
    columns[0] = regions[:, Y]
    np.multiply(dx0, u0, out=columns[1])
    np.multiply(dx0, v0, out=columns[2])
    np.multiply(inverse, v0, out=columns[7])
    np.multiply(inverse, u0, out=columns[8])
    columns[9], columns[10] = half_opening, half_jaw
    columns[11], columns[12], columns[13] = low[:, 0], low[:, 1], high[:, 0] - 1
    if image is None:
        columns[14], columns[15] = origin[0], stride[0]
    else:
        in_image = image.astype(np.int64)
        columns[14], columns[15] = origin[in_image], stride[in_image]
    if area.sum() <= BATCH_PIXELS and solvable.all():
        _paint(winner, columns, extent[:, 1], None, True)
        return winner, boxes
    # batches of consecutive rectangles with at most BATCH_PIXELS candidates (one if larger)
    index = np.flatnonzero(used)
    total, start = np.cumsum(area[index]), 0
    while start < len(index):
        before = total[start - 1] if start else 0
        end = max(int(np.searchsorted(total, before + BATCH_PIXELS, side="right")), start + 1)
        batch = index[start:end]
        for solve in (True, False):
            chosen = batch[solvable[batch] == solve]
            if len(chosen):
                _paint(winner, columns, extent[chosen, 1], chosen, solve)
        start = end
    return winner, boxes


def _paint(winner, columns, heights, index, solve: bool) -> None:
    """Raise ``winner`` to ``i`` on every pixel whose centre is inside region ``i``, for ``i`` in ``index``.

    Parameters
    ----------
    winner : ndarray, (n,) int64
        Region indices over a window of each image, updated in place.
    columns : ndarray, (16, N) float64
        Per region: centre y; ``(½ - x) u_x`` and ``(½ - x) v_x``; the turned
        axes' x (``u_x``, ``v_x``), then their y; 1 / u_x, 1 / v_x; half
        opening, half jaw; its bounding box's first column, first row and last
        column; the index in ``winner`` of its image's pixel (0, 0) and the
        length of a row there. Rows 1-10 are (along, across) pairs.
    heights : ndarray, (n,) int64
        Bounding box heights of the regions ``index``.
    index : ndarray or None, (n,) int64
        The regions to paint; None: all of them.
    solve : bool
        Solve the run of each row (:func:`_run`) or test every pixel.
    """
    # one line per (region, image row) of a bounding box (np.repeat copies columns 2x faster
    # than gathering them by owner)
    region, position = _expand(heights)
    owner = region if index is None else index[region]
    lines = np.repeat(columns if index is None else columns[:, index], heights, axis=1)
    y, first, top, last = lines[0], lines[11], lines[12], lines[13]
    slope, half = lines[3:5], lines[9:11]
    row = top + position
    dy = row + 0.5 - y
    base = lines[1:3] + dy * lines[5:7]  # the along and across tests' values at column 0
    line_start = lines[14] + row * lines[15]  # index in winner of column 0 (exact integers)
    if solve:
        begin, end = _run(base, slope, lines[7:9], half)
        begin = np.maximum(np.maximum(begin[0], begin[1]), first)
        counts = np.maximum(np.minimum(np.minimum(end[0], end[1]), last) - begin + 1.0, 0.0)
        counts = counts.astype(np.int64)
        starts = np.cumsum(counts) - counts
        pixel = np.repeat((line_start + begin).astype(np.int64) - starts, counts)
        pixel += np.arange(len(pixel))
        owners = np.repeat(owner, counts)
    else:
        # the per-pixel test on every candidate pixel of the lines
        line, at = _expand((last - first).astype(np.int64) + 1)
        column = first[line] + at
        inside = (np.abs(column * slope[0, line] + base[0, line]) <= half[0, line]) & (
            np.abs(column * slope[1, line] + base[1, line]) <= half[1, line]
        )
        pixel = (line_start[line] + column)[inside].astype(np.int64)
        owners = owner[line[inside]]
    np.maximum.at(winner, pixel, owners)


def _run(base, slope, inverse, half):
    """Columns ``c`` of each line with ``|c * slope + base| <= half``: ``[begin, end]`` (float64).

    In float64, ``q(c) = fl(fl(c slope) + base)`` with ``slope > 0`` is
    non-decreasing in the integer ``c``, so the test holds from
    ``min {c: q(c) >= -half}`` to ``max {c: q(c) <= half}``. Both ends are
    solved in real arithmetic, then settled by evaluating ``q`` on the columns
    next to them: as ``slope`` is not tiny against the magnitudes involved, the
    solution lies within a thousandth of a column of where ``q`` crosses.

    Parameters
    ----------
    base : ndarray, float64
        ``b``, the test's value at column 0, exactly as the per-pixel test computes it; one
        element per line (any shape, e.g. ``(2, L)`` for both tests of ``L`` lines).
    slope : ndarray, float64
        Positive slope per column; ``inverse`` its reciprocal (approximate).
    half : ndarray, float64
        Half-width of the test.

    Returns
    -------
    begin, end : ndarray, float64
        Integers, shaped as ``base``; the run is empty when ``end < begin``.
    """
    centre, width = base * inverse, half * inverse
    begin = np.negative(width)
    begin -= centre
    end = np.subtract(width, centre, out=width)
    np.ceil(begin, out=begin)
    np.floor(end, out=end)
    low = np.negative(half)
    value = np.empty_like(base)  # q at a column next to an end, one line after the other
    # begin - 1, begin or begin + 1 is the first column with q >= -half (q is non-decreasing)
    first = begin - 1.0
    np.multiply(first, slope, out=value)
    value += base
    outside_before = value < low
    np.multiply(begin, slope, out=value)
    value += base
    first += outside_before
    first += value < low
    # end - 1, end or end + 1 is the last column with q <= half
    last = end + 1.0
    np.multiply(last, slope, out=value)
    value += base
    outside_after = value > half
    np.multiply(end, slope, out=value)
    value += base
    last -= outside_after
    last -= value > half
    return first, last
