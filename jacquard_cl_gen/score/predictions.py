"""The predictions file scored by ``jcl-gen score``: layout, reader and writer.

One file, HDF5 (``.h5`` / ``.hdf5``) or NPZ (``.npz``), with the same paths
(NPZ keys are the HDF5 dataset paths)::

    format = "jacquard-cl-predictions", format_version = 1      root attributes (NPZ: 0-d keys)
    order  = '["T5", "T0", ...]'                                JSON, needed with after/
    width_scale = 112.0                                         optional: W the width maps were trained with
    tasks/<task_id>/quality, cos, sin, width   (N, S, S) float  predicted maps, or
    tasks/<task_id>/grasps         (M, 5) float                 decoded rows, strongest first
    tasks/<task_id>/grasp_offsets  (N + 1,) int                 rows of sample n: grasps[off[n]:off[n+1]]
    tasks/<task_id>/class_logits   (N, C) float                 optional
    tasks/<task_id>/sample_id      (N,) str                     optional, checked against the build
    after/<i>/tasks/<task_id>/...                               same, after training order[0..i]

``N`` samples of the scored split in the build's sample order, ``S`` the
build's ``image_size``. Reference: ``docs/metrics.md``.

The file is hostile input: NPZ members are opened with ``allow_pickle=False`` and
their ``.npy`` headers read before any data is inflated; HDF5 datasets with
external or virtual storage and soft or external links are refused when the file is opened (the
build file's rules, :func:`jacquard_cl_gen.buildfile.storage_problem`); :meth:`Predictions.declared` gives each
array's shape and dtype without reading it, so the scorer checks them against
the build before anything the file declares is allocated.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from pathlib import Path
from typing import Mapping, Optional, Sequence

import h5py
import numpy as np

from ..buildfile import storage_problem
from ..errors import ArgumentError, PredictionError
from ..fileio import atomic_write, not_regular

PREDICTIONS_FORMAT = "jacquard-cl-predictions"
PREDICTIONS_FORMAT_VERSION = 1
MAP_NAMES = ("quality", "cos", "sin", "width")
ARRAY_NAMES = MAP_NAMES + ("grasps", "grasp_offsets", "class_logits", "sample_id")
ATTR_NAMES = ("format", "format_version", "order", "width_scale")
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
#: Root attributes (``format``, ``order``, ...) larger than this (bytes) are refused unread.
MAX_ATTRIBUTE_BYTES = 1 << 20
#: What reading a damaged file raises in h5py, numpy's .npy reader, zipfile and zlib.
_READ_ERRORS = (
    OSError,
    ValueError,
    KeyError,
    RuntimeError,
    TypeError,
    EOFError,
    zipfile.BadZipFile,
    zlib.error,
)


def _text(value) -> str:
    value = value.item() if isinstance(value, np.ndarray) else value
    return value.decode("utf-8", "replace") if isinstance(value, bytes) else str(value)


def text_ids(values, where: str) -> np.ndarray:
    """Sample ids as a ``(N,)`` str array: bytes (as h5py and ``S`` arrays give them) are UTF-8.

    Raises ``ArgumentError`` (a ``ValueError``) naming ``where`` for ids that are not UTF-8.
    """
    ids = []
    for value in np.asarray(values, dtype=object).reshape(-1):
        if isinstance(value, bytes):
            try:
                value = value.decode("utf-8")
            except UnicodeDecodeError:
                raise ArgumentError(f"{where}: sample id {value[:40]!r} is not UTF-8") from None
        ids.append(str(value))
    return np.asarray(ids, dtype=str)


class Predictions:
    """A checked view of a predictions file; arrays are read when asked for."""

    def __init__(self, path, build_tasks: Sequence[str]):
        self.path = Path(path)
        self.name = self.path.name
        self._handle, self._keys, attrs = _open(self.path)
        try:
            self._check(attrs, build_tasks)
        except BaseException:
            self.close()  # a refused file is not left open (nor locked, on Windows)
            raise

    def _check(self, attrs, build_tasks: Sequence[str]) -> None:
        """The structure of the file: its format, its sets, rows and order (raises PredictionError)."""
        fmt = attrs.get("format")
        if fmt is not None and _text(fmt) != PREDICTIONS_FORMAT:
            raise PredictionError(
                f"{self.name}: format is {_text(fmt)!r}, expected {PREDICTIONS_FORMAT!r}"
                " (is this a build rather than predictions?)"
            )
        self._sets = {}
        for key in self._keys:
            self._add(key, build_tasks)
        top = self._sets.get(None, {})
        self.tasks = [t for t in build_tasks if t in top]
        positions = sorted(p for p in self._sets if p is not None)
        if not self.tasks and not positions:
            raise PredictionError(
                f"{self.name}: holds no tasks/<task_id>/ nor after/<i>/tasks/<task_id>/ groups"
            )
        for expected, position in enumerate(positions):
            if position != expected:
                raise PredictionError(
                    f"{self.name}: after/{expected} missing (after/ rows must be 0, 1, 2, ...)"
                )
        self.after = positions
        self.order = self._order(attrs.get("order"), build_tasks) if positions else []
        #: the root attribute ``width_scale`` as stored (checked by the scorer), or None
        self.width_scale = attrs.get("width_scale")
        for position in positions:
            held = self._sets[position]
            lacking = [t for t in self.order if t not in held]
            if lacking:
                raise PredictionError(
                    f"{self.name}: after/{position}/tasks lacks {', '.join(lacking)} of the order"
                )
            extra = [t for t in held if t not in self.order]
            if extra:
                raise PredictionError(
                    f"{self.name}: after/{position}/tasks/{extra[0]}: task not in the order"
                )
        if len(positions) > len(self.order):
            raise PredictionError(
                f"{self.name}: after/{len(self.order)}: more rows than tasks in the order"
            )

    def _add(self, key: str, build_tasks: Sequence[str]) -> None:
        parts = key.split("/")
        if len(parts) == 1 and parts[0] in ATTR_NAMES:
            return
        if len(parts) == 3 and parts[0] == "tasks":
            position, task_id, name = None, parts[1], parts[2]
        elif len(parts) == 5 and parts[0] == "after" and parts[2] == "tasks":
            if not parts[1].isdigit():
                raise PredictionError(
                    f"{self.name}: {key}: after/<i> needs an integer position, got {parts[1]!r}"
                )
            position, task_id, name = int(parts[1]), parts[3], parts[4]
        else:
            raise PredictionError(
                f"{self.name}: {key}: unexpected array; expected tasks/<task_id>/<name> "
                "or after/<i>/tasks/<task_id>/<name>"
            )
        if task_id not in build_tasks:
            raise PredictionError(
                f"{self.name}: {key}: unknown task {task_id!r} "
                f"(build tasks: {', '.join(build_tasks)})"
            )
        if name not in ARRAY_NAMES:
            raise PredictionError(
                f"{self.name}: {key}: unknown array {name!r} "
                f"(expected one of {', '.join(ARRAY_NAMES)})"
            )
        self._sets.setdefault(position, {}).setdefault(task_id, {})[name] = key

    def _order(self, value, build_tasks: Sequence[str]) -> list:
        if value is None:
            raise PredictionError(
                f"{self.name}: after/ rows need the root attribute 'order' (JSON list of task ids)"
            )
        try:
            order = json.loads(_text(value))
        except ValueError:
            raise PredictionError(f"{self.name}: attribute 'order' is not JSON") from None
        if not isinstance(order, list) or not order or not all(isinstance(t, str) for t in order):
            raise PredictionError(f"{self.name}: attribute 'order' must be a JSON list of task ids")
        for task_id in order:
            if task_id not in build_tasks:
                raise PredictionError(
                    f"{self.name}: order: unknown task {task_id!r} "
                    f"(build tasks: {', '.join(build_tasks)})"
                )
        if len(set(order)) != len(order):
            raise PredictionError(f"{self.name}: order: lists a task twice")
        return order

    def has_maps(self) -> bool:
        """Whether any prediction set holds maps (so a width scale is needed to decode them)."""
        return any(
            name in MAP_NAMES
            for sets in self._sets.values()
            for names in sets.values()
            for name in names
        )

    def all_tasks(self) -> list:
        """Every task id with predictions (top-level first)."""
        return self.tasks + [t for t in self.order if t not in self.tasks]

    @staticmethod
    def prefix(position: Optional[int], task_id: str) -> str:
        """Path of one prediction set: ``tasks/T0`` or ``after/3/tasks/T0``."""
        return f"tasks/{task_id}" if position is None else f"after/{position}/tasks/{task_id}"

    def declared(self, position: Optional[int], task_id: str) -> dict:
        """Shape and dtype of each array of one prediction set, nothing read: name -> (shape, dtype).

        HDF5: the dataset's header; NPZ: the member's ``.npy`` header (a few hundred bytes
        inflated). Object arrays (which would need pickle) are refused here (external and
        virtual HDF5 storage when the file was opened).
        """
        return {name: self._declared(key) for name, key in self._sets[position][task_id].items()}

    def _declared(self, key: str) -> tuple:
        try:
            if isinstance(self._handle, np.lib.npyio.NpzFile):
                shape, dtype = _npz_header(self._handle, key)
            else:
                dataset = self._handle[key]
                shape, dtype = tuple(dataset.shape or ()), dataset.dtype
        except _READ_ERRORS as exc:
            raise PredictionError(
                f"{self.name}: {key}: cannot be read ({_first_line(exc)})"
            ) from None
        if dtype.hasobject and h5py.check_string_dtype(dtype) is None:
            why = (
                "it would need pickle"
                if isinstance(self._handle, np.lib.npyio.NpzFile)
                else "references or variable-length data"
            )
            raise PredictionError(
                f"{self.name}: {key}: an object array ({why}); store numbers or strings"
            )
        return shape, dtype

    def arrays(self, position: Optional[int], task_id: str) -> dict:
        """The arrays of one prediction set, read now: name -> ndarray (``sample_id`` as str).

        Check :meth:`declared` first: this allocates whatever shapes the file declares.
        """
        arrays = {}
        for name, key in self._sets[position][task_id].items():
            self._declared(key)
            try:
                arrays[name] = _read(self._handle, key)
                if name == "sample_id":
                    arrays[name] = text_ids(arrays[name], f"{self.name}: {key}")
            except _READ_ERRORS as exc:
                raise PredictionError(
                    f"{self.name}: {key}: cannot be read ({_first_line(exc)})"
                ) from None
        return arrays

    def close(self) -> None:
        self._handle.close()


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:200]


def _npz_header(handle, key: str) -> tuple:
    """(shape, dtype) from the ``.npy`` header of NPZ member ``key``, its data left compressed."""
    with handle.zip.open(f"{key}.npy") as stream:
        version = np.lib.format.read_magic(stream)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(stream)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(stream)
        else:
            raise ArgumentError(f".npy format version {version[0]}.{version[1]} is not 1.0 or 2.0")
    return tuple(shape), dtype


def _read(handle, key: str) -> np.ndarray:
    """A whole dataset (h5py) or NPZ member as an array; HDF5 strings as ``str``.

    NPZ members go through numpy's ``.npy`` reader with ``allow_pickle=False``; zipfile
    never inflates more than the member's recorded size.
    """
    if isinstance(handle, np.lib.npyio.NpzFile):
        with handle.zip.open(f"{key}.npy") as stream:
            return np.lib.format.read_array(stream, allow_pickle=False)
    dataset = handle[key]
    if h5py.check_string_dtype(dataset.dtype) is not None:
        return np.asarray(dataset.asstr()[()], dtype=str)
    return np.asarray(dataset[()])


def _attribute(handle, path: Path, key: str):
    """A root attribute (HDF5) or 0-d NPZ member, refused when it is large or an object array."""
    try:
        if isinstance(handle, np.lib.npyio.NpzFile):
            shape, dtype = _npz_header(handle, key)
            if dtype.hasobject:
                raise PredictionError(
                    f"{path.name}: {key}: an object array (it would need pickle); "
                    "store numbers or strings"
                )
            if int(np.prod(shape, dtype=np.float64)) * dtype.itemsize > MAX_ATTRIBUTE_BYTES:
                raise PredictionError(
                    f"{path.name}: {key}: {shape} {dtype} is too large for an attribute"
                )
            return _read(handle, key)
        attribute = handle.attrs.get_id(key)
        if attribute.get_storage_size() > MAX_ATTRIBUTE_BYTES:
            raise PredictionError(f"{path.name}: attribute {key} is too large")
        return handle.attrs[key]
    except _READ_ERRORS as exc:
        raise PredictionError(
            f"{path.name}: attribute {key}: cannot be read ({_first_line(exc)})"
        ) from None


def _open(path: Path):
    """(handle, dataset paths, root attributes) of an HDF5 or NPZ file."""
    problem = not_regular(path)
    if problem == "missing":
        raise PredictionError(f"{path}: no such predictions file")
    if problem:
        raise PredictionError(f"{path}: the predictions file is {problem}, not a regular file")
    if path.suffix.lower() == ".npz":
        try:
            if not zipfile.is_zipfile(path):
                raise PredictionError(f"{path.name}: not a readable NPZ file (not a zip archive)")
            handle = np.load(path, allow_pickle=False)
        except _READ_ERRORS as exc:
            raise PredictionError(
                f"{path.name}: not a readable NPZ file ({_first_line(exc)})"
            ) from None
        try:
            keys = sorted(handle.files)
            return handle, keys, {k: _attribute(handle, path, k) for k in ATTR_NAMES if k in keys}
        except BaseException:
            handle.close()
            raise
    try:
        handle = h5py.File(path, "r")
    except _READ_ERRORS:
        raise PredictionError(f"{path.name}: not a readable HDF5 or NPZ predictions file") from None
    try:
        # links and storage first: a soft or external link is invisible to the walk below and
        # may point into another file; an unwritten chunk is the writer's business, not ours
        problem = storage_problem(handle, allocation=False)
        keys = []
        handle.visititems(
            lambda name, obj: keys.append(name) if isinstance(obj, h5py.Dataset) else None
        )
        names = [k for k in ATTR_NAMES if k in handle.attrs]
    except _READ_ERRORS as exc:
        handle.close()
        raise PredictionError(
            f"{path.name}: damaged HDF5 predictions file ({_first_line(exc)})"
        ) from None
    if problem:
        handle.close()
        where = problem.where.lstrip("/")
        if problem.kind == "link":
            raise PredictionError(
                f"{path.name}: {where}: a soft or external link; predictions must hold "
                "their own datasets"
            )
        raise PredictionError(
            f"{path.name}: {where}: stored outside the file (virtual or external dataset); "
            "predictions must hold their own data"
        )
    try:
        return handle, sorted(keys), {k: _attribute(handle, path, k) for k in names}
    except BaseException:
        handle.close()
        raise


def open_predictions(path, build_tasks: Sequence[str]) -> Predictions:
    """Open and check the structure of a predictions file against a build's task ids."""
    return Predictions(path, list(build_tasks))


def _set_arrays(task_id: str, arrays: Mapping) -> dict:
    """One prediction set as name -> ndarray in the file's dtypes."""
    unknown = [k for k in arrays if k not in ARRAY_NAMES]
    if unknown:
        raise ArgumentError(
            f"task {task_id}: unknown prediction array {unknown[0]!r}; expected {ARRAY_NAMES}"
        )
    out = {}
    for name, values in arrays.items():
        if name == "grasps" and not isinstance(values, np.ndarray):
            rows = [np.asarray(r, dtype=np.float64).reshape(-1, 5) for r in values]
            out["grasps"] = np.concatenate(rows) if rows else np.zeros((0, 5))
            out["grasp_offsets"] = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(
                np.int64
            )
        elif name == "sample_id":
            out[name] = text_ids(values, f"task {task_id}: sample_id")
        elif name == "grasp_offsets":
            out.setdefault(name, np.asarray(values, dtype=np.int64))
        else:
            out[name] = np.asarray(values, dtype=np.float64 if name == "grasps" else np.float32)
    return out


def write_predictions(
    path,
    tasks: Optional[Mapping] = None,
    *,
    after: Optional[Sequence[Mapping]] = None,
    order: Optional[Sequence[str]] = None,
    width_scale: Optional[float] = None,
) -> Path:
    """Write a predictions file for ``jcl-gen score`` (``.h5``/``.hdf5`` or ``.npz`` by suffix).

    Parameters
    ----------
    path : str or Path
    tasks : mapping task_id -> mapping, optional
        One evaluation (e.g. the final model). Each value maps array names to arrays:
        ``quality``, ``cos``, ``sin``, ``width`` ``(N, S, S)``; or ``grasps`` as a list of
        ``(K_n, 5)`` rows per sample (offsets computed) or an ``(M, 5)`` array with
        ``grasp_offsets`` ``(N + 1,)``; optional ``class_logits`` ``(N, C)`` and ``sample_id``
        (str, or UTF-8 bytes as h5py reads HDF5 strings: stored as the same str ids).
    after : sequence of such mappings, optional
        ``after[i]``: predictions for every task of ``order`` after training ``order[0..i]``.
    order : sequence of str, optional
        The run's task order (required with ``after``).
    width_scale : float, optional
        ``W`` (pixels at the map size) the width maps were trained with, stored as the
        root attribute ``width_scale``; ``jcl-gen score`` then decodes with it.

    Returns
    -------
    Path
        The file written (to a temporary name first, then renamed); same inputs, same bytes.
    """
    path = Path(path)
    if after and not order:
        raise ArgumentError("write_predictions: after= needs order=")
    arrays = {}
    for task_id, values in sorted((tasks or {}).items()):
        arrays.update({f"tasks/{task_id}/{k}": v for k, v in _set_arrays(task_id, values).items()})
    for position, sets in enumerate(after or []):
        for task_id, values in sorted(sets.items()):
            prefix = f"after/{position}/tasks/{task_id}"
            arrays.update({f"{prefix}/{k}": v for k, v in _set_arrays(task_id, values).items()})
    attrs = {"format": PREDICTIONS_FORMAT, "format_version": PREDICTIONS_FORMAT_VERSION}
    if order:
        attrs["order"] = json.dumps(list(order), allow_nan=False)
    if width_scale is not None:
        attrs["width_scale"] = float(width_scale)
    write = _write_npz if path.suffix.lower() == ".npz" else _write_hdf5
    return atomic_write(
        path, lambda tmp: write(tmp, arrays, attrs), "predictions file", PredictionError
    )


def _write_npz(path: Path, arrays: dict, attrs: dict) -> None:
    # zip entries with a fixed date: np.savez stamps the current time, which breaks same-bytes output
    entries = {**{k: np.asarray(v) for k, v in attrs.items()}, **arrays}
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for key in sorted(entries):
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            with archive.open(info, "w", force_zip64=True) as stream:
                np.lib.format.write_array(
                    stream, np.ascontiguousarray(entries[key]), allow_pickle=False
                )


def _write_hdf5(path: Path, arrays: dict, attrs: dict) -> None:
    with h5py.File(path, "w") as handle:
        for key, value in attrs.items():
            handle.attrs[key] = value
        for key in sorted(arrays):
            value = arrays[key]
            if value.dtype.kind == "U":
                handle.create_dataset(
                    key, data=value.astype(object), dtype=h5py.string_dtype(), track_times=False
                )
            elif value.ndim == 3 and value.size:
                handle.create_dataset(
                    key,
                    data=value,
                    chunks=(1,) + value.shape[1:],
                    compression="gzip",
                    compression_opts=4,
                    shuffle=True,
                    track_times=False,
                )
            else:
                handle.create_dataset(key, data=value, track_times=False)
