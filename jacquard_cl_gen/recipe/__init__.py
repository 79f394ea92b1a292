"""Recipes: YAML → validated frozen dataclasses (see ``docs/recipes.md``).

Every error is a :class:`~jacquard_cl_gen.errors.RecipeError` of one line:
``"<file>:<line>: <key path>: <what> (did you mean 'xyz'?)"``.
"""

from __future__ import annotations

from pathlib import Path

from jacquard_cl_gen.errors import RecipeError
from jacquard_cl_gen.recipe.ops import (
    BACKGROUNDS,
    OPERATIONS,
    BlurSpec,
    FabricBackground,
    GradientSpec,
    ImageBackground,
    LightSpec,
    MarbleBackground,
    NoiseBackground,
    Operation,
    PlainBackground,
    ShadowSpec,
    TilesBackground,
    WoodBackground,
)
from jacquard_cl_gen.recipe.schema import (
    Recipe,
    SelectSpec,
    SourceSpec,
    SplitSpec,
    TaskSpec,
    build_recipe,
    default_task_seed,
)
from jacquard_cl_gen.recipe.yamltree import parse_yaml
from jacquard_cl_gen.source.categories import CategorySpec

__all__ = [
    "Recipe",
    "SourceSpec",
    "SelectSpec",
    "SplitSpec",
    "TaskSpec",
    "CategorySpec",
    "LightSpec",
    "GradientSpec",
    "ShadowSpec",
    "BlurSpec",
    "BACKGROUNDS",
    "WoodBackground",
    "TilesBackground",
    "MarbleBackground",
    "NoiseBackground",
    "FabricBackground",
    "PlainBackground",
    "ImageBackground",
    "OPERATIONS",
    "Operation",
    "load_recipe",
    "parse_recipe",
    "default_task_seed",
]


def parse_recipe(text: str, path: str | Path | None = None) -> Recipe:
    """Validate recipe ``text``; relative paths inside resolve against ``path``'s folder (else cwd).

    Raises
    ------
    RecipeError
        The first problem found, in one line naming the file, line and key path.
    """
    path = Path(path) if path is not None else None
    filename = str(path) if path is not None else "<recipe>"
    return build_recipe(parse_yaml(text, filename), text, path, filename)


def load_recipe(path: str | Path) -> Recipe:
    """Read and validate the recipe file at ``path``."""
    from jacquard_cl_gen.fileio import read_regular_text

    path = Path(path)
    # a regular file within SIZE_LIMITS["recipe"]: not a FIFO, a device or a folder
    text = read_regular_text(path, "recipe", RecipeError)
    return parse_recipe(text, path)
