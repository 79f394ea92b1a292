"""Image operations that move pixels exactly as :mod:`.rectangles` moves grasps."""

from __future__ import annotations

import cv2
import numpy as np


def rot90_image(image: np.ndarray, k: int) -> np.ndarray:
    """``k`` counter-clockwise quarter turns of an ``(S, S[, C])`` image (as ``np.rot90``).

    Examples
    --------
    >>> image = np.arange(4).reshape(2, 2)
    >>> rot90_image(image, 1).tolist()
    [[1, 3], [0, 2]]
    >>> rot90_image(image, 5).tolist() == rot90_image(image, 1).tolist()
    True
    """
    return np.ascontiguousarray(np.rot90(image, int(k) % 4, axes=(0, 1)))


def zoom_image(
    image: np.ndarray,
    factor: float,
    interpolation: int = cv2.INTER_LINEAR,
    dst: np.ndarray | None = None,
) -> np.ndarray:
    """Keep the central ``factor * S`` square of an ``(S, S[, C])`` image and resize it back to ``S``.

    Implemented as one exact affine warp in continuous pixel coordinates (pixel
    centres at ``c + 1/2``), so that a point ``p`` of the source lands at
    ``(p - S/2) / factor + S/2``, the formula :func:`.rectangles.zoom` applies
    to grasps. ``factor`` in ``(0, 1]``; 1 returns a copy. ``dst``: an array of the image's
    shape and dtype to write into (the result is then a view of it).

    Examples
    --------
    >>> image = np.zeros((8, 8), np.uint8); image[3:5, 3:5] = 200
    >>> zoomed = zoom_image(image, 0.5, cv2.INTER_NEAREST)
    >>> int((zoomed == 200).sum())
    16
    >>> np.array_equal(zoom_image(image, 1.0), image)
    True
    """
    if factor == 1.0:
        return image.copy()
    return warp_zoom(image, zoom_matrix(image.shape[0], factor), interpolation, dst)


def zoom_matrix(size: int, factor: float) -> np.ndarray:
    """The inverse map of :func:`zoom_image` for an ``S = size`` image, as ``cv2.warpAffine``
    takes it with ``WARP_INVERSE_MAP``: made once for the arrays of one sample.

    Examples
    --------
    >>> zoom_matrix(8, 0.5).tolist()
    [[0.5, 0.0, 1.75], [0.0, 0.5, 1.75]]
    """
    # destination pixel index d (centre d + 1/2) samples source index s with
    # s + 1/2 = (d + 1/2 - S/2) * factor + S/2
    offset = 0.5 * factor - 0.5 + size / 2.0 * (1.0 - factor)
    return np.array([[factor, 0.0, offset], [0.0, factor, offset]], dtype=np.float64)


def warp_zoom(
    image: np.ndarray,
    matrix: np.ndarray,
    interpolation: int = cv2.INTER_LINEAR,
    dst: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`zoom_image` with its :func:`zoom_matrix` already made.

    Examples
    --------
    >>> image = np.arange(64, dtype=np.float32).reshape(8, 8)
    >>> np.array_equal(warp_zoom(image, zoom_matrix(8, 0.75)), zoom_image(image, 0.75))
    True
    """
    size = image.shape[0]
    warped = cv2.warpAffine(
        image,
        matrix,
        (size, size),
        dst=dst,
        flags=interpolation | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REPLICATE,
    )
    return warped if warped.shape == image.shape else warped.reshape(image.shape)
