"""The render operations a task may name: their frozen specs and the one table of them.

A task has at most one ``background`` (a procedural ``family`` or a user
``image``), one ``light`` and one ``blur``. Texture parameters count features
across the whole image side (so a recipe looks the same at any ``image_size``);
shadow offsets and blur sigmas are in output pixels. Colours are ``[r, g, b]``
in 0..255 or ``"#rrggbb"``. The functions that use these specs live in
:mod:`jacquard_cl_gen.render`.

:data:`OPERATIONS` is the table of task operations: the recipe schema (the keys a task may
hold, how each is read), the renderer's chain (:func:`jacquard_cl_gen.render.render_task`), the
units in the Croissant description and both descriptions in words (:func:`describe_ops`,
:func:`summarize_ops`) are derived from it. Adding an operation is its spec and its row here,
and its step function in :mod:`jacquard_cl_gen.render` (``docs/architecture.md``, "Adding a
render operation").
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import cv2

from jacquard_cl_gen.errors import RecipeError
from jacquard_cl_gen.recipe.fields import Context, param, read_params, suggestion, user_fields
from jacquard_cl_gen.render import backgrounds
from jacquard_cl_gen.source.images import read_background_image
from jacquard_cl_gen.render.blur import step as blur_step
from jacquard_cl_gen.render.light import step as light_step


def background(draw: Callable):
    """Class decorator of a background family's spec: the family is named by the function of
    :mod:`jacquard_cl_gen.render.backgrounds` that draws it (``family``, ``draw``), so each family
    is registered once, here, and :data:`BACKGROUNDS` lists the specs."""

    def register(cls):
        cls.family, cls.draw = draw.__name__, draw
        return cls

    return register


@background(backgrounds.wood)
@dataclass(frozen=True)
class WoodBackground:
    """Wooden planks: growth rings bent by noise, fine grain, dark seams between planks."""

    light: tuple = param((201, 152, 100), "color")
    dark: tuple = param((122, 76, 40), "color")
    rings: float = param(8.0, "float", 0.5, 100)  # rings across one plank's width, roughly
    turbulence: float = param(0.6, "float", 0, 10)  # how much noise bends the rings
    grain: float = param(0.25, "float", 0, 1)  # weight of the fine grain streaks
    planks: int = param(3, "int", 1, 32)  # planks across the image (1 = one board)


@background(backgrounds.tiles)
@dataclass(frozen=True)
class TilesBackground:
    """Square tiles in a grid with grout lines and a random tint per tile."""

    count: int = param(5, "int", 1, 64)  # tiles across the image
    color: tuple = param((176, 98, 70), "color")
    grout: tuple = param((222, 218, 208), "color")
    grout_width: float = param(0.08, "float", 0, 0.5)  # grout line width as a fraction of a tile
    tint: float = param(0.12, "float", 0, 1)  # ± brightness variation between tiles
    noise: float = param(0.06, "float", 0, 1)  # glaze mottling inside a tile


@background(backgrounds.marble)
@dataclass(frozen=True)
class MarbleBackground:
    """Marble: a light cloudy base crossed by thin dark veins of turbulent noise."""

    base: tuple = param((232, 229, 222), "color")
    vein: tuple = param((92, 94, 106), "color")
    scale: float = param(1.2, "float", 0.1, 50)  # vein bands across the image
    turbulence: float = param(1.0, "float", 0, 20)  # how far noise pushes the veins
    sharpness: float = param(12.0, "float", 1, 100)  # higher = thinner veins


@background(backgrounds.noise)
@dataclass(frozen=True)
class NoiseBackground:
    """Fractal value noise mapped through a colour palette (blotchy, camouflage-like)."""

    colors: tuple = param(((38, 62, 44), (112, 146, 74), (204, 190, 128)), "colors")
    cells: int = param(3, "int", 1, 256)  # noise cells across the image, first octave
    octaves: int = param(5, "int", 1, 8)
    persistence: float = param(0.55, "float", 0, 1, lo_open=True)


@background(backgrounds.fabric)
@dataclass(frozen=True)
class FabricBackground:
    """A plain-weave fabric: warp and weft threads alternating over and under."""

    warp: tuple = param((52, 72, 128), "color")
    weft: tuple = param((176, 178, 170), "color")
    threads: int = param(40, "int", 2, 512)  # threads across the image
    weave: str = param("twill", "choice", choices=("twill", "plain"))
    contrast: float = param(0.45, "float", 0, 1)  # shading across a thread (roundness)
    jitter: float = param(0.08, "float", 0, 1)  # brightness spread between threads


@background(backgrounds.plain)
@dataclass(frozen=True)
class PlainBackground:
    """One colour with vignetting (darker corners) and faint noise."""

    color: tuple = param((46, 44, 54), "color")
    vignette: float = param(0.45, "float", 0, 1)  # fraction of light lost at the corners
    noise: float = param(0.01, "float", 0, 0.5)  # per-pixel noise, relative


@background(backgrounds.image)
@dataclass(frozen=True)
class ImageBackground:
    """A user's image file (read with OpenCV): ``cover`` crops it to fill, ``tile`` repeats it."""

    image: str = param(kind="path")  # as written in the recipe
    fit: str = param("cover", "choice", choices=("cover", "tile"))
    repeats: int = param(2, "int", 1, 64)  # tile: copies across the image
    path: Path = param(None, user=False)  # resolved against the recipe folder
    sha256: str = param("", user=False, record=True)  # of the file, so ops() pins its content


BACKGROUNDS = {
    cls.family: cls
    for cls in (
        WoodBackground,
        TilesBackground,
        MarbleBackground,
        NoiseBackground,
        FabricBackground,
        PlainBackground,
        ImageBackground,
    )
}


@dataclass(frozen=True)
class GradientSpec:
    """Directional light: brighter on the side the light comes from."""

    direction_deg: float = param(
        45.0, "float", -360, 360, unit="deg"
    )  # from the right = 0, top = 90
    strength: float = param(0.4, "float", 0, 1)  # ± relative change at the far edges


@dataclass(frozen=True)
class ShadowSpec:
    """The object's soft cast shadow on the background."""

    offset: tuple = param((6.0, 6.0), "pair", -1024, 1024, unit="px")  # (dx, dy), y down
    blur: float = param(4.0, "float", 0, 256, unit="px")  # Gaussian sigma in output pixels
    opacity: float = param(0.5, "float", 0, 1)  # darkening right under the object


@dataclass(frozen=True)
class LightSpec:
    """Illumination: out = (gain · temperature · shadow · gradient · in + brightness) ** gamma."""

    gain: float = param(1.0, "float", 0, 10, lo_open=True)
    brightness: float = param(0.0, "float", -1, 1)
    gamma: float = param(1.0, "float", 0, 10, lo_open=True)  # > 1 darkens the mid-tones
    temperature: float = param(
        6500.0, "float", 1000, 40000, unit="K"
    )  # 6500 neutral, lower = warmer
    gradient: GradientSpec = param(None, "spec", spec=GradientSpec)
    shadow: ShadowSpec = param(None, "spec", spec=ShadowSpec)


@dataclass(frozen=True)
class BlurSpec:
    """Gaussian blur of the input; depth only when asked (depth is geometry)."""

    sigma: float = param(kind="float", lo=0, hi=100, lo_open=True, unit="px")  # output pixels
    depth: bool = param(False, "bool")


def read_background(ctx: Context, value, path: tuple, base_dir: Path):
    """A ``background:`` mapping → one of the ``*Background`` specs."""
    ctx.mapping(value, path, ["family", "image", "fit", "repeats"] + _all_background_keys())
    family = value.get("family", "image" if "image" in value else None)
    if family is None:
        raise ctx.error(path, "needs 'family' (one of " + ", ".join(BACKGROUNDS) + ") or 'image'")
    if family not in BACKGROUNDS:
        raise ctx.error(
            path + ("family",), f"unknown family {family!r}{suggestion(family, BACKGROUNDS)}"
        )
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
    except RecipeError as exc:  # the reason, at the recipe key that named the file
        raise ctx.error(path + ("image",), str(exc)) from None
    if not cv2.haveImageReader(str(resolved)):
        raise ctx.error(path + ("image",), f"not an image OpenCV can read: {resolved}")
    digest = hashlib.sha256(content).hexdigest()
    rest = {k: v for k, v in value.items() if k not in ("image", "family")}
    return read_params(
        ctx,
        ImageBackground,
        rest,
        path,
        extra_keys=("family", "image"),
        given=dict(image=image, path=resolved, sha256=digest),
    )


def _all_background_keys() -> list:
    return sorted({f.name for cls in BACKGROUNDS.values() for f in user_fields(cls)})


# -- the table of task operations ----------------------------------------------------------------
@dataclass(frozen=True)
class Operation:
    """One row of :data:`OPERATIONS`: a task operation, from its recipe key to its render step.

    Attributes
    ----------
    key : str
        The key under a task in a recipe, in ``TaskSpec.ops()`` and in a build's ``ops``
        attribute; also the attribute of :class:`~jacquard_cl_gen.recipe.TaskSpec` that holds it.
    spec : type or None
        The frozen spec dataclass its parameters fill (read with :func:`read_params`); ``None``
        when :attr:`read` builds one of several (the background families).
    step : callable
        ``step(frame, spec) -> None``, the render function of :mod:`jacquard_cl_gen.render`
        that applies it to a :class:`~jacquard_cl_gen.render.frame.Frame`.
    read : callable or None
        ``read(ctx, value, path, base_dir) -> spec`` for a reader other than ``read_params``.
    changes_depth : callable or None
        ``changes_depth(spec) -> bool`` when the operation may alter depth (else it never does).
    families : dict or None
        ``{name: spec class}`` when the operation has several specs (``background``).
    summary_key : str or None
        The spec field that names its variant in :func:`summarize_ops` (``"family"``).
    """

    key: str
    spec: Optional[type]
    step: Callable
    read: Optional[Callable] = None
    changes_depth: Optional[Callable] = None
    families: Optional[dict] = None
    summary_key: Optional[str] = None

    def read_spec(self, ctx: Context, value, path: tuple, base_dir: Path):
        """The spec of this operation from its recipe value (one-line RecipeError if wrong)."""
        if self.read is not None:
            return self.read(ctx, value, path, base_dir)
        return read_params(ctx, self.spec, value, path)

    def spec_classes(self) -> tuple:
        """Every spec dataclass whose fields this operation may hold, nested specs included."""
        found, todo = [], list(self.families.values()) if self.families else [self.spec]
        while todo:
            cls = todo.pop(0)
            if cls not in found:
                found.append(cls)
                todo.extend(f.metadata["spec"] for f in user_fields(cls) if f.metadata.get("spec"))
        return tuple(found)


#: The task operations, in the order a task applies them: composite over a new background,
#: relight, blur. The recipe, the renderer, the Croissant description and ``jcl-gen info``
#: take what they know of the operations from here.
OPERATIONS = (
    Operation(
        "background",
        None,
        backgrounds.step,
        read=read_background,
        families=BACKGROUNDS,
        summary_key="family",
    ),
    Operation("light", LightSpec, light_step),
    Operation("blur", BlurSpec, blur_step, changes_depth=lambda spec: bool(spec.depth)),
)
OPERATION = {row.key: row for row in OPERATIONS}


def units() -> dict:
    """``{parameter name: unit}`` over every operation's spec fields that declare one
    (``param(..., unit=...)``), for the wording of :func:`describe_ops`."""
    found = {}
    for row in OPERATIONS:
        for cls in row.spec_classes():
            for f in user_fields(cls):
                if f.metadata.get("unit"):
                    found.setdefault(f.name, f.metadata["unit"])
    return found


def _value(key, value, unit_of) -> str:
    if isinstance(value, dict):
        return (
            "(" + ", ".join(f"{k} {_value(k, v, unit_of)}" for k, v in sorted(value.items())) + ")"
        )
    if isinstance(value, (list, tuple)):
        if len(value) == 3 and all(isinstance(v, int) for v in value) and key not in unit_of:
            return "RGB (" + ", ".join(str(v) for v in value) + ")"
        return "[" + ", ".join(_value(key, v, unit_of) for v in value) + "]"
    unit = unit_of.get(key)
    return f"{value} {unit}" if unit and value is not None else str(value)


def describe_ops(ops: dict) -> str:
    """A task's resolved operations (``TaskSpec.ops()``, as a build stores them) in words.

    Operations in key order, parameters in name order with their units; used by the Croissant
    description of the tasks.

    Examples
    --------
    >>> describe_ops({"seed": 9, "blur": {"sigma": 2.0, "depth": False}})
    'blur: depth False, sigma 2.0 px'
    >>> describe_ops({"seed": 5})
    'none (the source rendering, resized)'
    """
    unit_of = units()
    steps = []
    for name, params in sorted(ops.items()):
        if name == "seed":
            continue
        if isinstance(params, dict):
            family = params.get("family")
            rest = ", ".join(
                f"{k} {_value(k, v, unit_of)}"
                for k, v in sorted(params.items())
                if k != "family" and v is not None
            )
            steps.append(f"{name}{' ' + family if family else ''}: {rest}" if rest else name)
        else:
            steps.append(f"{name}: {_value(name, params, unit_of)}")
    return "; ".join(steps) if steps else "none (the source rendering, resized)"


def summarize_ops(ops) -> str:
    """A task's resolved operations in a few words, as ``jcl-gen info`` lists them.

    Examples
    --------
    >>> summarize_ops({"seed": 3, "background": {"family": "wood"}, "light": {"gain": 0.5}})
    'seed=3, background=wood, light'
    >>> summarize_ops({})
    'original rendering'
    """
    if not ops:
        return "original rendering"
    variant_keys = [row.summary_key for row in OPERATIONS if row.summary_key]
    parts = []
    for key, value in ops.items():
        if isinstance(value, dict):
            kind = next((value[k] for k in ("kind", "type", *variant_keys) if value.get(k)), "")
            parts.append(f"{key}={kind}" if kind else key)
        elif value is not None:
            parts.append(f"{key}={value}")
    return ", ".join(parts) or "original rendering"
