"""Reading a build with numpy: one task's split as lazy arrays and samples.

A build is one HDF5 file (``<out>/<name>.h5``, layout in the output contract
and :mod:`jacquard_cl_gen.buildfile`, which opens it and checks its layout). :func:`load` opens one ``(task, split)``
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

import operator
from pathlib import Path
from typing import Iterator

import numpy as np

from . import buildfile
from .errors import LoadError, OrderError  # noqa: F401  (public here: ``jacquard_cl_gen.data.LoadError``)


def build_file(path) -> Path:
    """The ``.h5`` file of a build given the build folder or the file itself.

    Raises
    ------
    LoadError
        When the path does not exist, or a folder holds no or several ``.h5`` files.
    """
    return buildfile.find(path)


def info(path) -> buildfile.BuildInfo:
    """The build's root attributes, checked: :class:`~jacquard_cl_gen.buildfile.BuildInfo`.

    Raises
    ------
    LoadError
        Not a build file, or one whose layout is damaged (one line naming the object).
    """
    return buildfile.read_info(path)


def tasks(path) -> list[str]:
    """Task ids of a build in recipe order (e.g. ``["T0", ..., "T9"]``)."""
    return info(path).task_ids


def orders(path) -> list[list[str]]:
    """The build's task orders for evaluation: one list of task ids per order."""
    return [list(order) for order in info(path).orders]


def resolve_order(path, order, tasks: int | None = None) -> tuple[int | None, list[str]]:
    """A training order given as an index or as task ids -> (its index or None, its task ids).

    The one order resolution of the package: the trainer, the recorder, ``jcl-gen record``,
    the torch stream and the Avalanche benchmark all call it.

    Parameters
    ----------
    path : str or Path
        Build folder or ``.h5``.
    order : int or sequence of str
        An index into :func:`orders`, or distinct task ids of the build.
    tasks : int, optional
        Keep only the first ``tasks`` tasks (``jcl-gen train --tasks``).

    Returns
    -------
    (index, task ids)
        ``index`` is the order's index, or for explicit ids the index of the first stored
        order that begins with them (None when none does).

    Raises
    ------
    OrderError
        One line naming the build file and what is wrong.
    """
    file, built = build_file(path), info(path)
    stored = [list(o) for o in built.orders]
    index: int | None  # None: explicit ids that begin no stored order
    if isinstance(order, (int, np.integer)) and not isinstance(order, bool):
        if not 0 <= int(order) < len(stored):
            raise OrderError(
                f"{file}: order {order} does not exist; the build has {len(stored)} task "
                f"orders (valid orders: 0..{len(stored) - 1})"
            )
        index, ids = int(order), stored[int(order)]
    elif isinstance(order, (str, bytes, bool)) or order is None:
        raise OrderError(
            f"{file}: order must be an order index or a list of task ids, got {order!r}"
        )
    else:
        ids = [str(t) for t in order]
        unknown = [t for t in ids if t not in built.task_ids]
        if unknown:
            raise OrderError(
                f"{file}: unknown task {unknown[0]!r} in order {ids}; valid tasks: "
                f"{', '.join(built.task_ids)}"
            )
        if not ids or len(set(ids)) != len(ids):
            raise OrderError(f"{file}: order {ids} must list distinct task ids, at least one")
        index = next((k for k, o in enumerate(stored) if o[: len(ids)] == ids), None)
    if tasks is not None:
        if isinstance(tasks, bool) or not 1 <= int(tasks) <= len(ids):
            raise OrderError(f"{file}: tasks {tasks}: order {ids} has {len(ids)} tasks")
        ids = ids[: int(tasks)]
    return index, list(ids)


def classes(path) -> list[str]:
    """Class names in label order (label ``i`` is ``classes(path)[i]``)."""
    return list(info(path).classes)


def scenario(path) -> dict | None:
    """The build's continual-learning scenario (``docs/scenarios.md``), None for the paper's
    domain-incremental build: ``{"type", "task_labels", "class_head", "tasks": {...}, ...}``."""
    return info(path).scenario


def task_classes(path, task: str) -> list[int]:
    """Labels of the classes task ``task`` holds, in label order: one class per task in a
    class-incremental build, every class in a build without a scenario.

    Raises
    ------
    LoadError
        Unknown task (the message lists the valid ones), or not a build file.
    """
    built = info(path)
    if task not in built.task_ids:
        raise LoadError(
            f"{built.path}: unknown task {task!r}; valid tasks: {', '.join(built.task_ids)}"
        )
    return built.task_classes(task)


class Split:
    """One task's split of a build, read lazily from the HDF5 file.

    Use :func:`load` to make one. ``len(split)`` samples; ``split[n]`` is a
    :class:`Sample`; the image arrays :attr:`rgb` ``(N, S, S, 3) uint8``,
    :attr:`depth` ``(N, S, S) float32`` and :attr:`mask` ``(N, S, S) uint8``
    are h5py datasets (slice them to read: ``split.rgb[2:4]``). Close the
    file with :meth:`close` or use the split as a context manager. :attr:`classes` are all the
    build's class names, :attr:`task_classes` the labels this task holds (a class-incremental
    task: its own), :attr:`scenario` the build's scenario or None.
    """

    def __init__(self, path, task: str, split: str):
        self._file, self.info = buildfile.open_build(path, splits=[(task, split)])
        try:
            arrays = buildfile.read_split(self._file, self.info, task, split)
        except BaseException:
            self._file.close()
            raise
        self.path = self.info.path
        self.task = task
        self.split = split
        self.image_size = self.info.image_size
        self.width_scale = self.info.width_scale
        self.classes = list(self.info.classes)
        #: labels of the classes this task holds (docs/scenarios.md); every label without a scenario
        self.task_classes = self.info.task_classes(task)
        self.scenario = self.info.scenario
        self.rgb, self.depth, self.mask, self._grasps = (
            arrays.rgb,
            arrays.depth,
            arrays.mask,
            arrays.grasps,
        )
        self.labels = arrays.labels
        self.sample_ids = arrays.sample_ids
        self.grasp_offsets = arrays.grasp_offsets

    def __len__(self) -> int:
        return len(self.labels)

    def _index(self, n) -> int:
        """``n`` as a position in ``range(len(self))``; negative ``n`` counts from the end (Python)."""
        size = len(self)
        given = operator.index(n)  # ints and numpy integers; a float or a slice is a TypeError
        position = given + size if given < 0 else given
        if not 0 <= position < size:
            valid = f"0..{size - 1} or -{size}..-1" if size else "none: the split is empty"
            raise IndexError(
                f"sample {given} out of range for {self.task}/{self.split} "
                f"({size} samples; valid: {valid})"
            )
        return position

    def _read(self, dataset, index):
        """``dataset[index]``; a read failure (a corrupt chunk) as a one-line :class:`LoadError`."""
        try:
            return dataset[index]
        except buildfile.H5_ERRORS as exc:
            raise LoadError(
                f"{self.path}: cannot read {dataset.name}[{index}] ({buildfile.one_line(exc)}); "
                "the file is damaged: `jcl-gen verify` checks every array"
            ) from None

    def grasps(self, n: int) -> np.ndarray:
        """Grasp rows of sample ``n``, ``(M, 5)`` float32, pixels at the build's image size."""
        n = self._index(n)
        start, stop = self.grasp_offsets[n], self.grasp_offsets[n + 1]
        rows = np.asarray(self._read(self._grasps, np.s_[start:stop]), dtype=np.float32).reshape(
            -1, 5
        )
        return buildfile.check_finite(rows, self._grasps, f"{start}:{stop}")

    def all_grasps(self) -> list[np.ndarray]:
        """Grasp rows of every sample (one read of the whole array): list of ``(M_n, 5)`` float32."""
        rows = np.asarray(self._read(self._grasps, ()), dtype=np.float32).reshape(-1, 5)
        return np.split(buildfile.check_finite(rows, self._grasps, ":"), self.grasp_offsets[1:-1])

    def __getitem__(self, n) -> Sample:
        return self.read(n)

    def read(self, n: int, *, mask: bool = True) -> Sample:
        """Sample ``n``; with ``mask=False`` its mask is not read (``Sample.mask`` is ``None``)."""
        n = self._index(n)
        # NaN depth would reach a network as NaN inputs: refused here, per sample read (~20 us at 224 px)
        depth = buildfile.check_finite(self._read(self.depth, n), self.depth, n)
        return Sample(
            image=self._read(self.rgb, n),
            depth=depth,
            mask=self._read(self.mask, n) if mask else None,
            label=int(self.labels[n]),
            grasps=self.grasps(n),
            sample_id=self.sample_ids[n],
        )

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
        return (
            f"Split({str(self.path)!r}, task={self.task!r}, split={self.split!r}, "
            f"n={len(self)}, image_size={self.image_size})"
        )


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
