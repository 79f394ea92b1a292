"""Finding the scenes of a Jacquard release on disk.

A scene is five files ``<scene>_<object_id>_<kind>`` in the folder named after
the object. The release ships as twelve parts (``Jacquard_Dataset_0`` ...
``Jacquard_Dataset_11``), the public subset as ``Samples/``, and users merge
the parts; :func:`scan` therefore searches the whole tree instead of assuming
one depth.
"""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

from ..errors import ArgumentError, JacquardWarning, SourceError

#: Scene file kinds, in the order :meth:`Scene.files` returns them, and the
#: file-name suffix of each (after ``<scene>_<object_id>_``).
KINDS = {
    "rgb": "RGB.png",
    "perfect_depth": "perfect_depth.tiff",
    "stereo_depth": "stereo_depth.tiff",
    "mask": "mask.png",
    "grasps": "grasps.txt",
}
_KIND_OF_SUFFIX = {suffix: kind for kind, suffix in KINDS.items()}
_FILE_RE = re.compile(r"^(\d+)_(.+)_(" + "|".join(re.escape(s) for s in KINDS.values()) + r")$")

_SUFFIXES = tuple(KINDS.values())
#: characters a sample id may not hold: control characters break the line-based outputs
#: (selection.csv, messages) and cannot be told apart when printed
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")

#: At most this many scene names are spelled out in one warning.
_MAX_LISTED = 20


@dataclass(frozen=True)
class Scene:
    """One Jacquard scene: the paths of its five files.

    Attributes
    ----------
    sample_id : str
        ``"<object_id>/<scene>"``, the id used in every output.
    object_id : str
        The object folder name (a ShapeNetSem model id, 31 or 32 hex digits).
    scene : int
        The scene prefix of the file names (0 to 4 in the release).
    rgb, perfect_depth, stereo_depth, mask, grasps : pathlib.Path
        The scene's ``RGB.png``, ``perfect_depth.tiff``, ``stereo_depth.tiff``,
        ``mask.png`` and ``grasps.txt``.
    """

    sample_id: str
    object_id: str
    scene: int
    rgb: Path
    perfect_depth: Path
    stereo_depth: Path
    mask: Path
    grasps: Path

    def files(self) -> dict[str, Path]:
        """The scene's files as ``{kind: path}``, kinds in :data:`KINDS` order."""
        return {kind: getattr(self, kind) for kind in KINDS}

    @property
    def folder(self) -> Path:
        """The object folder holding the scene's files."""
        return self.grasps.parent


def scene_paths(folder: Path, object_id: str, scene: int) -> dict[str, Path]:
    """The paths the five files of a scene have in the Jacquard layout.

    Parameters
    ----------
    folder : pathlib.Path
        The object folder.
    object_id : str
        The object id (the folder name in a release).
    scene : int
        The scene prefix.

    Returns
    -------
    dict[str, pathlib.Path]
        ``{kind: path}`` in :data:`KINDS` order.
    """
    folder = Path(folder)
    # pathlib's public `/` re-parses every name; a release has ~270 k files,
    # so use the child constructor pathlib's own globbing uses when present.
    child = getattr(folder, "_make_child_relpath", folder.joinpath)
    return {kind: child(f"{scene}_{object_id}_{suffix}") for kind, suffix in KINDS.items()}


def _walk(root: str):
    """Yield ``(directory, file_names)`` for every folder under ``root``.

    One ``os.scandir`` per folder and no per-file ``stat``: ``DirEntry``
    answers ``is_dir`` from the listing itself. Symbolic links to folders are
    followed (merged folders are often built from links), each link target
    at most once; folders named ``.*`` are skipped.
    """
    seen = {os.path.realpath(root)}
    stack = [root]
    while stack:
        directory = stack.pop()
        files, subdirs = [], []
        try:
            with os.scandir(directory) as entries:
                for entry in entries:
                    try:
                        # a scene file's name is a scene file whatever is there (a folder, a link
                        # loop): reading it then says what it is, instead of "no RGB.png"
                        is_dir = entry.is_dir() and not entry.name.endswith(_SUFFIXES)
                    except OSError:  # a link loop, a link into an unreadable folder
                        is_dir = False
                    if not is_dir:
                        files.append(entry.name)
                    elif not entry.name.startswith("."):
                        if entry.is_symlink():
                            real = os.path.realpath(entry.path)
                            if real in seen:
                                continue
                            seen.add(real)
                        subdirs.append(entry.path)
        except OSError as exc:
            raise SourceError(f"{directory}: cannot list folder: {exc.strerror}") from None
        yield directory, files
        stack.extend(sorted(subdirs, reverse=True))


def _is_text(name: str) -> bool:
    """Whether a name from the file system is valid UTF-8 (undecodable bytes come as surrogates)."""
    try:
        name.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _printable(name: str) -> str:
    """``name`` with control characters escaped (``\\n``), so that a message stays one line."""
    return _CONTROL.sub(lambda found: repr(found.group())[1:-1], name)


def _describe(names: list[str]) -> str:
    shown = ", ".join(_printable(name) for name in names[:_MAX_LISTED])
    if len(names) > _MAX_LISTED:
        shown += f", ... and {len(names) - _MAX_LISTED} more"
    return shown


def scan(root, on_incomplete: str = "warn") -> list[Scene]:
    """Find every scene under a Jacquard root, at any depth.

    Parameters
    ----------
    root : str or os.PathLike
        A part (``Jacquard_Dataset_3``), the folder holding the parts, a
        merged folder, ``Samples/``, or any folder above one of these.
    on_incomplete : {"warn", "error"}
        What to do with a scene missing one of its five files: ``"warn"``
        skips it and issues one :class:`~jacquard_cl_gen.errors.JacquardWarning`
        listing the skipped scenes; ``"error"`` raises.

    Returns
    -------
    list[Scene]
        The complete scenes, sorted by ``(object_id, scene)``.

    Raises
    ------
    SourceError
        The root does not exist or holds no scene; the same sample id occurs
        in two folders (two copies of a part); a scene is incomplete and
        ``on_incomplete="error"``.
    """
    if on_incomplete not in ("warn", "error"):
        raise ArgumentError(f"on_incomplete must be 'warn' or 'error', not {on_incomplete!r}")
    root_path = Path(root)
    if not root_path.exists():
        raise SourceError(f"{root_path}: Jacquard root does not exist")
    if not root_path.is_dir():
        raise SourceError(f"{root_path}: Jacquard root is not a folder")

    # (object_id, scene) -> (folder, {kind: file name}); a second folder for
    # the same key is a duplicate copy.
    found: dict[tuple[str, int], tuple[str, set[str]]] = {}
    mismatched: list[str] = []
    undecodable: list[str] = []
    unprintable: list[str] = []
    for directory, names in _walk(str(root_path)):
        object_id = os.path.basename(directory)
        for name in names:
            if not name.endswith(_SUFFIXES):
                continue
            if _CONTROL.search(name) or _CONTROL.search(object_id):
                unprintable.append(os.path.join(directory, name))
                continue
            match = _FILE_RE.match(name)
            if match is None:
                continue
            scene_text, file_object_id, suffix = match.groups()
            if not _is_text(directory) or not _is_text(name):
                undecodable.append(os.path.join(directory, name))  # ids must be storable text
                continue
            if file_object_id != object_id:
                mismatched.append(os.path.join(directory, name))
                continue
            key = (object_id, int(scene_text))
            entry = found.get(key)
            if entry is None:
                found[key] = (directory, {_KIND_OF_SUFFIX[suffix]})
            elif entry[0] != directory:
                first, second = sorted([entry[0], directory])
                raise SourceError(
                    f"scene {object_id}/{key[1]} found twice: in {first} and in {second} "
                    "(two copies of a part? point the root at one copy)"
                )
            else:
                entry[1].add(_KIND_OF_SUFFIX[suffix])

    if undecodable:
        shown = [
            os.fsencode(name).decode("utf-8", "backslashreplace") for name in sorted(undecodable)
        ]
        warnings.warn(
            f"{root_path}: ignored {len(undecodable)} file(s) whose path is not valid UTF-8 "
            f"(a sample id must be text): {_describe(shown)}",
            JacquardWarning,
            stacklevel=2,
        )
    if unprintable:
        warnings.warn(
            f"{root_path}: ignored {len(unprintable)} file(s) whose name or folder name holds a "
            f"control character such as a newline (a sample id must be one printable line): "
            f"{_describe(sorted(unprintable))}",
            JacquardWarning,
            stacklevel=2,
        )
    if mismatched:
        warnings.warn(
            f"{root_path}: ignored {len(mismatched)} file(s) whose object id differs from "
            f"their folder name: {_describe(sorted(mismatched))}",
            JacquardWarning,
            stacklevel=2,
        )

    scenes: list[Scene] = []
    incomplete: list[str] = []
    folders: dict[str, Path] = {}
    for (object_id, number), (directory, kinds) in sorted(found.items()):
        if len(kinds) < len(KINDS):
            missing = [KINDS[k] for k in KINDS if k not in kinds]
            incomplete.append(f"{object_id}/{number} (no {', '.join(missing)})")
            continue
        folder = folders.get(directory)
        if folder is None:
            folder = folders[directory] = Path(directory)
        paths = scene_paths(folder, object_id, number)
        scenes.append(
            Scene(sample_id=f"{object_id}/{number}", object_id=object_id, scene=number, **paths)
        )

    if incomplete:
        if on_incomplete == "error":
            raise SourceError(
                f"{root_path}: {len(incomplete)} incomplete scene(s): {_describe(incomplete)}"
            )
        warnings.warn(
            f"{root_path}: skipped {len(incomplete)} incomplete scene(s): {_describe(incomplete)}",
            JacquardWarning,
            stacklevel=2,
        )
    if not scenes:
        what = "no complete Jacquard scenes" if found else "no Jacquard scenes (*_grasps.txt)"
        raise SourceError(f"{root_path}: {what} found in this folder or below")
    return scenes
