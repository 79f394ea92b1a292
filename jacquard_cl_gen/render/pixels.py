"""Fast per-pixel helpers for ``(S, S, 3)`` float32 images.

Numpy broadcasting over a trailing axis of length 3 is several times slower
than whole-plane arithmetic, so colour work is done plane by plane and merged
with OpenCV, and per-channel scaling uses OpenCV's scalar arithmetic.
"""
from __future__ import annotations

import cv2
import numpy as np


def channels(plane_of) -> np.ndarray:
    """``(S, S, 3)`` float32 from ``plane_of(k)`` → the ``(S, S)`` float32 plane of channel ``k``."""
    return cv2.merge([np.ascontiguousarray(plane_of(k), dtype=np.float32) for k in range(3)])


def times_plane(image: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """``image * plane[..., None]``: ``(S, S, 3)`` times an ``(S, S)`` plane, float32."""
    plane = np.ascontiguousarray(plane, dtype=np.float32)
    return cv2.multiply(image, cv2.merge([plane, plane, plane]))


def times_color(image: np.ndarray, factors) -> np.ndarray:
    """``image * factors``: each channel scaled by its factor ``(3,)``."""
    f = [float(v) for v in factors]
    return cv2.multiply(image, (f[0], f[1], f[2], 0.0))


def to_uint8(image: np.ndarray) -> np.ndarray:
    """Float RGB in ``[0, 1]`` → uint8: ×255, rounded half to even, clipped to 0..255."""
    return cv2.convertScaleAbs(np.maximum(image, np.float32(0.0)), alpha=255.0)


def curve(image: np.ndarray, table: np.ndarray) -> np.ndarray:
    """A tone curve through a 256-entry float32 table, on the image quantised to 8 bits.

    ``table`` is ``(256,)`` (all channels) or ``(1, 256, 3)`` (one column per channel); the
    result is float32, shaped like the table's channels.
    """
    return cv2.LUT(to_uint8(np.minimum(image, np.float32(1.0))), table)
