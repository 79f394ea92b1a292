"""Illumination changes applied to a composited RGB image.

The order is fixed and documented in ``docs/recipes.md``: the object's soft
cast shadow darkens the background, then colour temperature, gain, the
directional gradient and the additive brightness, then the gamma curve.
"""

from __future__ import annotations

import functools

import numpy as np

from jacquard_cl_gen.errors import ArgumentError
from jacquard_cl_gen.render import exact, resample
from jacquard_cl_gen.render.pixels import (
    curve,
    level_image,
    lookup,
    times_color,
    times_plane,
    to_uint8,
    unit,
)

NEUTRAL_KELVIN = 6500.0


def _cached(function):
    """Memoise a pure function of numbers that returns an array; the array is made read-only,
    since every caller gets the same one. The light of a task is the same for all its scenes,
    and evaluating it through :mod:`.exact` costs about 0.2 ms a time."""

    @functools.lru_cache(maxsize=32)
    def cached(*args):
        array = function(*args)
        array.setflags(write=False)
        return array

    return functools.wraps(function)(cached)


def kelvin_to_rgb(kelvin: float) -> np.ndarray:
    """Approximate sRGB colour of a black body at ``kelvin`` (1000–40000 K), each channel in ``[0, 1]``.

    A piecewise logarithmic / power fit of the Planckian locus; good enough for
    a warm (low K) or cool (high K) cast, not for colorimetry. Logarithms and powers come
    from :mod:`.exact`, so the cast is the same on every machine.
    """
    t = float(np.clip(kelvin, 1000.0, 40000.0)) / 100.0
    if t <= 66:
        red = 255.0
        green = 99.4708025861 * float(exact.log(t)) - 161.1195681661
        blue = 0.0 if t <= 19 else 138.5177312231 * float(exact.log(t - 10)) - 305.0447927307
    else:
        red = 329.698727446 * float(exact.power(t - 60, -0.1332047592))
        green = 288.1221695283 * float(exact.power(t - 60, -0.0755148492))
        blue = 255.0
    return np.clip(np.array([red, green, blue], dtype=np.float32), 0, 255) / np.float32(255.0)


@_cached
def temperature_gain(kelvin: float) -> np.ndarray:
    """Per-channel multipliers ``(3,)`` float32 turning neutral (6500 K) light into ``kelvin`` light."""
    gain = kelvin_to_rgb(kelvin) / kelvin_to_rgb(NEUTRAL_KELVIN)
    return (
        (gain / gain.max()).astype(np.float32)
        if kelvin < NEUTRAL_KELVIN
        else gain.astype(np.float32)
    )


@_cached
def gradient_field(size: int, direction_deg: float, strength: float) -> np.ndarray:
    """Multiplicative light falloff ``(S, S)`` float32: ``1 + strength`` on the lit side, ``1 - strength``
    opposite. ``direction_deg`` is where the light comes from, counter-clockwise from the image's
    +x axis as displayed (0 = from the right, 90 = from the top)."""
    axis = (np.arange(size, dtype=np.float32) + 0.5) / size * 2 - 1  # -1..1
    sin, cos = exact.sincos_degrees(direction_deg)
    dx, dy = float(cos), -float(sin)
    projection = (axis[None, :] * dx + axis[:, None] * dy) / (abs(dx) + abs(dy))
    return (1 + strength * projection).astype(np.float32)


def shadow_field(
    alpha: np.ndarray, offset: tuple[float, float], blur: float, opacity: float
) -> np.ndarray:
    """Multiplicative shadow ``(S, S)`` float32 in ``[1 - opacity, 1]``.

    The object's alpha shifted by ``offset`` = ``(dx, dy)`` output pixels (y down, bilinear),
    blurred by a Gaussian of ``blur`` pixels (zeros outside the image) and weighted by
    ``1 - alpha`` so that only the background darkens.
    """
    cast = resample.shift(alpha, offset[0], offset[1])
    if blur > 0:
        cast = resample.gaussian_blur(cast, blur, border="zero")
    return (1 - opacity * np.clip(cast, 0, 1) * (1 - alpha)).astype(np.float32)


def apply_light(image: np.ndarray, alpha: np.ndarray, spec) -> np.ndarray:
    """Relight a composited image.

    Parameters
    ----------
    image : numpy.ndarray
        ``(S, S, 3)`` float32 RGB in ``[0, 1]``.
    alpha : numpy.ndarray
        ``(S, S)`` float32 object coverage in ``[0, 1]`` (for the cast shadow).
    spec : LightSpec
        ``gain`` (multiplier), ``brightness`` (added, in ``[-1, 1]``), ``gamma`` (output = input **
        gamma, so > 1 darkens the mid-tones), ``temperature`` (Kelvin, 6500 neutral), optional
        ``gradient`` and ``shadow``.

    Returns
    -------
    numpy.ndarray
        ``(S, S, 3)`` float32 RGB in ``[0, 1]``.
    """
    return _after_colour(times_color(image, colour_gains(spec)), alpha, spec)


def relight_levels(rgb: np.ndarray, alpha: np.ndarray, spec) -> np.ndarray:
    """:func:`apply_light` of ``unit(rgb)`` for 8-bit ``rgb``: the same float32 result, with the
    per-channel colour step read from a table of the 256 levels (it depends on nothing else)."""
    return _after_colour(lookup(rgb, colour_table(spec)), alpha, spec)


def pointwise(spec) -> bool:
    """Whether the light changes each pixel by its own values alone (no shadow, no gradient)."""
    return spec.shadow is None and spec.gradient is None


@functools.lru_cache(maxsize=32)
def level_table(spec) -> np.ndarray:
    """``(1, 256, 3)`` uint8: ``to_uint8(apply_light(unit(level), spec))`` of every level and
    channel, for a :func:`pointwise` light. Every step is an elementwise IEEE operation or a
    lookup, whose result does not depend on the array it is part of, so ``lookup(rgb, table)``
    is exactly the relit and rounded image."""
    if not pointwise(spec):
        raise ArgumentError("a light with a shadow or a gradient depends on the pixel's position")
    table = to_uint8(apply_light(unit(level_image()), None, spec))
    table.setflags(write=False)
    return table


@functools.lru_cache(maxsize=32)
def colour_table(spec) -> np.ndarray:
    """``(1, 256, 3)`` float32: the colour step of :func:`apply_light` on ``unit(level)``."""
    table = times_color(unit(level_image()), colour_gains(spec))
    table.setflags(write=False)
    return table


def colour_gains(spec) -> np.ndarray:
    """``(3,)`` float32: gain times the colour temperature's per-channel multipliers."""
    return np.float32(spec.gain) * temperature_gain(spec.temperature)


def _after_colour(out: np.ndarray, alpha: np.ndarray, spec) -> np.ndarray:
    """The steps of :func:`apply_light` after the colour: shadow and gradient, brightness, gamma."""
    size = out.shape[0]
    spatial = None
    if spec.shadow is not None:
        spatial = shadow_field(alpha, spec.shadow.offset, spec.shadow.blur, spec.shadow.opacity)
    if spec.gradient is not None:
        ramp = gradient_field(size, spec.gradient.direction_deg, spec.gradient.strength)
        spatial = ramp if spatial is None else spatial * ramp
    if spatial is not None:
        out = times_plane(out, spatial)
    if spec.brightness:
        out = out + np.float32(spec.brightness)
    if spec.gamma != 1.0:
        # the curve on 8-bit levels: the output is 8-bit anyway, and a lookup is ~10x a power
        return curve(out, gamma_table(spec.gamma))
    return np.clip(out, 0, 1)


@_cached
def gamma_table(gamma: float) -> np.ndarray:
    """``(256,)`` float32: level ``i`` → ``(i / 255) ** gamma``."""
    return exact.power(np.arange(256, dtype=np.float64) / 255.0, float(gamma)).astype(np.float32)


def step(frame, spec) -> None:
    """The ``light`` operation on a :class:`~jacquard_cl_gen.render.frame.Frame`.

    Over a new background (float image) :func:`apply_light`; on the scene's own levels
    :func:`relight_levels`, or, as the task's last step with a pointwise light, one lookup of
    :func:`level_table` that gives the final uint8 levels directly.
    """
    if frame.image is not None:
        frame.image = apply_light(frame.image, frame.prepared.alpha, spec)
    elif frame.last and pointwise(spec):
        # each output level a function of the pixel's level and channel alone: one lookup
        frame.levels = lookup(frame.levels, level_table(spec))
    else:
        frame.image = relight_levels(frame.levels, frame.prepared.alpha, spec)
