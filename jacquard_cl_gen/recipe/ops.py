"""The render operations a task may name, as frozen specs with every default in one place.

A task has at most one ``background`` (a procedural ``family`` or a user
``image``), one ``light`` and one ``blur``. Texture parameters count features
across the whole image side (so a recipe looks the same at any ``image_size``);
shadow offsets and blur sigmas are in output pixels. Colours are ``[r, g, b]``
in 0..255 or ``"#rrggbb"``. The functions that use these specs live in
:mod:`jacquard_cl_gen.render`.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import cv2

from jacquard_cl_gen.errors import RecipeError
from jacquard_cl_gen.recipe.fields import Context, param, read_params, suggestion, user_fields


@dataclass(frozen=True)
class WoodBackground:
    """Wooden planks: growth rings bent by noise, fine grain, dark seams between planks."""
    family: ClassVar[str] = "wood"
    light: tuple = param((201, 152, 100), "color")
    dark: tuple = param((122, 76, 40), "color")
    rings: float = param(8.0, "float", 0.5, 100)            # rings across one plank's width, roughly
    turbulence: float = param(0.6, "float", 0, 10)          # how much noise bends the rings
    grain: float = param(0.25, "float", 0, 1)               # weight of the fine grain streaks
    planks: int = param(3, "int", 1, 32)                    # planks across the image (1 = one board)


@dataclass(frozen=True)
class TilesBackground:
    """Square tiles in a grid with grout lines and a random tint per tile."""
    family: ClassVar[str] = "tiles"
    count: int = param(5, "int", 1, 64)                     # tiles across the image
    color: tuple = param((176, 98, 70), "color")
    grout: tuple = param((222, 218, 208), "color")
    grout_width: float = param(0.08, "float", 0, 0.5)       # grout line width as a fraction of a tile
    tint: float = param(0.12, "float", 0, 1)                # ± brightness variation between tiles
    noise: float = param(0.06, "float", 0, 1)               # glaze mottling inside a tile


@dataclass(frozen=True)
class MarbleBackground:
    """Marble: a light cloudy base crossed by thin dark veins of turbulent noise."""
    family: ClassVar[str] = "marble"
    base: tuple = param((232, 229, 222), "color")
    vein: tuple = param((92, 94, 106), "color")
    scale: float = param(1.2, "float", 0.1, 50)             # vein bands across the image
    turbulence: float = param(1.0, "float", 0, 20)          # how far noise pushes the veins
    sharpness: float = param(12.0, "float", 1, 100)         # higher = thinner veins


@dataclass(frozen=True)
class NoiseBackground:
    """Fractal value noise mapped through a colour palette (blotchy, camouflage-like)."""
    family: ClassVar[str] = "noise"
    colors: tuple = param(((38, 62, 44), (112, 146, 74), (204, 190, 128)), "colors")
    cells: int = param(3, "int", 1, 256)                    # noise cells across the image, first octave
    octaves: int = param(5, "int", 1, 8)
    persistence: float = param(0.55, "float", 0, 1, lo_open=True)


@dataclass(frozen=True)
class FabricBackground:
    """A plain-weave fabric: warp and weft threads alternating over and under."""
    family: ClassVar[str] = "fabric"
    warp: tuple = param((52, 72, 128), "color")
    weft: tuple = param((176, 178, 170), "color")
    threads: int = param(40, "int", 2, 512)                 # threads across the image
    weave: str = param("twill", "choice", choices=("twill", "plain"))
    contrast: float = param(0.45, "float", 0, 1)            # shading across a thread (roundness)
    jitter: float = param(0.08, "float", 0, 1)              # brightness spread between threads


@dataclass(frozen=True)
class PlainBackground:
    """One colour with vignetting (darker corners) and faint noise."""
    family: ClassVar[str] = "plain"
    color: tuple = param((46, 44, 54), "color")
    vignette: float = param(0.45, "float", 0, 1)            # fraction of light lost at the corners
    noise: float = param(0.01, "float", 0, 0.5)             # per-pixel noise, relative


@dataclass(frozen=True)
class ImageBackground:
    """A user's image file (read with OpenCV): ``cover`` crops it to fill, ``tile`` repeats it."""
    family: ClassVar[str] = "image"
    image: str = param(kind="path")                         # as written in the recipe
    fit: str = param("cover", "choice", choices=("cover", "tile"))
    repeats: int = param(2, "int", 1, 64)                   # tile: copies across the image
    path: Path = param(None, user=False)                    # resolved against the recipe folder
    sha256: str = param("", user=False, record=True)        # of the file, so ops() pins its content


BACKGROUNDS = {cls.family: cls for cls in (WoodBackground, TilesBackground, MarbleBackground,
                                           NoiseBackground, FabricBackground, PlainBackground,
                                           ImageBackground)}


@dataclass(frozen=True)
class GradientSpec:
    """Directional light: brighter on the side the light comes from."""
    direction_deg: float = param(45.0, "float", -360, 360)  # from the right = 0, from the top = 90
    strength: float = param(0.4, "float", 0, 1)             # ± relative change at the far edges


@dataclass(frozen=True)
class ShadowSpec:
    """The object's soft cast shadow on the background."""
    offset: tuple = param((6.0, 6.0), "pair", -1024, 1024)  # (dx, dy) output pixels, y down
    blur: float = param(4.0, "float", 0, 256)               # Gaussian sigma in output pixels
    opacity: float = param(0.5, "float", 0, 1)              # darkening right under the object


@dataclass(frozen=True)
class LightSpec:
    """Illumination: out = (gain · temperature · shadow · gradient · in + brightness) ** gamma."""
    gain: float = param(1.0, "float", 0, 10, lo_open=True)
    brightness: float = param(0.0, "float", -1, 1)
    gamma: float = param(1.0, "float", 0, 10, lo_open=True)  # > 1 darkens the mid-tones
    temperature: float = param(6500.0, "float", 1000, 40000)  # Kelvin; 6500 neutral, lower = warmer
    gradient: GradientSpec = param(None, "spec", spec=GradientSpec)
    shadow: ShadowSpec = param(None, "spec", spec=ShadowSpec)


@dataclass(frozen=True)
class BlurSpec:
    """Gaussian blur of the input; depth only when asked (depth is geometry)."""
    sigma: float = param(kind="float", lo=0, hi=100, lo_open=True)   # output pixels
    depth: bool = param(False, "bool")


def read_background(ctx: Context, value, path: tuple, base_dir: Path):
    """A ``background:`` mapping → one of the ``*Background`` specs."""
    ctx.mapping(value, path, ["family", "image", "fit", "repeats"] + _all_background_keys())
    family = value.get("family", "image" if "image" in value else None)
    if family is None:
        raise ctx.error(path, "needs 'family' (one of " + ", ".join(BACKGROUNDS) + ") or 'image'")
    if family not in BACKGROUNDS:
        raise ctx.error(path + ("family",), f"unknown family {family!r}{suggestion(family, BACKGROUNDS)}")
    cls = BACKGROUNDS[family]
    if cls is not ImageBackground:
        return read_params(ctx, cls, value, path, extra_keys=("family",))
    image = ctx.string(value.get("image"), path + ("image",)) if "image" in value else None
    if image is None:
        raise ctx.error(path, "missing required key 'image'")
    resolved = Path(image).expanduser()
    resolved = resolved if resolved.is_absolute() else (base_dir / resolved).absolute()
    try:
        content = read_background_image(resolved)
    except RecipeError as exc:   # the reason, at the recipe key that named the file
        raise ctx.error(path + ("image",), str(exc)) from None
    if not cv2.haveImageReader(str(resolved)):
        raise ctx.error(path + ("image",), f"not an image OpenCV can read: {resolved}")
    digest = hashlib.sha256(content).hexdigest()
    rest = {k: v for k, v in value.items() if k not in ("image", "family")}
    return read_params(ctx, ImageBackground, rest, path, extra_keys=("family", "image"),
                       given=dict(image=image, path=resolved, sha256=digest))


from ..source.images import read_background_image  # noqa: E402  (here for render.backgrounds)


def _all_background_keys() -> list:
    return sorted({f.name for cls in BACKGROUNDS.values() for f in user_fields(cls)})


def read_light(ctx: Context, value, path: tuple) -> LightSpec:
    return read_params(ctx, LightSpec, value, path)


def read_blur(ctx: Context, value, path: tuple) -> BlurSpec:
    return read_params(ctx, BlurSpec, value, path)
