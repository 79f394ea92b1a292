"""Procedural and image backgrounds, one pure function per family.

Every function takes the family's frozen spec (see :mod:`jacquard_cl_gen.recipe.ops`),
the output side ``S`` and a seeded generator, and returns an ``(S, S, 3)``
float32 RGB image in ``[0, 1]``. Spatial parameters count features across the
whole image (rings, tiles, threads per image side), so a texture looks the same
at 64 and 224 pixels. Random offsets and phases come from the generator, which
the caller seeds from the task seed and the sample id: each scene gets its own
deterministic variant. Sines and powers come from :mod:`.exact` and resizing
from :mod:`.resample`, so every pixel is the same on every machine.
"""

from __future__ import annotations

import functools
import hashlib

import cv2
import numpy as np

from jacquard_cl_gen.errors import RecipeError
from jacquard_cl_gen.render.composite import composite_prepared
from jacquard_cl_gen.render.exact import power_unit, sin_turns, sincos_turns, standard_normal
from jacquard_cl_gen.render.noise import mix, rgb01, unit_grid, value_noise
from jacquard_cl_gen.render.pixels import channels, lookup
from jacquard_cl_gen.render.resample import area_float, cubic_taps, resize
from jacquard_cl_gen.source.images import read_background_image


def wood(spec, size: int, rng: np.random.Generator) -> np.ndarray:
    """Planks of wood: long growth rings (sawtooth light-to-dark), gently bent by noise, fine grain
    streaks, a shade per plank and dark seams between planks."""
    x, y = unit_grid(size)
    planks = max(int(spec.planks), 1)
    plank = np.minimum((y[:, 0] * planks).astype(np.int64), planks - 1)  # (S,) plank per row
    # each plank is cut from a different log: its own ring centre, phase and shade
    centre_x = rng.uniform(-0.5, 1.5, planks).astype(np.float32)[plank][:, None]
    centre_y = rng.uniform(-1.5, -0.6, planks).astype(np.float32)[plank][:, None]
    phase = rng.random(planks).astype(np.float32)[plank][:, None]
    shade = (1 + rng.uniform(-0.08, 0.08, planks)).astype(np.float32)[plank][:, None]
    across = (y * planks - plank[:, None]).astype(np.float32)  # 0..1 in a plank
    # rings are circles around a pith outside the plank, stretched along x (the grain direction)
    stretched = (x - centre_x) * np.float32(0.25 * planks)
    offset = across - centre_y
    distance = np.sqrt(stretched * stretched + offset * offset)
    bend = value_noise(rng, size, (2, 3 * planks), octaves=3)
    ring = distance * np.float32(spec.rings) + phase + np.float32(spec.turbulence) * bend
    fraction = ring - np.floor(ring)
    tone = fraction * fraction * fraction  # late wood: dark, thin
    grain = value_noise(rng, size, (3, 64 * planks), octaves=2)
    tone = np.clip(tone * np.float32(1 - spec.grain) + np.float32(spec.grain) * grain, 0, 1)
    gain = np.broadcast_to(shade, (size, size))
    if planks > 1:
        seam_px = np.abs(y * planks - np.rint(y * planks)) * np.float32(size / planks)
        gain = gain * (1 - 0.6 * np.clip(1.25 - seam_px, 0, 1))
    return np.clip(mix(rgb01(spec.light), rgb01(spec.dark), tone, gain), 0, 1)


def tiles(spec, size: int, rng: np.random.Generator) -> np.ndarray:
    """A square tile grid: anti-aliased grout lines, a random tint per tile, a little glaze mottling."""
    x, y = unit_grid(size)
    count = int(spec.count)
    u = x * count + np.float32(rng.random())
    v = y * count + np.float32(rng.random())
    fu, fv = u - np.floor(u), v - np.floor(v)
    tile_px = np.float32(size / count)
    edge = np.minimum(np.minimum(fu, 1 - fu), np.minimum(fv, 1 - fv)) * tile_px
    grout = np.clip(np.float32(spec.grout_width) * tile_px / 2 - edge + np.float32(0.5), 0, 1)
    iu, iv = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    tint_table = rng.uniform(-1, 1, (count + 2, count + 2)).astype(np.float32)
    glaze = value_noise(rng, size, 8, octaves=2) - np.float32(0.5)
    face = (1 + np.float32(spec.tint) * tint_table[iv, iu] + np.float32(spec.noise) * glaze) * (
        1 - grout
    )
    color, grout_color = rgb01(spec.color), rgb01(spec.grout)
    return np.clip(channels(lambda k: color[k] * face + grout_color[k] * grout), 0, 1)


def marble(spec, size: int, rng: np.random.Generator) -> np.ndarray:
    """Marble: a light cloudy base crossed by veins following a sine of turbulent noise
    (``sin(2π(scale · u + turbulence · fbm))``), sharp main veins over soft secondary ones."""
    x, y = unit_grid(size)
    angle_sin, angle_cos = sincos_turns(rng.uniform(0, 0.5))  # direction, half a turn
    along = x * np.float32(angle_cos) + y * np.float32(angle_sin)
    turbulence = value_noise(rng, size, 2, octaves=5, persistence=0.5)
    wave = sin_turns(
        np.float32(spec.scale) * along
        + np.float32(spec.turbulence) * turbulence
        + np.float32(rng.random())
    )
    vein = power_unit(1 - np.abs(wave), float(spec.sharpness))
    soft = value_noise(rng, size, 3, octaves=4, persistence=0.5)
    wave2 = sin_turns(np.float32(1.7 * spec.scale) * along + np.float32(spec.turbulence) * soft)
    vein2 = power_unit(1 - np.abs(wave2), float(spec.sharpness) / 3)
    vein = np.maximum(vein, np.float32(0.3) * vein2)
    cloud = np.float32(0.9) + np.float32(0.1) * value_noise(rng, size, 3, octaves=3)
    base, vein_color = rgb01(spec.base), rgb01(spec.vein)
    return np.clip(channels(lambda k: base[k] * cloud * (1 - vein) + vein_color[k] * vein), 0, 1)


def noise(spec, size: int, rng: np.random.Generator) -> np.ndarray:
    """Fractal value noise mapped through a palette of two or more colours (256-level lookup)."""
    field = value_noise(
        rng, size, int(spec.cells), octaves=int(spec.octaves), persistence=float(spec.persistence)
    )
    palette = np.stack([rgb01(c) for c in spec.colors]).astype(np.float64)  # (K, 3)
    # level i sits at i (K-1) / 255 along the palette: piecewise linear between the stops
    position = np.arange(256, dtype=np.float64) * (len(palette) - 1) / 255.0
    below = np.minimum(np.floor(position).astype(np.int64), len(palette) - 2)
    t = (position - below)[:, None]
    table = (palette[below] + (palette[below + 1] - palette[below]) * t).astype(np.float32)
    level = np.rint(field * np.float32(255)).astype(np.uint8)
    return lookup(cv2.merge([level, level, level]), table.reshape(1, 256, 3))


def fabric(spec, size: int, rng: np.random.Generator) -> np.ndarray:
    """Woven cloth: warp (vertical) and weft (horizontal) threads crossing over and under in a
    ``plain`` (1/1) or ``twill`` (2/2, diagonal ribs) weave; each thread is shaded round and has
    its own shade, plus a faint dye mottling."""
    x, y = unit_grid(size)
    threads = int(spec.threads)
    u = x * threads + np.float32(rng.random())
    v = y * threads + np.float32(rng.random())
    iu, iv = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    fu, fv = u - iu, v - iv
    period = 4 if spec.weave == "twill" else 2
    warp_on_top = ((iu + iv) % period) < period // 2
    # one shade per thread, indexed by the thread number
    warp_shade = 1 + spec.jitter * standard_normal(rng, threads + 2).astype(np.float32)
    weft_shade = 1 + spec.jitter * standard_normal(rng, threads + 2).astype(np.float32)
    # sin(π f) across each thread: half a turn
    warp_round = (
        1 - np.float32(spec.contrast) * (1 - sin_turns(fu * 0.5).astype(np.float32))
    ) * warp_shade[iu]
    weft_round = (
        1 - np.float32(spec.contrast) * (1 - sin_turns(fv * 0.5).astype(np.float32))
    ) * weft_shade[iv]
    mottle = np.float32(0.92) + np.float32(0.08) * value_noise(rng, size, 6, octaves=2)
    warp, weft = rgb01(spec.warp), rgb01(spec.weft)
    return np.clip(
        channels(
            lambda k: np.where(warp_on_top, warp[k] * warp_round, weft[k] * weft_round) * mottle
        ),
        0,
        1,
    )


def plain(spec, size: int, rng: np.random.Generator) -> np.ndarray:
    """One colour darkened toward the corners (vignetting), with faint sensor-like noise."""
    x, y = unit_grid(size)
    cx, cy = (0.5 + rng.uniform(-0.05, 0.05, 2)).astype(np.float32)
    radius2 = ((x - cx) * (x - cx) + (y - cy) * (y - cy)) * np.float32(2.0)  # 1 at the corners
    capped = np.minimum(radius2, np.float32(1.5))
    falloff = 1 - np.float32(spec.vignette) * (capped * np.sqrt(capped))  # capped ** 1.5
    grain = (rng.random((size, size), dtype=np.float32) - np.float32(0.5)) * np.float32(
        2 * spec.noise
    )
    color = rgb01(spec.color)
    gain = falloff + grain
    return np.clip(channels(lambda k: color[k] * gain), 0, 1)


@functools.lru_cache(maxsize=8)
def _load_image(path: str, sha256: str, size: int, fit: str, repeats: int):
    """Read a user image and resize it once for ``fit`` (cached; ``sha256`` keys its content).

    Returns ``(picture, tile_height, tile_width)``. ``cover``: ``(S, S, 3)``; ``tile``: the tile
    repeated to cover ``tile + S`` on each side, so a window at any offset is a plain slice.
    """
    content = read_background_image(path)  # a regular file within its size limit
    if (
        hashlib.sha256(content).hexdigest() != sha256
    ):  # ops() recorded that hash: same bytes or none
        raise RecipeError(f"{path}: background image changed since the recipe was read")
    bgr = cv2.imdecode(np.frombuffer(content, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise RecipeError(f"{path}: background image cannot be read")
    rgb = np.ascontiguousarray(bgr[:, :, ::-1])
    height, width = rgb.shape[:2]
    target = size if fit == "cover" else max(1, int(round(size / repeats)))
    scale = target / min(height, width)
    new_w, new_h = max(target, int(round(width * scale))), max(target, int(round(height * scale)))
    if scale < 1:  # exact area mean of the 8-bit levels
        resized = area_float(rgb, new_h, new_w, per=255)
    else:
        resized = np.clip(
            resize(rgb.astype(np.float32) / np.float32(255.0), new_h, new_w, cubic_taps), 0, 1
        )
    if fit == "cover":
        top, left = (new_h - size) // 2, (new_w - size) // 2
        resized = resized[top : top + size, left : left + size]
    else:
        reps_y, reps_x = -(-(new_h + size) // new_h), -(-(new_w + size) // new_w)
        resized = np.tile(resized, (reps_y, reps_x, 1))
    resized = np.ascontiguousarray(resized)
    resized.setflags(write=False)
    return resized, new_h, new_w


def image(spec, size: int, rng: np.random.Generator) -> np.ndarray:
    """A user image: ``cover`` scales it to cover the frame and crops the centre; ``tile`` repeats
    it ``repeats`` times across the image from a random offset (per sample)."""
    picture, tile_h, tile_w = _load_image(
        str(spec.path), spec.sha256, size, spec.fit, int(spec.repeats)
    )
    if spec.fit == "cover":
        return picture.copy()
    top, left = int(rng.integers(tile_h)), int(rng.integers(tile_w))
    return picture[top : top + size, left : left + size].copy()


def render_background(spec, size: int, rng: np.random.Generator) -> np.ndarray:
    """The background ``spec`` describes at ``size``: ``(S, S, 3)`` float32 RGB in ``[0, 1]``.

    Each family is registered once, in :data:`jacquard_cl_gen.recipe.ops.BACKGROUNDS`: its spec
    class names the function of this module that draws it (``draw``).
    """
    return type(spec).draw(spec, size, rng)


def step(frame, spec) -> None:
    """The ``background`` operation on a :class:`~jacquard_cl_gen.render.frame.Frame`: the scene
    composited over the background ``spec`` draws with the frame's (task, scene) generator."""
    frame.image = composite_prepared(
        frame.prepared, render_background(spec, frame.size, frame.rng())
    )
