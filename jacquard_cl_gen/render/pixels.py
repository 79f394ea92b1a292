"""Per-pixel helpers for ``(S, S, 3)`` float32 images, each one exact IEEE operation per element.

Colour work is done plane by plane and interleaved with ``cv2.merge`` (a copy,
so exact), which is several times faster than numpy broadcasting over a
trailing axis of length 3. Multiplications are numpy's (one correctly rounded
product per element); OpenCV arithmetic is avoided because its vectorised
paths may fuse or reorder operations.
"""

from __future__ import annotations

import cv2
import numpy as np

from jacquard_cl_gen.render.exact import unit_to_uint8


def channels(plane_of) -> np.ndarray:
    """``(S, S, 3)`` float32 from ``plane_of(k)`` → the ``(S, S)`` float32 plane of channel ``k``."""
    return cv2.merge([np.ascontiguousarray(plane_of(k), dtype=np.float32) for k in range(3)])


def times_plane(image: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """``image * plane[..., None]``: ``(S, S, 3)`` times an ``(S, S)`` plane, float32."""
    plane = np.ascontiguousarray(plane, dtype=np.float32)
    return np.multiply(image, cv2.merge([plane, plane, plane]), dtype=np.float32)


def times_color(image: np.ndarray, factors) -> np.ndarray:
    """``image * factors``: each channel scaled by its float32 factor ``(3,)``."""
    return np.multiply(
        image, np.asarray(factors, dtype=np.float32).reshape(1, 1, 3), dtype=np.float32
    )


def to_uint8(image: np.ndarray) -> np.ndarray:
    """Float RGB in ``[0, 1]`` → uint8: ``rint(clip(x, 0, 1) × 255)`` in float32, ties to even."""
    return unit_to_uint8(np.asarray(image, dtype=np.float32))


def lookup(levels: np.ndarray, table: np.ndarray) -> np.ndarray:
    """``table[levels]`` per channel: ``(S, S, 3)`` uint8 levels through a ``(1, 256, 3)`` table
    (one column per channel) or a ``(256,)`` one (every channel), any dtype OpenCV takes. A lookup copies table entries (no
    arithmetic), so it is exact; ``cv2.LUT`` does it in one pass, many times faster than numpy's
    gather."""
    return cv2.LUT(np.ascontiguousarray(levels, dtype=np.uint8), np.ascontiguousarray(table))


def level_image() -> np.ndarray:
    """``(1, 256, 3)`` uint8: every level in every channel, the input that turns a per-pixel,
    per-channel operation on 8-bit levels into its :func:`lookup` table."""
    return np.repeat(np.arange(256, dtype=np.uint8)[None, :, None], 3, axis=2)


def unit(levels: np.ndarray) -> np.ndarray:
    """8-bit levels as float32 in ``[0, 1]``: ``float32(level) * float32(1 / 255)`` (from a
    table of the 256 products)."""
    return lookup(levels, _UNIT)


_UNIT = np.arange(256, dtype=np.uint8).astype(np.float32) * np.float32(1.0 / 255.0)
_UNIT.setflags(write=False)


def curve(image: np.ndarray, table: np.ndarray) -> np.ndarray:
    """A tone curve through a 256-entry float32 table, on the image quantised to 8 bits.

    ``table`` is ``(256,)`` (all channels) or ``(1, 256, 3)`` (one column per channel); the
    result is float32 ``(S, S, 3)``.
    """
    levels = to_uint8(image)
    table = np.asarray(table, dtype=np.float32)
    if table.ndim == 1:
        return table[levels]
    return np.take_along_axis(table[0], levels.reshape(-1, 3).astype(np.intp), 0).reshape(
        levels.shape
    )
