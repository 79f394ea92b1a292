"""Reading a manifest that may have been edited by hand: its shape checked before ``verify`` uses it.

A manifest is hostile input (it comes with a downloaded build): every field ``verify`` reads is
checked for its JSON type, file names in ``outputs`` must name files of the build folder, and
source paths must stay under the Jacquard root, so that nothing in a manifest makes ``verify``
read outside the two folders, and a list where an object was expected is one line naming the
key, not a traceback.
"""

from __future__ import annotations

import json
from pathlib import Path, PurePosixPath

from .. import __version__
from ..errors import VerifyError
from ..fileio import check_regular, read_regular_file
from .manifest import MANIFEST_VERSION

#: a full 10-task build at 224 px records ~10 MB; far above, far below memory trouble
MANIFEST_LIMIT = 512 << 20


def _fail(path, key, what) -> VerifyError:
    return VerifyError(f"{path}: {key}: {what} (damaged or hand-edited manifest)")


def _expect(path, key, value, kind, what):
    if value is None:
        raise _fail(path, key, "missing")
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise _fail(path, key, f"expected {what}, got {type(value).__name__}")
    return value


def _file_record(path, key, record) -> None:
    _expect(path, key, record, dict, "an object {bytes, sha256}")
    size = _expect(path, f"{key}.bytes", record.get("bytes"), int, "a size in bytes")
    if size < 0:
        raise _fail(path, f"{key}.bytes", f"negative size {size}")
    _expect(path, f"{key}.sha256", record.get("sha256"), str, "a sha256 text")


def check_name(path, key, name: str, *, folder: bool) -> None:
    """Refuse a recorded file name that leaves its folder (absolute, ``..``, or, for an output
    (``folder=False``), any folder part at all)."""
    parts = PurePosixPath(name).parts
    if (
        not name
        or "\\" in name
        or "\0" in name
        or PurePosixPath(name).is_absolute()
        or ".." in parts
        or (not folder and len(parts) != 1)
        or name in (".",)
    ):
        where = (
            "a file name of the build folder" if not folder else "a path under the Jacquard root"
        )
        raise _fail(path, key, f"{name!r} is not {where}")


def check_shape(path, data) -> None:
    """Check the JSON types of every manifest field ``verify`` reads; one-line VerifyError naming the key."""
    _expect(path, "outputs", data.get("outputs"), dict, "an object")
    for name, record in data["outputs"].items():
        check_name(path, f"outputs[{name!r}]", name, folder=False)
        _file_record(path, f"outputs[{name!r}]", record)
    _expect(path, "arrays", data.get("arrays"), dict, "an object")
    for name, record in data["arrays"].items():
        key = f"arrays[{name!r}]"
        _expect(path, key, record, dict, "an object")
        _expect(path, f"{key}.dtype", record.get("dtype"), str, "a dtype text")
        shape = _expect(path, f"{key}.shape", record.get("shape"), list, "a list")
        if not all(isinstance(n, int) and not isinstance(n, bool) for n in shape):
            raise _fail(path, f"{key}.shape", "expected a list of integers")
        links = _expect(path, f"{key}.links", record.get("links", []), list, "a list")
        if not all(isinstance(n, str) for n in links):
            raise _fail(path, f"{key}.links", "expected a list of paths")
        samples = _expect(path, f"{key}.samples", record.get("samples", {}), dict, "an object")
        for stat, values in samples.items():
            _expect(path, f"{key}.samples.{stat}", values, list, "a list")
    _expect(path, "objects", data.get("objects"), dict, "an object")
    for name, record in data["objects"].items():
        key = f"objects[{name!r}]"
        _expect(path, key, record, dict, "an object")
        _expect(path, f"{key}.kind", record.get("kind"), str, "a kind text")
        for attr, value in _expect(
            path, f"{key}.attrs", record.get("attrs", {}), dict, "an object"
        ).items():
            _expect(path, f"{key}.attrs[{attr!r}]", value, dict, "an object")
    selection = _expect(path, "selection", data.get("selection"), list, "a list")
    for i, row in enumerate(selection):
        _expect(path, f"selection[{i}]", row, dict, "an object")
        for field in ("sample_id", "class", "split"):
            _expect(path, f"selection[{i}].{field}", row.get(field), str, "a text")
    sources = _expect(path, "sources", data.get("sources", {}), dict, "an object")
    for part in ("files", "metadata"):
        for name, record in _expect(
            path, f"sources.{part}", sources.get(part, {}), dict, "an object"
        ).items():
            check_name(path, f"sources.{part}[{name!r}]", name, folder=True)
            _file_record(path, f"sources.{part}[{name!r}]", record)
    for key in ("recipe", "build", "tool", "libraries"):
        _expect(path, key, data.get(key, {}), dict, "an object")


def load_manifest(path) -> dict:
    """Read a manifest; one-line VerifyError unless it is a manifest this version reads, of the
    right shape (:func:`check_shape`)."""
    path = Path(path)
    if not path.exists():
        raise VerifyError(f"{path}: no manifest (give one with --manifest)")
    size = check_regular(path, "manifest", VerifyError, MANIFEST_LIMIT).st_size
    try:
        data = json.loads(read_regular_file(path, "manifest", VerifyError, MANIFEST_LIMIT))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise VerifyError(f"{path}: not a JSON manifest ({exc})") from None
    except RecursionError:
        raise VerifyError(f"{path}: not a manifest (JSON nested too deeply)") from None
    except MemoryError:  # a manifest of many small records takes ~10 times its size in memory
        raise VerifyError(
            f"{path}: the manifest ({size / 2**20:.0f} MiB) does not fit in memory; "
            f"verify it on a machine with more memory"
        ) from None
    if not isinstance(data, dict) or "arrays" not in data or "outputs" not in data:
        raise VerifyError(f"{path}: not a jacquard-cl manifest (no 'arrays' / 'outputs')")
    version = data.get("manifest_version")
    if version != MANIFEST_VERSION:
        tool = (
            (data.get("tool") or {}).get("version", "?")
            if isinstance(data.get("tool"), dict)
            else "?"
        )
        if isinstance(version, int) and version < MANIFEST_VERSION:
            raise VerifyError(
                f"{path}: manifest_version {version} (written by jacquard-cl-gen {tool}) does not record the "
                f"file's attributes; this jcl-gen reads version {MANIFEST_VERSION}: rebuild with "
                f"'jcl-gen build --force' or verify with jacquard-cl-gen {tool}"
            )
        raise VerifyError(
            f"{path}: manifest_version {version!r} is not one this jcl-gen ({__version__}) reads "
            f"(it reads {MANIFEST_VERSION}); use the jacquard-cl-gen version that wrote it ({tool})"
        )
    if not isinstance(data.get("objects"), dict):
        raise VerifyError(
            f"{path}: manifest_version {version} without 'objects' (damaged manifest)"
        )
    check_shape(path, data)
    return data
