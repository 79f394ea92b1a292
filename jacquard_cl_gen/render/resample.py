"""Resizing, shifting and blurring as separable weighted sums in a fixed order.

Each output sample along one axis is ``sum_k w[j, k] * x[idx[j, k]]``, summed in
increasing ``k`` with one numpy multiply and one add per term (no BLAS, no
library reduction whose order could change). Area weights are integers, so a
resized 8-bit image is an exact integer sum, divided once in float64; float data
use sums of the same integer weights in a fixed order, divided once.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np

from jacquard_cl_gen.render.exact import exp2, LOG2_E


def weighted_sum(x, index, weight, axis):
    """``out[.., j, ..] = sum_k weight[j, k] * x[.., index[j, k], ..]`` along ``axis``, ``k`` ascending.

    All ``K`` terms are gathered and multiplied in one call each (every product rounded once,
    in the dtype of ``x * weight``), then added in increasing ``k``: the same products and sums,
    in the same order, as one multiply and one add per term, with far fewer calls on the small
    grids of value noise.

    Parameters
    ----------
    x : numpy.ndarray
        Any dtype; the products take the dtype of ``x * weight``.
    index : (n, K) int64
        Source positions (already clamped or reflected into ``x``).
    weight : (n, K) numeric
        Weights; a zero weight still adds its (zero) term, which keeps the order fixed.
    axis : int
    """
    axis = axis % x.ndim
    terms = np.take(x, index.T, axis=axis)  # (.., K, n, ..)
    shape = [1] * terms.ndim
    shape[axis], shape[axis + 1] = weight.shape[1], weight.shape[0]
    w = weight.T.reshape(shape)
    if np.result_type(terms, w) == terms.dtype:
        products = np.multiply(terms, w, out=terms)
    else:
        products = terms * w
    out = products[(slice(None),) * axis + (0,)]
    for k in range(1, weight.shape[1]):
        out += products[(slice(None),) * axis + (k,)]
    return out


def area_taps(n_in: int, n_out: int):
    """Integer area weights from ``n_in`` to ``n_out`` samples.

    Source pixel ``i`` spans ``[i·n_out, (i+1)·n_out)`` and output pixel ``j`` spans
    ``[j·n_in, (j+1)·n_in)`` on a common integer axis; the weight is their overlap
    divided by ``g = gcd(n_in, n_out)``, so the weights of one output sum to ``n_in / g``
    (for 1024 → 224: weights 0..7 that sum to 32).

    Returns
    -------
    index : (n_out, K) int64
    weight : (n_out, K) int64
    total : int
        ``n_in / g``, the sum of every row of ``weight``.
    """
    g = math.gcd(n_in, n_out)
    j = np.arange(n_out, dtype=np.int64)
    first = (j * n_in) // n_out
    last = ((j + 1) * n_in - 1) // n_out
    width = int((last - first).max()) + 1
    index = first[:, None] + np.arange(width, dtype=np.int64)[None, :]
    lo = np.maximum(index * n_out, (j * n_in)[:, None])
    hi = np.minimum((index + 1) * n_out, ((j + 1) * n_in)[:, None])
    weight = np.maximum(hi - lo, 0) // g
    return np.minimum(index, n_in - 1), weight, n_in // g


def _area_rows(data, n_out: int, kind):
    """Area sums along axis 0 of a 2-D array (integer weights of :func:`area_taps`) in ``kind``.

    The weights repeat every ``n_in / g`` source and ``n_out / g`` output rows, so the axis
    is cut into ``g`` periods and each output row of a period is a sum of whole strided views
    (one per source row it touches, all ``g`` periods at once): the first row at its overlap,
    the rows inside at ``n_out / g``, the last at its overlap, added in that order.
    """
    n_in = data.shape[0]
    g = math.gcd(n_in, n_out)
    per_in, per_out = n_in // g, n_out // g
    blocks = data.reshape((g, per_in) + data.shape[1:])
    out = np.empty((g, per_out) + data.shape[1:], kind)
    for j in range(per_out):
        start, stop = j * per_in, (j + 1) * per_in  # in 1/per_out of a source row
        first, last = start // per_out, (stop - 1) // per_out
        if first == last:
            np.multiply(blocks[:, first], per_in, out=out[:, j], dtype=kind)
            continue
        acc = np.multiply(blocks[:, first], (first + 1) * per_out - start, dtype=kind)
        if last > first + 1:
            inner = blocks[:, first + 1].astype(kind)
            for i in range(first + 2, last):
                inner += blocks[:, i]
            inner *= kind(per_out)
            acc += inner
        acc += np.multiply(blocks[:, last], stop - last * per_out, dtype=kind)
        out[:, j] = acc
    return out.reshape((n_out,) + data.shape[1:])


def area_sum(image: np.ndarray, height: int, width: int):
    """Area-resize sums of an image to ``height`` x ``width`` (first two axes).

    Integer input gives exact integer sums (the narrowest of uint16/int32/int64 that holds
    them); float input sums of the same integer weights in a fixed order (float32 for float32
    input, else float64). Rows are
    summed first, then columns (on the transpose, so both passes read whole rows).

    Returns
    -------
    sums : numpy.ndarray
        ``(height, width, ...)``.
    divisor : int
        Divide ``sums`` by it for the area mean.
    """
    n_rows, n_cols = image.shape[:2]
    rows_total, cols_total = n_rows // math.gcd(n_rows, height), n_cols // math.gcd(n_cols, width)
    divisor = rows_total * cols_total
    if image.dtype.kind in "iub":
        largest = (
            int(np.iinfo(image.dtype).max)
            if image.dtype.itemsize == 1
            else int(image.max(initial=0))
        )
        if image.dtype.kind == "i" and int(image.min(initial=0)) < 0:
            largest = 2**62
        first = (
            np.uint16
            if largest * rows_total < 2**16
            else np.int32
            if largest * rows_total < 2**31
            else np.int64
        )
        second = np.int32 if largest * divisor < 2**31 else np.int64
    else:  # float32 data accumulate in float32 (as precise as the stored result), others in float64
        first = second = np.float32 if image.dtype == np.float32 else np.float64
    rows = _area_rows
    trailing = image.shape[2:]
    sums = rows(np.ascontiguousarray(image).reshape(n_rows, -1), height, first)
    turned = transpose(sums.reshape((height, n_cols) + trailing))
    sums = rows(turned.reshape(n_cols, -1), width, second).reshape((width, height) + trailing)
    return transpose(sums), divisor


_CV_TRANSPOSE = frozenset(
    np.dtype(t) for t in (np.uint8, np.uint16, np.int16, np.int32, np.float32, np.float64)
)


def transpose(array: np.ndarray) -> np.ndarray:
    """The first two axes swapped, as a new C-contiguous array (a permutation: no arithmetic).

    ``cv2.transpose`` moves the elements several times faster than numpy's strided copy when
    it takes the dtype and at most 4 trailing channels; the result is the same either way.
    """
    if array.dtype in _CV_TRANSPOSE and (
        array.ndim == 2 or (array.ndim == 3 and 1 < array.shape[2] <= 4)
    ):
        return cv2.transpose(np.ascontiguousarray(array))
    return np.ascontiguousarray(array.swapaxes(0, 1))


def area_float(image: np.ndarray, height: int, width: int, per: int = 1) -> np.ndarray:
    """Area mean of any image divided by the integer ``per`` (255: 8-bit levels to ``[0, 1]``),
    float32: one division of the exact (integer input, float64) or fixed-order (float input)
    sum by ``divisor · per``, then rounded to float32."""
    sums, divisor = area_sum(image, height, width)
    return (sums / float(divisor * int(per))).astype(np.float32)


@functools.lru_cache(maxsize=64)
def linear_taps(n_in: int, n_out: int):
    """Linear interpolation taps, pixel centres aligned (``src = (j + ½) n_in / n_out - ½``),
    edges clamped. Returns ``(index (n_out, 2), weight (n_out, 2) float64)``."""
    src = (np.arange(n_out, dtype=np.float64) + 0.5) * (n_in / n_out) - 0.5
    base = np.floor(src)
    t = src - base
    base = base.astype(np.int64)
    index = np.clip(np.stack([base, base + 1], 1), 0, n_in - 1)
    return index, np.stack([1.0 - t, t], 1)


@functools.lru_cache(maxsize=64)
def cubic_taps(n_in: int, n_out: int):
    """Catmull-Rom cubic taps (pixel centres aligned, edges clamped), weights summing to 1.

    Returns ``(index (n_out, 4), weight (n_out, 4) float64)``.
    """
    src = (np.arange(n_out, dtype=np.float64) + 0.5) * (n_in / n_out) - 0.5
    base = np.floor(src)
    t = src - base
    t2 = t * t
    t3 = t2 * t
    weight = np.stack(
        [
            (t2 * 2.0 - t3 - t) * 0.5,
            (t3 * 3.0 - t2 * 5.0 + 2.0) * 0.5,
            (t2 * 4.0 - t3 * 3.0 + t) * 0.5,
            (t3 - t2) * 0.5,
        ],
        1,
    )
    base = base.astype(np.int64)
    index = np.clip(base[:, None] + np.arange(-1, 3, dtype=np.int64)[None, :], 0, n_in - 1)
    return index, weight


def resize(image: np.ndarray, height: int, width: int, taps=cubic_taps) -> np.ndarray:
    """Separable resize (rows, then columns) of a float image with ``taps`` (cubic or linear), float32."""
    data = np.asarray(image, dtype=np.float32)
    for size in (height, width):  # rows, then (on the transpose) columns: whole-row gathers
        index, weight = _float32_taps(taps, data.shape[0], size)
        data = transpose(weighted_sum(data, index, weight, 0))
    return data


@functools.lru_cache(maxsize=128)
def _float32_taps(taps, n_in: int, n_out: int):
    index, weight = taps(n_in, n_out)
    return index, weight.astype(np.float32)


@functools.lru_cache(maxsize=16)
def gaussian_taps(sigma: float):
    """Normalised Gaussian weights ``(2r+1,)`` float64 over ``-r..r``, ``r = ceil(3σ)``.

    ``exp(-k²/2σ²)`` from :func:`~jacquard_cl_gen.render.exact.exp2`, summed in increasing
    ``k`` and divided by the sum.
    """
    radius = max(1, int(math.ceil(3.0 * float(sigma))))
    k = np.arange(-radius, radius + 1, dtype=np.float64)
    raw = exp2(-(k * k) / (2.0 * float(sigma) * float(sigma)) * LOG2_E)
    total = 0.0
    for value in raw:
        total = total + float(value)
    return raw / total


def gaussian_blur(image: np.ndarray, sigma: float, border: str = "reflect") -> np.ndarray:
    """Separable Gaussian blur (rows, then columns) of a float image, float32.

    Each pass pads the axis once and adds ``w_k · padded[k : k + n]`` for ``k`` ascending.

    Parameters
    ----------
    image : numpy.ndarray
        ``(H, W)`` or ``(H, W, C)`` float.
    sigma : float
        Standard deviation in pixels (> 0); the kernel spans ±ceil(3σ).
    border : {"reflect", "zero"}
        ``reflect``: mirrored without repeating the edge (``dcb|abcd|cba``); ``zero``: zeros outside.
    """
    data = np.asarray(image, dtype=np.float32)
    taps = gaussian_taps(sigma).astype(np.float32)
    radius = len(taps) // 2
    if border == "zero":
        # a pixel farther than the radius from every non-zero one sums +0.0 terms only, and
        # inside the support's window widened by the radius every term is the one the whole
        # image gives (beyond the window the data are +0.0, as the padding is): blur that window
        window = _nonzero_window(data, radius)
        if window is None:
            return np.zeros_like(data)
        if window != (slice(0, data.shape[0]), slice(0, data.shape[1])):
            out = np.zeros_like(data)
            out[window] = _blur(data[window], taps, radius, "constant")
            return out
    mode = "constant" if border == "zero" or data.shape[0] == 1 or data.shape[1] == 1 else "reflect"
    return _blur(data, taps, radius, mode)


def _nonzero_window(data: np.ndarray, margin: int):
    """The rows and columns of the bounding box of the elements other than +0.0, widened by
    ``margin`` (within the image), as two slices; None when every element is +0.0."""
    # by their bits: -0.0 counts (its terms are -0.0, which an all-zero window would not give)
    nonzero = (
        data.view(np.uint32) != 0
        if data.dtype == np.float32 and data.flags.c_contiguous
        else (data != 0) | np.signbit(data)
    )
    if nonzero.ndim > 2:
        nonzero = nonzero.any(axis=tuple(range(2, nonzero.ndim)))
    rows, columns = np.flatnonzero(nonzero.any(axis=1)), np.flatnonzero(nonzero.any(axis=0))
    if len(rows) == 0:
        return None
    return tuple(
        slice(max(int(found[0]) - margin, 0), min(int(found[-1]) + margin + 1, n))
        for found, n in ((rows, data.shape[0]), (columns, data.shape[1]))
    )


def _blur(data: np.ndarray, taps: np.ndarray, radius: int, mode: str) -> np.ndarray:
    """The two passes of :func:`gaussian_blur` with ``np.pad`` mode ``mode``."""
    for _ in range(2):  # rows, then (on the transpose) columns: every view is whole rows
        n = data.shape[0]
        # numpy's "reflect" mirrors without repeating the edge, again and again for wide pads
        padded = np.pad(data, [(radius, radius)] + [(0, 0)] * (data.ndim - 1), mode=mode)
        # symmetric kernel: centre, then w_k (x[i-k] + x[i+k]) for k = 1..r (in place: no new arrays)
        out = padded[radius : radius + n] * taps[radius]
        pair = np.empty_like(out)
        for k in range(1, radius + 1):
            np.add(
                padded[radius - k : radius - k + n], padded[radius + k : radius + k + n], out=pair
            )
            pair *= taps[radius + k]
            out += pair
        data = transpose(out)
    return data


def shift(image: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """``out(x, y) = image(x - dx, y - dy)``, bilinear, zeros outside; float32 ``(H, W)``."""
    data = np.asarray(image, dtype=np.float32)
    for axis, offset in ((1, float(dx)), (0, float(dy))):
        n = data.shape[axis]
        whole = math.floor(offset)
        frac = np.float32(offset - whole)
        # out[x] = (1 - f) · in[x - whole] + f · in[x - whole - 1], zeros outside
        pad = abs(whole) + 2
        widths = [(0, 0)] * data.ndim
        widths[axis] = (pad, pad)
        padded = np.pad(data, widths, mode="constant")
        near = padded[(slice(None),) * axis + (slice(pad - whole, pad - whole + n),)]
        far = padded[(slice(None),) * axis + (slice(pad - whole - 1, pad - whole - 1 + n),)]
        data = near * (np.float32(1) - frac) + far * frac
    return data
