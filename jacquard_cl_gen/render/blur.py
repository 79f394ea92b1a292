"""Gaussian blur of the input (the paper's T9)."""

from __future__ import annotations

import numpy as np

from jacquard_cl_gen.render import resample


def gaussian_blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur with standard deviation ``sigma`` in output pixels.

    A separable sum of weights ``exp(-k²/2σ²)`` (own exact evaluation, normalised to 1)
    over ``k = -r..r``, ``r = ceil(3σ)``, rows then columns, in a fixed order
    (:func:`~jacquard_cl_gen.render.resample.gaussian_blur`).

    Parameters
    ----------
    image : numpy.ndarray
        ``(S, S, 3)`` RGB or ``(S, S)`` depth, float32.
    sigma : float
        Standard deviation in pixels (> 0); borders are mirrored without repeating the edge.

    Returns
    -------
    numpy.ndarray
        Same shape, float32.
    """
    return resample.gaussian_blur(
        np.asarray(image, dtype=np.float32), float(sigma), border="reflect"
    )


def step(frame, spec) -> None:
    """The ``blur`` operation on a :class:`~jacquard_cl_gen.render.frame.Frame`: the image with
    ``spec.sigma`` (output pixels), and the depth too when ``spec.depth``."""
    frame.image = gaussian_blur(frame.float_image(), spec.sigma)
    if spec.depth:
        frame.depth = gaussian_blur(frame.depth, spec.sigma)
