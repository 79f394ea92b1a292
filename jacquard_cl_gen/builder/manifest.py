"""Content hashes of a build and the manifest that records them (``verify`` is in :mod:`.verify`).

A manifest (``<out>/manifest.json``) is plain JSON with sorted keys and no
timestamps. Array hashes are sha256 of the C-order bytes of each dataset as
read by numpy (strings: the fixed-length ``|S<L>`` bytes), so a file rewritten
by another HDF5 version still verifies; per-sample digests and min/max/mean
let ``verify`` say *which* samples differ and by at least how much. ``objects``
records every group, dataset and link of the file with every attribute's value
(:func:`object_records`), so that nothing a loader or the scorer reads escapes
``verify`` and nothing unknown can be added unseen.
"""

import hashlib
import json
import platform
import re
import zlib

import numpy as np

from .. import __version__
from . import store

MANIFEST_NAME = "manifest.json"
#: 2: adds ``objects`` (every group, dataset, link and attribute of the file) and ``arrays["classes"]``
MANIFEST_VERSION = 2
#: strings longer than this are recorded by length and sha256 instead of their text
ATTR_TEXT_MAX = 1024
#: hex digits kept of each per-sample sha256 (identifies the sample; the full-array hash decides)
SAMPLE_DIGEST_HEX = 12
_BLOCK = 1 << 20


def library_versions() -> dict:
    """Versions of the libraries whose behaviour the build bytes depend on."""
    import cv2
    import deflate
    import h5py

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "h5py": h5py.__version__,
        "hdf5": h5py.version.hdf5_version,
        "opencv": cv2.__version__,
        "deflate": deflate.__version__,
        "zlib": zlib.ZLIB_RUNTIME_VERSION,
    }


def file_record(path) -> dict:
    """``{"bytes": int, "sha256": hex}`` of a file, read in 1 MiB blocks."""
    digest, size = hashlib.sha256(), 0
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(_BLOCK), b""):
            digest.update(block)
            size += len(block)
    return {"bytes": size, "sha256": digest.hexdigest()}


def bounded_record(path, limit: int) -> dict:
    """:func:`file_record` reading at most ``limit + 1`` bytes: a file larger than the manifest
    records (a 200 GB sparse file named by a hand-edited manifest) is never read to its end,
    and its record differs from the manifest's in ``bytes``."""
    digest, size = hashlib.sha256(), 0
    with open(path, "rb") as handle:
        while size <= limit:
            block = handle.read(min(_BLOCK, limit + 1 - size))
            if not block:
                break
            digest.update(block)
            size += len(block)
    return {"bytes": size, "sha256": digest.hexdigest()}


def bytes_record(data: bytes) -> dict:
    """``{"bytes": int, "sha256": hex}`` of a file's content already in memory (as :func:`file_record`)."""
    return {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def _stat(value) -> float:
    # 7 significant digits keep manifests short; verify only uses them to bound differences.
    return float(f"{float(value):.7g}")


def _buffer(data: np.ndarray):
    """The C-order bytes of a contiguous array, without a copy (what ``data.tobytes()`` holds)."""
    return memoryview(data).cast("B") if data.size else b""


def sample_summary(sample: np.ndarray) -> tuple:
    """``(digest, min, max, mean)`` of one sample's array (digest = leading hex of sha256)."""
    data = np.ascontiguousarray(sample)
    digest = hashlib.sha256(_buffer(data)).hexdigest()[:SAMPLE_DIGEST_HEX]
    if data.size == 0 or data.dtype.kind not in "iuf":
        return digest, None, None, None
    return digest, _stat(data.min()), _stat(data.max()), _stat(_mean(data))


def _mean(data: np.ndarray) -> float:
    """The mean in a fixed order (``ndarray.mean`` blocks its sum by SIMD width and version):
    integers summed exactly, floats accumulated one by one in float64."""
    flat = data.reshape(-1)
    if data.dtype == np.uint8 and flat.size < 2**31:
        # cv2.sumElems adds 8-bit levels in integers and returns the exact totals (< 2**53) per
        # channel: the same integer as numpy's sum, several times faster
        import cv2

        return (
            int(sum(cv2.sumElems(flat.reshape(-1, 4) if flat.size % 4 == 0 else flat))) / flat.size
        )
    if data.dtype.kind in "iu":
        return int(flat.sum(dtype=np.int64)) / flat.size
    return float(np.cumsum(flat, dtype=np.float64)[-1]) / flat.size


class ArrayHasher:
    """Streams the samples of one array into its manifest record.

    Parameters
    ----------
    dtype : numpy dtype
        Dtype of the stored dataset.
    shape : tuple of int
        Shape of the whole dataset.
    per_sample : bool
        Keep per-sample digests and statistics (every per-sample array except
        ``grasp_offsets``).
    """

    def __init__(self, dtype, shape, per_sample=True):
        self.dtype, self.shape, self.per_sample = (
            np.dtype(dtype),
            tuple(int(s) for s in shape),
            per_sample,
        )
        self._sha = hashlib.sha256()
        self._samples = {"sha256": [], "min": [], "max": [], "mean": []}

    def add(self, sample: np.ndarray, summary=None) -> None:
        """Append one sample (the next in order); ``summary`` from :func:`sample_summary` if known."""
        data = np.ascontiguousarray(sample, dtype=self.dtype)
        self._sha.update(_buffer(data))
        if self.per_sample:
            for key, value in zip(
                ("sha256", "min", "max", "mean"), summary or sample_summary(data)
            ):
                self._samples[key].append(value)

    def add_unreadable(self) -> None:
        """Account for a sample that could not be read: the record can no longer match."""
        self._sha.update(b"\0unreadable\0")
        if self.per_sample:
            for key, value in zip(
                ("sha256", "min", "max", "mean"), ("unreadable", None, None, None)
            ):
                self._samples[key].append(value)

    def record(self) -> dict:
        """The manifest record: dtype, shape, sha256 and (per_sample) the per-sample lists."""
        out = {"dtype": self.dtype.str, "shape": list(self.shape), "sha256": self._sha.hexdigest()}
        if self.per_sample:
            samples = {k: v for k, v in self._samples.items() if any(x is not None for x in v)}
            out["samples"] = samples
        return out


def hash_dataset(dataset, offsets=None, per_sample=True) -> dict:
    """Manifest record of an HDF5 dataset, read one sample (or one grasp run) at a time.

    ``offsets`` (``(N+1,)`` int64) splits a ``(M, 5)`` grasp table into samples.
    """
    hasher = ArrayHasher(dataset.dtype, dataset.shape, per_sample)
    if dataset.ndim == 0 or dataset.shape[0] == 0:
        return hasher.record()
    if offsets is not None:
        pieces = [slice(int(a), int(b)) for a, b in zip(offsets[:-1], offsets[1:])]
    elif per_sample:
        pieces = range(dataset.shape[0])
    else:
        pieces = [()]
    for piece in pieces:
        try:
            sample = dataset[piece]
        except OSError:  # a damaged chunk that no longer decompresses
            hasher.add_unreadable()
            continue
        hasher.add(sample)
    return hasher.record()


# a JSON list or object holding no list/object, spread over lines by indent=1
_FLAT = re.compile(r"[\[{][^\[\]{}]*[\]}]")


def dumps(data) -> str:
    """Stable JSON text: sorted keys, one key per line, flat lists/records on one line, final LF.

    Raw newlines only occur between tokens (JSON escapes them inside strings), so
    joining the lines of a flat container never changes a string.
    """
    text = json.dumps(data, sort_keys=True, indent=1, ensure_ascii=False, allow_nan=False)
    return _FLAT.sub(lambda m: re.sub(r"\n\s*", " ", m.group(0)), text) + "\n"


def attr_record(value) -> dict:
    """The manifest record of one HDF5 attribute value, as h5py reads it.

    ``{"type": "str", "value": text}`` (or ``"chars"`` + ``"sha256"`` beyond
    :data:`ATTR_TEXT_MAX` characters), ``{"type": "<f8", "value": 32.0}`` for a number,
    ``{"type": ..., "shape": [...], "sha256": ...}`` for an array. Equal records mean
    equal values of the same type; non-finite numbers are recorded as text (strict JSON).
    """
    if isinstance(value, (bytes, np.bytes_)):
        return {"type": "bytes", **_text_record(bytes(value).decode("utf-8", "backslashreplace"))}
    if isinstance(value, str):
        return {"type": "str", **_text_record(value)}
    array = np.asarray(value)
    if array.dtype.kind == "O":  # variable-length strings in an array
        array = np.array([str(v) for v in array.ravel()]).reshape(array.shape)
    if array.ndim == 0 and array.dtype.kind in "biuf":
        item = array.item()
        if isinstance(item, float) and not np.isfinite(item):
            item = repr(item)
        return {"type": array.dtype.str, "value": item}
    data = np.ascontiguousarray(array)
    return {
        "type": data.dtype.str,
        "shape": list(data.shape),
        "sha256": hashlib.sha256(
            data.tobytes() if data.dtype.kind != "U" else "\0".join(data.ravel().tolist()).encode()
        ).hexdigest(),
    }


def _text_record(text: str) -> dict:
    if len(text) <= ATTR_TEXT_MAX:
        return {"value": text}
    return {
        "chars": len(text),
        "sha256": hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest(),
    }


def object_records(handle) -> dict:
    """Every object of an open HDF5 file: ``{"/path": {"kind", "attrs", ...}}``.

    Kinds: ``group``, ``dataset``, ``datatype`` (reached through hard links, each path
    listed), ``softlink`` / ``externallink`` (with their target, never followed). A
    group met again through another hard link is recorded as ``{"kind": "group",
    "same_as": first path}`` and not entered again (no endless walk on a cyclic file).
    """
    import h5py

    records, seen = {}, {}

    def attrs_of(obj):
        out = {}
        for key in sorted(obj.attrs):
            try:
                value = obj.attrs[key]
            except (OSError, TypeError, ValueError, UnicodeDecodeError):  # a type h5py cannot read
                out[key] = {"type": "unreadable"}
                continue
            out[key] = (
                {"type": "empty", "dtype": np.dtype(value.dtype).str}
                if isinstance(value, h5py.Empty)
                else attr_record(value)
            )
        return out

    def visit(group, path):
        seen[group.id] = path
        records[path] = {"kind": "group", "attrs": attrs_of(group)}
        for name in sorted(group):
            child = path.rstrip("/") + "/" + name
            link = group.get(name, getlink=True)
            if isinstance(link, h5py.SoftLink):
                records[child] = {"kind": "softlink", "target": link.path}
                continue
            if isinstance(link, h5py.ExternalLink):
                records[child] = {
                    "kind": "externallink",
                    "file": link.filename,
                    "target": link.path,
                }
                continue
            obj = group[name]
            if isinstance(obj, h5py.Group):
                if obj.id in seen:
                    records[child] = {"kind": "group", "same_as": seen[obj.id]}
                else:
                    visit(obj, child)
            elif isinstance(obj, h5py.Dataset):
                records[child] = {"kind": "dataset", "attrs": attrs_of(obj)}
            else:
                records[child] = {"kind": "datatype", "attrs": attrs_of(obj)}

    visit(handle, "/")
    return records


def make_manifest(
    *, recipe, build_info, sources, selection, excluded, arrays, outputs, objects
) -> dict:
    """Assemble a manifest dict (see ``docs/benchmark.md`` for every field)."""
    return {
        "manifest_version": MANIFEST_VERSION,
        "format": store.FORMAT,
        "format_version": store.FORMAT_VERSION,
        "tool": {"name": "jacquard-cl-gen", "version": __version__},
        "libraries": library_versions(),
        "recipe": {
            "name": recipe.name,
            "version": recipe.version,
            "sha256": recipe.sha256,
            "text": recipe.text,
        },
        "build": build_info,
        "sources": sources,
        "selection": selection,
        "excluded": excluded,
        "arrays": arrays,
        "outputs": outputs,
        "objects": objects,
    }
