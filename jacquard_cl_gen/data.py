"""Reading a build with numpy: one task's split as lazy arrays and samples.

A build is one HDF5 file (``<out>/<name>.h5``, layout in the output contract
and :mod:`jacquard_cl_gen.builder.store`). :func:`load` opens one ``(task, split)``
group; images stay on disk (h5py datasets, one chunk per sample) and are read
when indexed, while the small per-sample arrays (labels, ids, grasp offsets)
are read once. Nothing here imports torch.

The per-sample pipeline that the PyTorch dataset applies, in numpy for any
framework, lives in :mod:`jacquard_cl_gen.items` and is importable from here:
:func:`augmentation` (the paper's random rotation and zoom, derived from
sha256), :func:`transform_sample` (resize, rotate, zoom pixels and rectangles
alike) and :func:`network_input` (the reference trainer's normalisation).

Examples
--------
>>> from jacquard_cl_gen import load
>>> with load("out", "T5", "train") as train:      # doctest: +SKIP
...     sample = train[0]                            # image (S, S, 3), grasps (M, 5), ...
...     first_four = train.rgb[:4]                   # (4, S, S, 3) uint8, read now
"""
from __future__ import annotations

import json
import operator
from pathlib import Path
from typing import Iterator

import h5py
import numpy as np

from .builder import store
from .errors import JclError


class LoadError(JclError):
    """A build file cannot be read as a Jacquard-CL build (or the task/split does not exist)."""


def build_file(path) -> Path:
    """The ``.h5`` file of a build given the build folder or the file itself.

    Raises
    ------
    LoadError
        When the path does not exist, or a folder holds no or several ``.h5`` files.
    """
    path = Path(path)
    if path.is_dir():
        found = sorted(path.glob("*.h5"))
        if len(found) != 1:
            what = "no .h5 file" if not found else f"{len(found)} .h5 files ({', '.join(p.name for p in found)})"
            raise LoadError(f"{path}: build folder holds {what}; pass the .h5 file itself")
        return found[0]
    if not path.is_file():
        from .builder.store import _not_a_file
        raise LoadError(f"{path}: {_not_a_file(path, 'build file or folder')}")
    return path


def open_build(path) -> h5py.File:
    """Open a build read-only after checking that it is a Jacquard-CL file."""
    file_path = build_file(path)
    try:
        handle = h5py.File(file_path, "r")
    except OSError as exc:
        raise LoadError(f"{file_path}: not a readable HDF5 file ({exc})") from None
    fmt = handle.attrs.get("format")
    if isinstance(fmt, bytes):
        fmt = fmt.decode()
    if fmt != store.FORMAT:
        handle.close()
        raise LoadError(f"{file_path}: root attribute format is {fmt!r}, expected {store.FORMAT!r}")
    return handle


def _attr_json(handle: h5py.File, name: str):
    if name not in handle.attrs:
        raise LoadError(f"{handle.filename}: root attribute {name!r} missing")
    value = handle.attrs[name]
    if isinstance(value, bytes):
        value = value.decode()
    try:
        return json.loads(value)
    except (TypeError, ValueError):
        raise LoadError(f"{handle.filename}: root attribute {name!r} is not JSON") from None


def _task_ids(handle: h5py.File) -> list[str]:
    group = handle.get("tasks")
    if group is None:
        raise LoadError(f"{handle.filename}: group /tasks missing")
    if "task_ids" in group.attrs:
        value = group.attrs["task_ids"]
        return [str(t) for t in json.loads(value.decode() if isinstance(value, bytes) else value)]
    return list(group.keys())


def _classes(handle: h5py.File) -> list[str]:
    if "classes" in handle:
        return [str(c) for c in handle["classes"].asstr()[()]]
    return [str(c) for c in _attr_json(handle, "classes")]


def _orders(handle: h5py.File) -> list[list[str]]:
    task_ids = _task_ids(handle)
    result = []
    for order in _attr_json(handle, "orders"):
        # an order is a list of task ids; tolerate positions into the recipe order
        result.append([task_ids[t] if isinstance(t, int) else str(t) for t in order])
    return result


def tasks(path) -> list[str]:
    """Task ids of a build in recipe order (e.g. ``["T0", ..., "T9"]``)."""
    with open_build(path) as handle:
        return _task_ids(handle)


def orders(path) -> list[list[str]]:
    """The build's task orders for evaluation: one list of task ids per order."""
    with open_build(path) as handle:
        return _orders(handle)


def classes(path) -> list[str]:
    """Class names in label order (label ``i`` is ``classes(path)[i]``)."""
    with open_build(path) as handle:
        return _classes(handle)


class Split:
    """One task's split of a build, read lazily from the HDF5 file.

    Use :func:`load` to make one. ``len(split)`` samples; ``split[n]`` is a
    :class:`Sample`; the image arrays :attr:`rgb` ``(N, S, S, 3) uint8``,
    :attr:`depth` ``(N, S, S) float32`` and :attr:`mask` ``(N, S, S) uint8``
    are h5py datasets (slice them to read: ``split.rgb[2:4]``). Close the
    file with :meth:`close` or use the split as a context manager.
    """

    def __init__(self, path, task: str, split: str):
        self._file = open_build(path)
        try:
            self._init(task, split)
        except BaseException:
            self._file.close()
            raise

    def _init(self, task: str, split: str) -> None:
        handle = self._file
        task_ids = _task_ids(handle)
        if task not in task_ids:
            raise LoadError(f"{handle.filename}: unknown task {task!r}; valid tasks: {', '.join(task_ids)}")
        if split not in store.SPLITS:
            raise LoadError(f"{handle.filename}: unknown split {split!r}; valid splits: {', '.join(store.SPLITS)}")
        name = store.split_group(task, split)
        if name not in handle:
            raise LoadError(f"{handle.filename}: group {name} missing")
        group = handle[name]
        missing = [a for a in store.ARRAYS if a not in group]
        if missing:
            raise LoadError(f"{handle.filename}: {name} lacks {', '.join(missing)}")
        self.path = Path(handle.filename)
        self.task = task
        self.split = split
        try:
            self.image_size = int(handle.attrs["image_size"])
        except (KeyError, TypeError, ValueError):
            raise LoadError(f"{handle.filename}: root attribute 'image_size' missing or not an "
                            "integer (damaged build?)") from None
        self.width_scale = float(handle.attrs.get("width_scale", self.image_size / 2))
        self.classes = _classes(handle)
        self.rgb = group[store.RGB]
        self.depth = group[store.DEPTH]
        self.mask = group[store.MASK]
        self._grasps = group[store.GRASPS]
        self.labels = np.asarray(group[store.LABEL][()], dtype=np.int64)
        self.sample_ids = [str(s) for s in group[store.SAMPLE_ID].asstr()[()]]
        self.grasp_offsets = np.asarray(group[store.GRASP_OFFSETS][()], dtype=np.int64)
        n = len(self.labels)
        if len(self.sample_ids) != n or len(self.grasp_offsets) != n + 1 or self.rgb.shape[0] != n:
            raise LoadError(f"{handle.filename}: {name} arrays disagree on the number of samples")

    def __len__(self) -> int:
        return len(self.labels)

    def _index(self, n) -> int:
        """``n`` as a position in ``range(len(self))``; negative ``n`` counts from the end (Python)."""
        size = len(self)
        given = operator.index(n)   # ints and numpy integers; a float or a slice is a TypeError
        position = given + size if given < 0 else given
        if not 0 <= position < size:
            valid = f"0..{size - 1} or -{size}..-1" if size else "none: the split is empty"
            raise IndexError(f"sample {given} out of range for {self.task}/{self.split} "
                             f"({size} samples; valid: {valid})")
        return position

    def _read(self, dataset, index):
        """``dataset[index]``; a read failure (a corrupt chunk) as a one-line :class:`LoadError`."""
        try:
            return dataset[index]
        except OSError as exc:
            raise LoadError(f"{self.path}: cannot read {dataset.name}[{index}] ({exc}); the file is "
                            "damaged: `jcl-gen verify` checks every array") from None

    def grasps(self, n: int) -> np.ndarray:
        """Grasp rows of sample ``n``, ``(M, 5)`` float32, pixels at the build's image size."""
        n = self._index(n)
        start, stop = self.grasp_offsets[n], self.grasp_offsets[n + 1]
        return np.asarray(self._read(self._grasps, np.s_[start:stop]), dtype=np.float32).reshape(-1, 5)

    def all_grasps(self) -> list[np.ndarray]:
        """Grasp rows of every sample (one read of the whole array): list of ``(M_n, 5)`` float32."""
        rows = np.asarray(self._grasps[()], dtype=np.float32).reshape(-1, 5)
        return np.split(rows, self.grasp_offsets[1:-1])

    def __getitem__(self, n) -> Sample:
        return self.read(n)

    def read(self, n: int, *, mask: bool = True) -> Sample:
        """Sample ``n``; with ``mask=False`` its mask is not read (``Sample.mask`` is ``None``)."""
        n = self._index(n)
        return Sample(image=self._read(self.rgb, n), depth=self._read(self.depth, n),
                      mask=self._read(self.mask, n) if mask else None,
                      label=int(self.labels[n]), grasps=self.grasps(n), sample_id=self.sample_ids[n])

    def __iter__(self) -> Iterator[Sample]:
        for n in range(len(self)):
            yield self[n]

    def close(self) -> None:
        """Close the HDF5 file (arrays read so far stay valid)."""
        self._file.close()

    def __enter__(self) -> "Split":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"Split({str(self.path)!r}, task={self.task!r}, split={self.split!r}, "
                f"n={len(self)}, image_size={self.image_size})")


def load(path, task: str, split: str) -> Split:
    """Open one task's split of a build.

    Parameters
    ----------
    path : str or Path
        The build folder (holding one ``.h5``) or the ``.h5`` file.
    task : str
        Task id, e.g. ``"T5"``; see :func:`tasks`.
    split : {"train", "val", "test"}

    Returns
    -------
    Split
        Lazy view of the split; close it (or use ``with``) when done.

    Raises
    ------
    LoadError
        Unknown task or split (the message lists the valid ones), or not a build file.
    """
    return Split(path, task, split)


# the per-sample pipeline, for every framework (items imports nothing from here at run time)
from .items import Sample, augmentation, network_input, transform_sample  # noqa: E402,F401
