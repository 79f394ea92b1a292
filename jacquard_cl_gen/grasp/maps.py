"""Training maps (GG-CNN style): quality, cos 2φ, sin 2φ and width.

Each rectangle paints its *compact* region (same centre and angle, the middle
third of the opening, the full jaw). A pixel ``(r, c)`` is inside when its
centre ``(c + ½, r + ½)`` lies inside the region (boundary included).
Rectangles are painted in the order given, the last one wins where they
overlap, as in the public code.

The pixels each region covers come from :mod:`.raster`, exactly those a
per-pixel test accepts. Two shortcuts leave every map byte as it was: a
rectangle that a later one of the same centre, angle and opening with a jaw at
least as wide paints over entirely is not drawn (Jacquard lists each grasp once
per jaw size), and :func:`draw_map_batch` draws the rectangles of several
images in one pass.
"""

from __future__ import annotations

from typing import NamedTuple, Optional, Sequence

import numpy as np

from ..errors import ArgumentError
from .raster import last_covering, per_image
from .rectangles import JAW, OPENING, as_rows, compact, phi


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


def draw_maps(
    grasps, size: int, width_scale: Optional[float] = None, out: Optional[np.ndarray] = None
) -> GraspMaps:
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
    out : ndarray, optional
        ``(4, size, size)`` float32 array to draw into (the maps are then its planes): saves
        stacking them for a network target.

    Returns
    -------
    GraspMaps
        Four ``(size, size)`` float32 maps.

    Examples
    --------
    >>> maps = draw_maps([[16, 16, 0, 12, 6]], 32)
    >>> maps.quality.shape, maps.quality.dtype.name
    ((32, 32), 'float32')
    >>> int(maps.quality.sum()), float(maps.quality[16, 16]), float(maps.quality[0, 0])
    (24, 1.0, 0.0)
    >>> float(maps.cos[16, 16]), float(maps.sin[16, 16]), float(maps.width[16, 16])
    (1.0, 0.0, 0.75)
    """
    size = int(size)
    if out is None:
        out = np.empty((4, size, size), dtype=np.float32)
    elif out.shape != (4, size, size) or out.dtype != np.float32:
        raise ArgumentError(
            f"out must be a (4, {size}, {size}) float32 array, not {out.dtype} {out.shape}"
        )
    draw_map_batch([grasps], size, width_scale, out=out[None])
    return GraspMaps(*out)


def draw_map_batch(
    grasps: Sequence, size: int, width_scale=None, out: Optional[np.ndarray] = None
) -> np.ndarray:
    """The maps of several images at once: ``out[b]`` equals ``np.stack(draw_maps(grasps[b], ...))``.

    Every image's rectangles go through one pass of the drawing, so its fixed cost (a few
    dozen numpy calls: about a quarter of an image's drawing at 224 px with ~110 rectangles)
    is paid once per batch rather than once per image. A DataLoader's batch fetch
    (:meth:`jacquard_cl_gen.torch_data.GraspDataset.__getitems__`) draws its maps this way.

    Parameters
    ----------
    grasps : sequence of array_like
        The ``(N_b, 5)`` rows of each image, as for :func:`draw_maps`.
    size : int
        Map side ``S``, the same for every image.
    width_scale : float or sequence of float, optional
        One ``W`` for all images or one per image. Default ``size / 2``.
    out : ndarray, optional
        ``(B, 4, size, size)`` float32 array to draw into.

    Returns
    -------
    ndarray, (B, 4, S, S) float32
        Planes quality, cos, sin, width of each image.

    Examples
    --------
    >>> rows = [[[16, 16, 0, 12, 6]], [[8, 20, 45, 9, 4]]]
    >>> batch = draw_map_batch(rows, 32)
    >>> batch.shape
    (2, 4, 32, 32)
    >>> np.array_equal(batch[1], np.stack(draw_maps(rows[1], 32)))
    True
    """
    size, count = int(size), len(grasps)
    scale: float | np.ndarray  # one for the batch, or one per image
    if width_scale is None or np.ndim(width_scale) == 0:
        scale = size / 2.0 if width_scale is None else float(width_scale)
        if not scale > 0:
            raise ArgumentError(f"width_scale must be positive, got {width_scale}")
    else:
        scale = np.asarray(width_scale, dtype=np.float64)
        if scale.shape != (count,) or not (scale > 0).all():
            raise ArgumentError(f"width_scale must be positive, one per image, got {width_scale}")
    if out is None:
        out = np.empty((count, 4, size, size), dtype=np.float32)
    elif out.shape != (count, 4, size, size) or out.dtype != np.float32:
        raise ArgumentError(
            f"out must be a ({count}, 4, {size}, {size}) float32 array, not {out.dtype} {out.shape}"
        )
    parts = [as_rows(g) for g in grasps]
    rows = np.ascontiguousarray(
        parts[0] if count == 1 else np.concatenate(parts) if count else np.zeros((0, 5))
    )
    if not np.all(np.isfinite(rows)):
        raise ArgumentError("grasp rows must be finite")
    # rectangles that a later one paints over entirely are left out: they never show
    lengths = np.array([len(p) for p in parts], dtype=np.int64)
    hidden = _overdrawn(rows, lengths)
    if hidden is not None:
        kept = np.flatnonzero(~hidden)
        rows = rows[kept]
        lengths = np.bincount(
            np.searchsorted(np.cumsum(lengths), kept, side="right"), minlength=count
        )
    spans = np.cumsum(lengths)
    # per-rectangle values, then the values outside every region: one 16-byte record per rectangle
    angle = 2.0 * phi(rows)
    table = np.empty((len(rows) + 1, 4), dtype=np.float32)
    table[:-1, 0] = 1.0
    table[:-1, 1], table[:-1, 2] = per_image(np.cos, angle, spans), per_image(np.sin, angle, spans)
    table[:-1, 3] = np.clip(
        rows[:, OPENING] / (scale if np.ndim(scale) == 0 else np.repeat(scale, lengths)), 0.0, 1.0
    )
    table[-1] = outside = (0.0, 1.0, 0.0, 0.0)
    image = None if count == 1 else np.repeat(np.arange(count, dtype=np.float64), lengths)
    covered = last_covering(compact(rows), size, image, count, spans)
    boxes = {} if covered is None else {box[0]: box[1:] for box in covered[1]}
    records = table.view(np.complex128)[:, 0]
    constant = _constant_planes(size, outside)
    for index in range(count):
        # the planes copied from constant ones (faster than numpy's fill on memory not in the
        # CPU's cache), then the box written while they are still in the cache
        np.copyto(out[index], np.reshape(outside, (4, 1, 1)) if constant is None else constant)
        box = boxes.get(index)
        if box is not None:
            top, left, bottom, right, start = box
            values = records.take(covered[0][start : start + (bottom - top) * (right - left)])
            values = values.view(np.float32).reshape(bottom - top, right - left, 4)
            out[index, :, top:bottom, left:right] = values.transpose(2, 0, 1)
    return out


#: Largest map side whose constant planes are kept (4 planes of 1024² float32 are 16 MiB).
CONSTANT_PLANES_UP_TO = 1024
_CONSTANT_PLANES: dict = {}


def _constant_planes(size: int, values: tuple) -> Optional[np.ndarray]:
    """Read-only ``(len(values), size, size)`` float32 planes of ``values``, made once per size
    (a few sizes are kept); None above :data:`CONSTANT_PLANES_UP_TO`."""
    if size > CONSTANT_PLANES_UP_TO:
        return None
    planes = _CONSTANT_PLANES.get((size, values))
    if planes is None:
        if len(_CONSTANT_PLANES) >= 8:
            _CONSTANT_PLANES.clear()
        planes = np.empty((len(values), size, size), dtype=np.float32)
        planes[...] = np.reshape(values, (-1, 1, 1))
        planes.setflags(write=False)
        _CONSTANT_PLANES[size, values] = planes
    return planes


def _overdrawn(rows: np.ndarray, lengths: np.ndarray, reach: int = 8):
    """Rows painted over entirely by a later row of the same image, or None when there are none.

    A row is marked when one of the next ``reach`` rows, in the same run of consecutive rows
    equal in x, y, theta and opening (bit for bit), has a jaw at least as wide. Such a pair
    shares its centre, axes and opening, so every pixel test of the earlier row is the later
    row's with a smaller or equal half jaw: each pixel the earlier row paints, the later paints
    too, with the same record (quality, angle and width do not depend on the jaw), and the maps
    are the same without it. Jacquard lists each grasp once per jaw size, so this leaves out a
    third to a half of the rows; a row not marked is simply drawn.
    """
    if len(rows) < 2:
        return None
    bits = rows.view(np.int64)
    # the four fields equal: four True bytes, read as one 32-bit word
    link = (bits[1:, :JAW] == bits[:-1, :JAW]).view(np.int32)[:, 0] == 0x01010101
    if len(lengths) > 1:
        ends = np.cumsum(lengths)[:-1]
        link[ends[(ends > 0) & (ends < len(rows))] - 1] = False  # never across two images
    if not link.any():
        return None
    covered = np.zeros(len(rows), dtype=bool)
    jaw = np.abs(rows[:, JAW])
    chain, step = link, 1  # chain[i]: rows i and i + step in one run
    while step <= reach and chain.any():
        covered[:-step] |= chain & (jaw[step:] >= jaw[:-step])
        chain = chain[:-1] & link[step:]
        step += 1
    return covered if covered.any() else None
