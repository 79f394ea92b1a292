"""``verify``'s checks of files: the build's outputs and, with ``--sources``, the source files.

Only files of the build folder (``outputs``: plain names) and under the Jacquard root
(``sources``: relative paths without ``..``) are opened, :func:`~.manifest_file.load_manifest` refuses
any other name; a file is hashed only when it is a regular file of the size the manifest records,
and never beyond that size, so a hand-edited manifest cannot make ``verify`` read ``/etc/passwd``
or a 200 GB sparse file.
"""

from __future__ import annotations

import os
from pathlib import Path

from .. import buildfile
from ..errors import VerifyError
from ..fileio import not_regular
from .inputs import METADATA_ENV
from .manifest import bounded_record, file_record


def _problem(path, expected, links: bool = True):
    """``None`` when ``path`` holds what ``expected`` records; else ``(kind, words)``.

    ``links=False``: a symbolic link is refused, not followed (an output of the build folder
    is a file of its own; a link there may point at any file of the machine, whose size and
    hash ``verify`` would otherwise read and print)."""
    if not links and os.path.islink(path):
        return "kind", "a symbolic link"
    problem = not_regular(path)
    if problem == "missing":
        return "missing", "missing"
    if problem:
        return "kind", problem
    size = path.stat().st_size
    if size != expected["bytes"]:  # never read: the sizes already differ
        return "content", f"{size} bytes, manifest {expected['bytes']}"
    if bounded_record(path, expected["bytes"]) != expected:
        return "content", "same size"
    return None


def verify_outputs(h5_path, data, content_ok, report) -> None:
    """The ``.h5`` (a difference alone, with equal content, is a note) and the files made from the
    manifest (``selection.csv``, ``croissant.json``)."""
    from . import croissant

    derived = {croissant.SELECTION_NAME, croissant.CROISSANT_NAME}
    for name, expected in sorted(data["outputs"].items()):
        path = h5_path.parent / name  # a plain file name: load_manifest refuses any other
        if name in derived or path == h5_path:
            continue  # made again from the manifest below; the build file: next
        found = _problem(path, expected, links=False)
        if found and found[0] == "missing":
            report.fail(f"{path}: output file missing", [], "files")
        elif found and found[0] == "kind":
            report.fail(f"{path}: output file is {found[1]}, not a regular file", [], "files")
        elif found:
            report.mismatches.append(f"{name}: file sha256 differs ({found[1]})")
    # the build file itself is read whole anyway (its arrays were just hashed): hash it as it is
    h5_record = file_record(h5_path)
    expected = data["outputs"][h5_path.name]
    if h5_record != expected:
        size = (
            "same size"
            if h5_record["bytes"] == expected["bytes"]
            else f"{h5_record['bytes']} bytes, manifest {expected['bytes']}"
        )
        if content_ok:
            report.notes.append(
                f"{h5_path.name}: same arrays, file bytes differ (HDF5/deflate): "
                f"sha256 differs, {size}"
            )
        else:
            report.mismatches.append(f"{h5_path.name}: file sha256 differs ({size})")
    try:
        lines = croissant.check_derived(h5_path, data, h5_record, notes=report.notes)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        lines = [
            f"{report.manifest_path}: cannot make {', '.join(sorted(derived))} from it "
            f"({type(exc).__name__}: {buildfile.one_line(exc)}): damaged or hand-edited manifest"
        ]
    report.mismatches.extend(lines)


def verify_sources(root, recorded, report, metadata=None) -> None:
    """Every source file the build read, under ``root``, and the metadata file it read.

    ``metadata`` is the metadata file itself, wherever it lies (``--metadata``, as ``build``
    takes it): the real release's ShapeNet ``metadata.csv`` is not under the Jacquard root, so the
    manifest records it by its bare name. Without it, the metadata is looked for under ``root``.
    A metadata file that is found nowhere fails like a missing source file: the build read it,
    so ``--sources`` cannot say the sources are the ones of the build without it.

    ``root`` may be ``None`` (``verify --metadata`` alone): then only the metadata is checked.
    """
    if root is not None and not root.is_dir():
        raise VerifyError(f"{root}: --sources is not a folder")
    if metadata is not None and not_regular(metadata) == "missing":
        raise VerifyError(f"{metadata}: --metadata does not exist")
    if root is not None:
        for rel, expected in sorted(recorded.get("files", {}).items()):
            _check_source(f"source {rel}", root / rel, f"under {root}", expected, report)
    for rel, expected in sorted(recorded.get("metadata", {}).items()):
        path, where = _metadata_path(root, rel, metadata)
        if path is not None:
            _check_source(f"metadata {rel}", path, where, expected, report)


def _metadata_path(root, rel, given) -> tuple:
    """Where to find the metadata the manifest records as ``rel``, and those words for a message.

    ``--metadata`` first; then ``rel`` under the root (the synthetic sample keeps its
    ``metadata.csv`` there); then ``$SHAPENET_METADATA``, as ``build`` reads it.
    """
    if given is not None:
        return given, f"at {given} (--metadata)"
    if root is None:
        return None, ""
    if not_regular(root / rel) != "missing" or not os.environ.get(METADATA_ENV):
        return root / rel, f"under {root} (give it with --metadata or ${METADATA_ENV})"
    path = Path(os.environ[METADATA_ENV]).expanduser()
    return path, f"at {path} (${METADATA_ENV})"


def _check_source(what, path, where, expected, report) -> None:
    report.checked_sources += 1
    found = _problem(path, expected)
    if found is None:
        return
    kind, words = found
    if kind == "missing":
        report.mismatches.append(f"{what}: missing {where}")
    elif kind == "kind":
        report.mismatches.append(f"{what}: {words} {where}, not a regular file")
    else:
        report.mismatches.append(f"{what}: sha256/size differ from the manifest ({words})")
