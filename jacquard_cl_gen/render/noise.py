"""Cheap seeded noise: a few octaves of smoothly upsampled random grids.

Everything here is float32 and vectorised; one ``(S, S)`` field costs a few
small separable resizes (:mod:`.resample`, exact operations in a fixed order),
so textures can be made per sample at the output size without dominating a build.
"""

from __future__ import annotations

import numpy as np

from jacquard_cl_gen.render.pixels import channels
from jacquard_cl_gen.render.resample import cubic_taps, linear_taps, resize


def value_noise(
    rng: np.random.Generator,
    size: int,
    cells: tuple[int, int] | int,
    octaves: int = 1,
    persistence: float = 0.5,
) -> np.ndarray:
    """Fractal value noise over an ``size`` x ``size`` image.

    The octaves are summed on their small random grids (each upsampled to the next one's
    grid, Catmull-Rom cubic), and only the sum is upsampled to ``size`` — cubic to at most 8
    pixels per cell, then linear — so the cost hardly depends on ``octaves``.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the random grids (consumed in a fixed order).
    size : int
        Output side ``S`` in pixels.
    cells : int or (int, int)
        Random grid cells across the image at the first octave, ``(across x, across y)``;
        an anisotropic pair makes streaks (wood grain).
    octaves : int
        Number of octaves; each doubles the cells and multiplies the amplitude by ``persistence``.
    persistence : float
        Amplitude ratio between successive octaves.

    Returns
    -------
    numpy.ndarray
        ``(S, S)`` float32, normalised to ``[0, 1]`` (min to max).
    """
    cells_x, cells_y = (cells, cells) if np.isscalar(cells) else cells
    total = None
    amplitude = 1.0
    for octave in range(int(octaves)):
        nx = int(min(max(1, cells_x * 2**octave), size)) + 1
        ny = int(min(max(1, cells_y * 2**octave), size)) + 1
        grid = rng.random((ny, nx), dtype=np.float32) * np.float32(amplitude)
        total = grid if total is None else grid + resize(total, ny, nx, cubic_taps)
        amplitude *= persistence
    ny, nx = total.shape
    middle_y, middle_x = min(size, 8 * ny), min(size, 8 * nx)
    total = resize(total, middle_y, middle_x, cubic_taps)
    if (middle_y, middle_x) != (size, size):
        total = resize(total, size, size, linear_taps)
    low, high = float(total.min()), float(total.max())
    if high - low < 1e-12:
        return np.zeros_like(total)
    return (total - np.float32(low)) * np.float32(1.0 / (high - low))


def unit_grid(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel-centre coordinates in image units: ``x`` ``(1, S)`` and ``y`` ``(S, 1)`` in ``(0, 1)``."""
    axis = ((np.arange(size, dtype=np.float32) + 0.5) / size).astype(np.float32)
    return axis[None, :], axis[:, None]


def mix(color_a: np.ndarray, color_b: np.ndarray, t: np.ndarray, gain=None) -> np.ndarray:
    """Blend two RGB colours (``(3,)`` floats in ``[0, 1]``) by ``t`` ``(S, S)`` → ``(S, S, 3)``
    float32, optionally times a brightness plane ``gain`` ``(S, S)``."""

    def plane(k):
        out = color_a[k] + (color_b[k] - color_a[k]) * t
        return out if gain is None else out * gain

    return channels(plane)


def rgb01(color) -> np.ndarray:
    """An RGB triple in 0..255 as a float32 ``(3,)`` array in ``[0, 1]``."""
    return np.asarray(color, dtype=np.float32) / np.float32(255.0)
