"""The per-sample pipeline every framework shares (numpy only): augmentation, moving a sample's
pixels and rectangles, and the reference trainer's network input.

:func:`augmentation` draws the paper's random rotation and zoom from sha256,
:func:`transform_sample` resizes, rotates and zooms pixels and rectangles alike, and
:func:`network_input` normalises depth and RGB as the GR-ConvNet loaders do. All three are also
importable from :mod:`jacquard_cl_gen.data`, and so is :class:`Sample`, defined here. Nothing here
imports torch.
"""

from __future__ import annotations

import math
import threading
from typing import NamedTuple, Optional

import cv2
import numpy as np

from .errors import ArgumentError
from .grasp import rectangles, transforms
from .seeds import augmentation_words


class Sample(NamedTuple):
    """One scene of one task's split, at the build's image size ``S``.

    What :class:`jacquard_cl_gen.data.Split` returns (and re-exports as ``data.Sample``); it is
    defined here, with the pipeline that moves it, so that this module needs nothing from
    :mod:`jacquard_cl_gen.data`.

    Attributes
    ----------
    image : ndarray, (S, S, 3) uint8
        RGB in RGB order, as rendered for the task.
    depth : ndarray, (S, S) float32
        Depth in metres.
    mask : ndarray, (S, S) uint8, or None
        Object coverage, 0 (background) .. 255 (object); ``None`` when read with ``mask=False``.
    label : int
        Class index into :attr:`jacquard_cl_gen.data.Split.classes`.
    grasps : ndarray, (M, 5) float32
        Rows ``x, y, theta_deg, opening, jaw`` in pixels at size ``S``, Jacquard convention.
    sample_id : str
        ``"<object_id>/<scene>"``.
    """

    image: np.ndarray
    depth: np.ndarray
    mask: Optional[np.ndarray]
    label: int
    grasps: np.ndarray
    sample_id: str


def augmentation(
    seed: int, epoch: int, key: str, rotations=(0, 1, 2, 3), zoom_range=(0.6, 1.0)
) -> tuple[int, float]:
    """The paper's random augmentation of one sample, derived from sha256 (no RNG state).

    Parameters
    ----------
    seed, epoch : int
        Run seed and epoch; a new epoch draws new parameters.
    key : str
        Identifies the sample, e.g. ``"T5/train/<object_id>/<scene>"``.
    rotations : sequence of int
        Allowed counter-clockwise quarter turns (``np.rot90`` sense).
    zoom_range : (float, float)
        Zoom factors ``lo <= z <= hi`` within ``(0, 1]`` (the central ``z * S`` square is kept).

    Returns
    -------
    (k, z) : (int, float)
        Quarter turns and zoom factor. Same arguments give the same values on every machine.
    """
    lo, hi = (float(v) for v in zoom_range)
    if not 0.0 < lo <= hi <= 1.0:
        raise ArgumentError(f"zoom_range must satisfy 0 < lo <= hi <= 1, got {tuple(zoom_range)}")
    if len(rotations) == 0:
        raise ArgumentError("rotations must hold at least one quarter-turn count")
    turn_word, zoom_word = augmentation_words(seed, epoch, key)
    k = int(rotations[turn_word % len(rotations)]) % 4
    z = lo + (hi - lo) * (zoom_word / 2.0**64)
    return k, float(z)


def transform_sample(
    sample: Sample, size: int | None = None, rotation: int = 0, zoom: float = 1.0
) -> Sample:
    """Resize, rotate and zoom one sample; pixels and grasp rows move identically.

    Parameters
    ----------
    sample : Sample
        As read from a :class:`Split` (square images of size ``S``); ``mask`` may be ``None``.
    size : int, optional
        Output size; image, depth and mask are resized with ``cv2.INTER_AREA`` (whole image,
        no crop) and grasps scaled by ``size / S``. ``None`` keeps ``S``.
    rotation : int
        Counter-clockwise quarter turns, as ``np.rot90`` (:func:`.grasp.rectangles.rot90`).
    zoom : float
        In ``(0, 1]``: keep the central ``zoom * size`` square and resize it back
        (bilinear for image, depth and the soft mask; :func:`.grasp.rectangles.zoom`).

    Returns
    -------
    Sample
        New arrays (same dtypes); ``grasps`` ``(M, 5)`` at the output size, float32 (float64 when
        the input rows are float64, so that chained transforms lose nothing). Rows whose
        rectangle leaves the image are kept: the transform is exact, the map drawing clips.
    """
    arrays = {"image": sample.image, "depth": sample.depth, "mask": sample.mask}
    arrays = {name: a for name, a in arrays.items() if a is not None}  # mask may be left out
    arrays, grasps = _move(arrays, sample.grasps, size, rotation, zoom)
    return sample._replace(grasps=grasps, **arrays)


class Scratch(threading.local):
    """Buffers one thread reuses from call to call, by name (each thread has its own).

    For a caller that uses moved pixels at once and keeps none of them, e.g. a dataset item
    made from them: the next call overwrites them. Memory written moments ago is still in the
    CPU's cache, which fresh arrays are not.
    """

    def __init__(self):
        self.buffers = {}

    def get(self, key, shape: tuple, dtype) -> np.ndarray:
        buffer = self.buffers.get(key)
        if buffer is None or buffer.shape != shape or buffer.dtype != dtype:
            buffer = self.buffers[key] = np.empty(shape, dtype)
        return buffer


def _move(
    arrays: dict,
    grasps,
    size: int | None,
    rotation: int,
    zoom: float,
    scratch: Scratch | None = None,
) -> tuple[dict, np.ndarray]:
    """The arrays and rows of :func:`transform_sample`: ``({name: array}, grasps)``.

    With ``scratch`` the pixels are written into its buffers (valid until its next use) instead
    of new arrays; the values are the same. An array no step changes is returned as given.
    """

    def target(step, name, shape, dtype):
        return None if scratch is None else scratch.get((step, name), shape, dtype)

    # float32 rows stay float32; float64 rows stay float64 (chained transforms then stay exact)
    out_dtype = np.float64 if np.asarray(grasps).dtype == np.float64 else np.float32
    grasps = rectangles.as_rows(grasps)
    source = arrays["image"].shape[0]
    out = source if size is None else int(size)
    turns = int(rotation) % 4
    matrix = transforms.zoom_matrix(out, zoom) if zoom != 1.0 else None  # one for all the arrays
    # each array through every step before the next array: the pixels a step reads were written
    # moments ago by the step before, and are still in the CPU's cache
    moved = {}
    for n, a in arrays.items():
        if out != source:
            a = cv2.resize(
                a,
                (out, out),
                dst=target("resize", n, (out, out) + a.shape[2:], a.dtype),
                interpolation=cv2.INTER_AREA,
            )
        if turns:
            a = _rot90(a, turns, target("turn", n, a.shape, a.dtype))
        if matrix is not None:
            a = transforms.warp_zoom(a, matrix, dst=target("zoom", n, a.shape, a.dtype))
        moved[n] = a if a.flags.c_contiguous else np.ascontiguousarray(a)
    if out != source:
        grasps = rectangles.scale(grasps, out / source)
    if turns or matrix is not None:
        grasps = rectangles.rot90_zoom(grasps, turns, zoom, out)  # rot90, then zoom
    return moved, grasps.astype(out_dtype)


_CV2_TURNS = {1: cv2.ROTATE_90_COUNTERCLOCKWISE, 2: cv2.ROTATE_180, 3: cv2.ROTATE_90_CLOCKWISE}


def _rot90(array: np.ndarray, k: int, dst: np.ndarray | None = None) -> np.ndarray:
    """``transforms.rot90_image`` (the ``np.rot90`` permutation) in one cv2 pass: numpy's strided
    copy of a turned ``(S, S, 3)`` uint8 image costs ~25x more. Tests compare it with ``np.rot90``."""
    k = int(k) % 4
    return cv2.rotate(array, _CV2_TURNS[k], dst=dst) if k else array


#: ``level / 255`` in float32 for every 8-bit level (the first rounding of the RGB input)
_LEVELS = np.divide(np.arange(256, dtype=np.uint8), np.float32(255.0), dtype=np.float32)
_LEVELS.setflags(write=False)


def _mean(depth: np.ndarray) -> float:
    """``depth.mean(dtype=np.float64)``, bit for bit, and faster where the sum is exact.

    numpy adds the float64 values of the pixels in blocks; when every partial sum is exactly
    representable in float64, any order of additions gives the same exact total, so OpenCV's
    double-precision ``sumElems`` gives numpy's value. That holds when all values are positive
    and finite and ``count * max < 2**(29 + E)``, ``E`` the binary exponent of the smallest
    (``frexp``): each value is then a multiple of ``2**(E - 24)`` and every partial sum below
    ``2**(53 + E - 24)``. The test asks for half of that bound, a margin for its own rounding
    (depth in metres passes it by far). Otherwise numpy's mean is used.
    """
    if depth.ndim == 2 and depth.flags.c_contiguous and depth.size:
        low, high = cv2.minMaxLoc(depth)[:2]
        exact = 2.0**-120 < low <= high < 2.0**120 and depth.size * high < math.ldexp(
            1.0, 28 + math.frexp(low)[1]
        )
        if exact:
            total = cv2.sumElems(depth)[0]
            if math.isfinite(total):
                return total / depth.size
    return float(depth.mean(dtype=np.float64))


def network_input(
    image: np.ndarray, depth: np.ndarray, depth_only: bool = False, out: np.ndarray | None = None
) -> np.ndarray:
    """The reference trainer's input: channels depth, R, G, B, each ``(S, S)`` float32.

    Depth minus its own mean, clipped to ``[-1, 1]`` (metres); RGB divided by 255 minus its
    global mean (one mean over all pixels and channels), as the GR-ConvNet loaders do.

    Parameters
    ----------
    out : ndarray, optional
        C-contiguous ``(4, S, S)`` (``(1, S, S)`` with ``depth_only``) float32 array to write
        into, e.g. one image of a batch array; returned.

    Returns
    -------
    ndarray, (4, S, S) float32 (``(1, S, S)`` with ``depth_only``)
    """
    depth = np.asarray(depth, dtype=np.float32)
    shape = (1 if depth_only else 4,) + depth.shape
    if out is None:
        out = np.empty(shape, dtype=np.float32)
    elif out.shape != shape or out.dtype != np.float32 or not out.flags.c_contiguous:
        raise ArgumentError(
            f"out must be a C-contiguous {shape} float32 array, not {out.dtype} {out.shape}"
        )
    np.subtract(depth, np.float32(_mean(depth)), out=out[0])
    np.clip(out[0], -1.0, 1.0, out=out[0])
    if depth_only:
        return out
    image = np.asarray(image)
    if image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3:
        # cv2: the planes and the channel means in one pass each; then each level's value
        # ``level / 255 - mean`` (the same two float32 roundings) from a 256-entry table, all
        # three planes in one lookup, over them as one row (OpenCV's lookup of a 2-D array
        # row by row takes a third longer; a lookup is exact whatever the shape)
        planes = np.empty((3,) + image.shape[:2], dtype=np.uint8)
        cv2.split(image, list(planes))
        red, green, blue = cv2.mean(image)[:3]
        table = np.subtract(_LEVELS, np.float32((red + green + blue) / 3 / 255.0))
        cv2.LUT(planes.reshape(1, -1), table, dst=out[1:].reshape(1, -1))
        return out
    planes, mean = np.moveaxis(image, -1, 0), float(image.mean(dtype=np.float64)) / 255.0
    for channel, plane in enumerate(planes, start=1):
        np.divide(plane, np.float32(255.0), out=out[channel], dtype=np.float32)
        out[channel] -= np.float32(mean)
    return out
