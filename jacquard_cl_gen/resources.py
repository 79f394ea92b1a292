"""The recipes and manifests shipped with the package, addressed by name.

The repository's top-level ``recipes/`` and ``manifests/`` folders are the single source.
A wheel carries them as package data under ``jacquard_cl_gen/_shipped/`` (``setup.py`` maps
those folders there, nothing is copied in the repository); an editable install or a plain
checkout reads them where they are, beside the package folder.

**Name or path.** An argument is a *path* when it contains a path separator (``/``, or the
platform's own) or ends in ``.yaml``, ``.yml`` or ``.json``; anything else is a *name* of a
shipped file. The rule never looks at the file system, so a file that happens to be called
``default`` in the current folder cannot change what ``jcl-gen build default`` builds: pass
it as ``./default``.
"""

from __future__ import annotations

import difflib
import json
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .errors import ResourceError
from .fileio import atomic_write

#: kind -> (folder name, file suffix)
KINDS = {"recipe": ("recipes", ".yaml"), "manifest": ("manifests", ".json")}
#: suffixes that make an argument a path
PATH_SUFFIXES = (".yaml", ".yml", ".json")
_SHIPPED = "_shipped"


@dataclass(frozen=True)
class Shipped:
    """One shipped file.

    Attributes
    ----------
    kind : {"recipe", "manifest"}
    name : str
        What to type: the file name without its suffix (``"default"``).
    path : Path
        The file on disk.
    description : str
        One line: a recipe's first comment line, a manifest's recipe and size.
    """

    kind: str
    name: str
    path: Path
    description: str


def shipped_folder(kind: str) -> Path:
    """The folder holding the shipped files of ``kind`` (``"recipe"`` or ``"manifest"``).

    Installed from a wheel: ``jacquard_cl_gen/_shipped/<folder>`` inside the package, read
    through :mod:`importlib.resources`. From a checkout (editable install, or the package on
    ``PYTHONPATH``): the repository's own ``recipes/`` or ``manifests/`` folder.
    """
    folder, _ = KINDS[kind]
    packaged = (
        resources.files("jacquard_cl_gen").joinpath(_SHIPPED).joinpath(folder)
    )  # 3.9: one part each
    if packaged.is_dir():
        return Path(os.fspath(packaged))
    return Path(__file__).resolve().parent.parent / folder


def is_path_argument(argument: str) -> bool:
    """Whether ``argument`` is a path (separator or .yaml/.yml/.json suffix) rather than a name."""
    text = str(argument)
    separators = {"/", os.sep, os.altsep} - {None}
    return any(s in text for s in separators) or text.lower().endswith(PATH_SUFFIXES)


def shipped(kind: str) -> list[Shipped]:
    """Every shipped file of ``kind``, sorted by name."""
    folder, suffix = KINDS[kind]
    base = shipped_folder(kind)
    files = sorted(base.glob(f"*{suffix}")) if base.is_dir() else []
    describe = _recipe_line if kind == "recipe" else _manifest_line
    return [Shipped(kind, f.name[: -len(suffix)], f, describe(f)) for f in files]


def resolve(argument, kind: str) -> Path:
    """The file an argument means: a path as given, or the shipped file of that name.

    Parameters
    ----------
    argument : str or path
        ``"default"`` (a name, see the module's rule) or ``"my.yaml"`` / ``"out/manifest.json"``.
    kind : {"recipe", "manifest"}

    Returns
    -------
    Path
        The argument itself when it is a path (whether or not it exists: the reader says
        so), else the shipped file.

    Raises
    ------
    ResourceError
        A name that no shipped file has; the message lists the shipped names and says how
        to pass a file of that name instead.

    Examples
    --------
    >>> resolve("default", "recipe").name
    'default.yaml'
    >>> str(resolve("./default", "recipe"))
    './default'
    """
    if isinstance(argument, Path) or is_path_argument(str(argument)):
        return Path(argument)
    name = str(argument)
    found = {item.name: item.path for item in shipped(kind)}
    if name in found:
        return found[name]
    folder, suffix = KINDS[kind]
    close = difflib.get_close_matches(name, list(found), n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    here = (
        f"; a file named '{name}' is here: pass it as ./{name}"
        if Path(name).exists()
        else f"; a file of your own needs a path: ./{name}{suffix} or a path with '/'"
    )
    raise ResourceError(
        f"{name}: no shipped {kind} of that name{hint}; shipped: "
        f"{', '.join(found) or 'none'} (jcl-gen recipes lists them){here}"
    )


def copy_out(name: str, destination, *, force: bool = False) -> Path:
    """Copy the shipped recipe or manifest ``name`` to ``destination`` for editing.

    A recipe name is looked up first, then a manifest name. ``destination`` may be a folder
    (the file keeps its name). An existing file is kept unless ``force``; the copy is
    written under a temporary name and renamed.

    Returns
    -------
    Path
        The file written.
    """
    for kind in ("recipe", "manifest"):
        match = [item for item in shipped(kind) if item.name == name]
        if match:
            source = match[0].path
            break
    else:
        names = [item.name for kind in KINDS for item in shipped(kind)]
        close = difflib.get_close_matches(name, names, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise ResourceError(
            f"{name}: no shipped recipe or manifest of that name{hint}; shipped: {', '.join(names)}"
        )
    target = Path(destination)
    if target.is_dir():
        target = target / source.name
    if os.path.lexists(target) and not force:
        raise ResourceError(f"{target}: already exists; use --force to replace it")
    content = source.read_bytes()
    return atomic_write(target, lambda tmp: tmp.write_bytes(content), kind, ResourceError)


def _recipe_line(path: Path) -> str:
    """A recipe's first sentence: its leading comment lines up to the first ending in a period."""
    words = []
    for line in path.read_text(encoding="utf-8").splitlines()[:5]:
        if not line.startswith("#"):
            break
        words.append(line.lstrip("#").strip())
        if words[-1].endswith("."):
            break
    return " ".join(words)


def _manifest_line(path: Path) -> str:
    """What a manifest checks: its recipe, the scenes, tasks and image size."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        recipe, build = data["recipe"], data["build"]
        text = (
            f"a build of recipe {recipe['name']} {recipe['version']}: {build['n_scenes']} scenes x "
            f"{len(build['tasks'])} tasks at {build['image_size']} px"
        )
    except (OSError, ValueError, KeyError, TypeError):
        return "(not a readable manifest)"
    by_hash = {_sha256(item.path): item.name for item in shipped("recipe")}
    shipped_recipe = by_hash.get(recipe.get("sha256"))
    return text + (f" (shipped recipe '{shipped_recipe}')" if shipped_recipe else "")


def _sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()
