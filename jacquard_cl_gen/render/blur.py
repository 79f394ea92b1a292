"""Gaussian blur of the input (the paper's T9)."""
from __future__ import annotations

import cv2
import numpy as np


def gaussian_blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur with standard deviation ``sigma`` in output pixels.

    Parameters
    ----------
    image : numpy.ndarray
        ``(S, S, 3)`` RGB or ``(S, S)`` depth, float32.
    sigma : float
        Standard deviation in pixels (> 0); the kernel spans ±3σ; borders are mirrored.

    Returns
    -------
    numpy.ndarray
        Same shape, float32.
    """
    return cv2.GaussianBlur(np.asarray(image, dtype=np.float32), (0, 0), sigmaX=float(sigma),
                            sigmaY=float(sigma), borderType=cv2.BORDER_REFLECT_101)
