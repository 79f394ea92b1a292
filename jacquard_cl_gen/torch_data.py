"""PyTorch datasets over a build: network inputs, the four grasp maps, the continual stream.

Only this module and :mod:`.batching` (``collate``, a worker's hand-over, the batches' memory)
import torch (``import jacquard_cl_gen`` never does). A
:class:`GraspDataset` is one task's split; items are dicts::

    input        float32 (C, S, S)  depth, R, G, B (see data.network_input); C = 1 with depth_only
    maps         float32 (4, S, S)  quality, cos 2phi, sin 2phi, width (opening / width_scale)
    label        int64   ()         class index
    grasps       float32 (M, 5)     rows x, y, theta_deg, opening, jaw at size S, after augmentation
    sample_id    str                "<object_id>/<scene>"
    index        int                position in the split

The HDF5 file is opened on the first item read in each process (h5py
handles cannot be pickled or shared across a fork), so ``DataLoader(...,
num_workers=N)`` works. Augmentation (rotation by k quarter turns, zoom) is
drawn from ``sha256(seed, epoch, task/split/sample_id)``: the same in every
worker layout; call :meth:`GraspDataset.set_epoch` before each epoch.

Avalanche (not a dependency): every dataset has ``targets`` (class labels) and
``targets_task_labels`` (the task's position in the stream), the two fields
Avalanche reads from plain PyTorch datasets (also through ``Subset`` and
``ConcatDataset``). See ``docs/loading.md``.
"""

from __future__ import annotations

import bisect
import os
from typing import NamedTuple, Sequence

import numpy as np
import torch
from torch.utils.data import ConcatDataset, Dataset

from jacquard_cl_gen import data as _data
from jacquard_cl_gen.errors import ArgumentError
from jacquard_cl_gen import items as _items
from jacquard_cl_gen.batching import GraspItem, WorkerBatch, collate, retain_freed_memory  # noqa: F401


#: Per-thread buffers for the moved pixels of the item being made (see GraspDataset._input)
_SCRATCH = _items.Scratch()


class GraspDataset(Dataset):
    """One task's split as a map-style PyTorch dataset.

    ``classes`` are the build's class names (label order), ``task_classes`` the labels of the
    classes this task holds (``docs/scenarios.md``: a class-incremental task's own category;
    every label in a build without a scenario).

    Parameters
    ----------
    path : str or Path
        Build folder or ``.h5`` file.
    task : str
        Task id (``jacquard_cl_gen.data.tasks(path)``).
    split : {"train", "val", "test"}
    augment : bool
        Apply the paper's augmentation (rotation ``k * 90°`` for ``k`` in ``rotations``,
        zoom ``z`` uniform in ``zoom_range``) to image, depth, mask and rectangles alike.
    size : int, optional
        Train at another resolution than the build's (``INTER_AREA`` resize, grasps scaled);
        :attr:`width_scale` scales with it (``size / 2`` for a build stored with ``S / 2``).
    seed : int
        Augmentation seed.
    rotations : sequence of int
        Allowed counter-clockwise quarter turns.
    zoom_range : (float, float)
        Zoom factors in ``(0, 1]``.
    depth_only : bool
        Input is the depth channel alone, ``(1, S, S)``.
    task_label : int
        Task label exposed as ``targets_task_labels`` (position of the task in the stream).
    cache : bool
        Keep the split's decoded arrays (image, depth, grasps at the build's size) in memory
        after the first read of each sample, so that gzip inflate is paid once per process
        instead of once per epoch; items are byte-identical to ``cache=False``. About
        ``S² · 7`` bytes per sample (a 416-scene split at 224 px ≈ 150 MB). Call
        :meth:`preload` before a ``DataLoader`` with workers: forked workers then share the
        filled cache instead of each filling its own (and losing it at the epoch's end).
    """

    def __init__(
        self,
        path,
        task: str,
        split: str,
        *,
        augment: bool = False,
        size: int | None = None,
        seed: int = 0,
        rotations: Sequence[int] = (0, 1, 2, 3),
        zoom_range: tuple[float, float] = (0.6, 1.0),
        depth_only: bool = False,
        task_label: int = 0,
        cache: bool = False,
    ):
        with _data.load(path, task, split) as split_data:
            self.path = split_data.path
            self.labels = split_data.labels.copy()
            self.sample_ids = list(split_data.sample_ids)
            self.classes = list(split_data.classes)
            self.task_classes = list(split_data.task_classes)
            source_size = split_data.image_size
            source_width_scale = split_data.width_scale
        self.task, self.split = task, split
        self.augment = bool(augment)
        self.size = int(size) if size is not None else source_size
        if self.size <= 0:
            raise ArgumentError(f"size must be positive, got {size}")
        self.source_size = source_size
        self.width_scale = source_width_scale * self.size / source_size
        self.seed = int(seed)
        self.rotations = tuple(int(k) for k in rotations)
        self.zoom_range = (float(zoom_range[0]), float(zoom_range[1]))
        _items.augmentation(self.seed, 0, "check", self.rotations, self.zoom_range)  # validates
        self.depth_only = bool(depth_only)
        self.task_label = int(task_label)
        self.epoch = 0
        self._split: _data.Split | None = None
        self._pid: int | None = None
        self.cache = bool(cache)
        self._cache: dict[int, tuple] = {}

    # -- Avalanche-style attributes -------------------------------------------------------------
    @staticmethod
    def collate_fn(batch):
        """:func:`collate` (Avalanche picks up a dataset's ``collate_fn`` field)."""
        return collate(batch)

    @property
    def targets(self) -> list[int]:
        """Class label of every sample (Avalanche's ``targets``)."""
        return [int(v) for v in self.labels]

    @property
    def targets_task_labels(self) -> list[int]:
        """Task label of every sample (Avalanche's ``targets_task_labels``)."""
        return [self.task_label] * len(self)

    # -- lazy file handle -----------------------------------------------------------------------
    def _reader(self) -> _data.Split:
        if self._split is None or self._pid != os.getpid():
            # a handle inherited through fork is not ours to use (or close): open our own
            self._split = _data.load(self.path, self.task, self.split)
            self._pid = os.getpid()
        return self._split

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_split"] = None
        state["_pid"] = None
        return state

    def preload(self) -> "GraspDataset":
        """Fill the cache with every sample now (``cache=True`` only); returns ``self``."""
        if self.cache:
            for index in range(len(self)):
                self._raw(index)
        return self

    def _raw(self, index: int) -> tuple:
        """(image, depth, grasps) of sample ``index`` as stored, from the cache when on."""
        if index in self._cache:
            return self._cache[index]
        reader = self._reader()
        raw = reader.read(index, mask=False)
        arrays = (raw.image, raw.depth, raw.grasps)
        if self.cache:
            for a in arrays:  # the cache is never handed out, only copies: keep it intact
                a.setflags(write=False)
            self._cache[index] = arrays
        return arrays

    def close(self) -> None:
        """Close this process's file handle (reopened on the next read)."""
        if self._split is not None and self._pid == os.getpid():
            self._split.close()
        self._split = None

    # -- items ----------------------------------------------------------------------------------
    def set_epoch(self, epoch: int) -> None:
        """Draw the augmentation of epoch ``epoch`` (call before iterating; workers are
        re-created with the dataset at each epoch unless ``persistent_workers=True``)."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.labels)

    def augmentation(self, index: int) -> tuple[int, float]:
        """``(k, zoom)`` applied to item ``index`` this epoch (``(0, 1.0)`` without augmentation)."""
        if not self.augment:
            return 0, 1.0
        key = f"{self.task}/{self.split}/{self.sample_ids[index]}"
        return _items.augmentation(self.seed, self.epoch, key, self.rotations, self.zoom_range)

    def sample(self, index: int, *, mask: bool = True) -> _data.Sample:
        """The numpy sample of item ``index`` after resizing and augmentation (``mask=False``:
        the mask, which items do not hold, is neither read nor moved)."""
        index = int(index)
        if index < 0:
            index += len(self)
        raw = self._stored(index, mask)
        k, zoom = self.augmentation(index)
        out = _items.transform_sample(raw, size=self.size, rotation=k, zoom=zoom)
        if (
            not mask and self.cache
        ):  # an array the transform passed through is the cache's own: copy it
            out = out._replace(
                **{
                    name: getattr(out, name).copy()
                    for name in ("image", "depth", "grasps")
                    if np.shares_memory(getattr(out, name), getattr(raw, name))
                }
            )
        return out

    def _stored(self, index: int, mask: bool) -> _data.Sample:
        """Sample ``index`` as stored (from the cache when on and no mask is asked for)."""
        if mask or not self.cache:
            return self._reader().read(index, mask=mask)
        image, depth, grasps = self._raw(index)
        return _data.Sample(
            image=image,
            depth=depth,
            mask=None,
            label=int(self.labels[index]),
            grasps=grasps,
            sample_id=self.sample_ids[index],
        )

    def __getitem__(self, index: int) -> dict:
        index = int(index) + (len(self) if int(index) < 0 else 0)
        side = (self.size, self.size)
        inputs = torch.from_numpy(np.empty((self._channels,) + side, dtype=np.float32))
        maps = torch.from_numpy(np.empty((4,) + side, dtype=np.float32))
        return self._item(index, inputs, maps)

    def __getitems__(self, indices: Sequence[int]) -> list[dict]:
        """The items of ``indices``, as a ``DataLoader`` fetches a batch: equal to
        ``[self[i] for i in indices]``, but each item's ``input`` and ``maps`` are consecutive
        views of one batch tensor, which :func:`collate` then hands on without copying."""
        return batch_items([(self, int(i) + (len(self) if int(i) < 0 else 0)) for i in indices])

    @property
    def _channels(self) -> int:
        return 1 if self.depth_only else 4

    def _input(self, index: int, out: np.ndarray) -> np.ndarray:
        """Write item ``index``'s network input into ``out``; return its moved grasp rows.

        The pixels of :meth:`sample` (``mask=False``), made in this thread's scratch buffers,
        which are still in the CPU's cache when the input is made from them (they are not
        handed out, so the next item may overwrite them); the values are the same.
        """
        raw = self._stored(index, mask=False)
        k, zoom = self.augmentation(index)
        moved, grasps = _items._move(
            {"image": raw.image, "depth": raw.depth}, raw.grasps, self.size, k, zoom, _SCRATCH
        )
        _items.network_input(moved["image"], moved["depth"], self.depth_only, out=out)
        return grasps

    def _item(self, index: int, inputs: torch.Tensor, maps: torch.Tensor) -> dict:
        """Item ``index``, its input and maps written into ``inputs`` and ``maps``."""
        from jacquard_cl_gen.grasp.maps import draw_maps

        grasps = self._input(index, inputs.numpy())
        draw_maps(grasps, self.size, self.width_scale, out=maps.numpy())
        return self._entry(index, grasps, inputs, maps)

    def _entry(
        self,
        index: int,
        grasps: np.ndarray,
        inputs: torch.Tensor,
        maps: torch.Tensor,
        label: torch.Tensor | None = None,
    ) -> dict:
        """The item dict of item ``index``, its moved rows, input and maps already made
        (``label``: its int64 label as a tensor, made here when None). A :class:`GraspItem`, so
        that a ``DataLoader`` without ``collate_fn`` batches it with :func:`collate`."""
        return GraspItem(
            {
                "input": inputs,
                "maps": maps,
                "label": torch.tensor(int(self.labels[index]), dtype=torch.int64)
                if label is None
                else label,
                "grasps": torch.from_numpy(grasps),
                "sample_id": self.sample_ids[index],
                "index": index,
            }
        )

    def __repr__(self) -> str:
        return (
            f"GraspDataset({str(self.path)!r}, {self.task!r}, {self.split!r}, n={len(self)}, "
            f"size={self.size}, augment={self.augment})"
        )


def batch_items(
    parts: Sequence[tuple[GraspDataset, int]], maps: np.ndarray | None = None
) -> list[dict]:
    """The items of ``(dataset, index)`` pairs, datasets of one size and input depth: their
    inputs, maps and labels are written into one ``(B, C, S, S)``, one ``(B, 4, S, S)`` and one
    ``(B,)`` tensor (which :func:`collate` hands on whole), every map drawn in one call.

    ``maps``: a ``(B, 4, S, S)`` float32 array (a view of a larger one, e.g.) to draw the maps
    into instead; the items' ``maps`` are then its slices."""
    if not parts:
        return []
    from jacquard_cl_gen.grasp import draw_map_batch

    first, count = parts[0][0], len(parts)
    side = (first.size, first.size)
    inputs = np.empty((count, first._channels) + side, dtype=np.float32)
    if maps is None:
        maps = np.empty((count, 4) + side, dtype=np.float32)
    grasps = [
        dataset._input(index, inputs[position]) for position, (dataset, index) in enumerate(parts)
    ]
    scales = [dataset.width_scale for dataset, _ in parts]
    # every map of the batch in one drawing: equal to drawing them one by one (tested)
    draw_map_batch(grasps, first.size, scales[0] if len(set(scales)) == 1 else scales, out=maps)
    inputs, maps = torch.from_numpy(inputs), torch.from_numpy(maps)
    labels = torch.tensor(
        [int(dataset.labels[index]) for dataset, index in parts], dtype=torch.int64
    )
    return [
        dataset._entry(index, rows, inputs[position], maps[position], labels[position])
        for position, ((dataset, index), rows) in enumerate(zip(parts, grasps))
    ]


class TaskData(NamedTuple):
    """One task of a continual stream: its id, its position in the order, and three datasets."""

    task_id: str
    position: int
    train: GraspDataset
    val: GraspDataset
    test: GraspDataset


def continual_stream(path, order=0, *, augment: bool = True, **dataset_kwargs) -> list[TaskData]:
    """The tasks of a build in a training order, each with train / val / test datasets.

    Parameters
    ----------
    path : str or Path
        Build folder or ``.h5`` file.
    order : int or sequence of str
        Index into the build's orders (``jacquard_cl_gen.data.orders``) or explicit task ids.
    augment : bool
        Augment the training sets (the paper does); validation and test sets never are.
    **dataset_kwargs
        Passed to every :class:`GraspDataset` (``size``, ``seed``, ``zoom_range``, ...).

    Returns
    -------
    list of TaskData
        In training order; ``targets_task_labels`` of each dataset is its position.
    """
    dataset_kwargs.pop("task_label", None)
    stream = []
    for position, task_id in enumerate(_data.resolve_order(path, order)[1]):

        def make(split, aug, _task=task_id, _pos=position):
            return GraspDataset(path, _task, split, augment=aug, task_label=_pos, **dataset_kwargs)

        stream.append(
            TaskData(
                task_id, position, make("train", augment), make("val", False), make("test", False)
            )
        )
    return stream


class JointDataset(ConcatDataset):
    """Every task's split in one dataset (offline / joint training), recipe order."""

    datasets: list[GraspDataset]
    collate_fn = staticmethod(collate)

    @property
    def targets(self) -> list[int]:
        return [t for d in self.datasets for t in d.targets]

    @property
    def targets_task_labels(self) -> list[int]:
        """Each part's own task labels (its position in the list for parts without them)."""
        return [
            int(t)
            for position, d in enumerate(self.datasets)
            for t in getattr(d, "targets_task_labels", [position] * len(d))
        ]

    def set_epoch(self, epoch: int) -> None:
        for dataset in self.datasets:
            if hasattr(dataset, "set_epoch"):  # e.g. subsets that forward it
                dataset.set_epoch(epoch)

    def __getitems__(self, indices: Sequence[int]) -> list[dict]:
        """Equal to ``[self[i] for i in indices]``; when every part is a :class:`GraspDataset`
        of one size and input depth, fetched as :meth:`GraspDataset.__getitems__` fetches."""
        shapes = {
            (d.size, d._channels) if isinstance(d, GraspDataset) else None for d in self.datasets
        }
        if len(shapes) != 1 or None in shapes:
            return [self[i] for i in indices]
        return batch_items(concat_parts(self, indices))


def concat_parts(concat: ConcatDataset, indices: Sequence[int]) -> list[tuple]:
    """``(part, index in the part)`` of each of ``indices`` of a ``ConcatDataset`` (negative
    indices count from the end, as ``concat[i]`` reads them)."""
    parts = []
    for index in indices:
        index = int(index) + (len(concat) if int(index) < 0 else 0)
        if not 0 <= index < len(concat):
            raise IndexError(f"index {index} out of range for {len(concat)} samples")
        part = bisect.bisect_right(concat.cumulative_sizes, index)
        parts.append(
            (concat.datasets[part], index - (concat.cumulative_sizes[part - 1] if part else 0))
        )
    return parts


def joint_dataset(path, split: str, **dataset_kwargs) -> JointDataset:
    """All tasks' ``split`` concatenated; each part's task label is its recipe position."""
    dataset_kwargs.pop("task_label", None)
    return JointDataset(
        [
            GraspDataset(path, task_id, split, task_label=position, **dataset_kwargs)
            for position, task_id in enumerate(_data.tasks(path))
        ]
    )
