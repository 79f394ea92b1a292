"""An Avalanche benchmark of a build: train / valid / test streams in a training order.

Each experience is one task of the order; its dataset is an :class:`GraspAvalancheDataset`
over a :class:`jacquard_cl_gen.torch_data.GraspDataset` (the same items, augmentation and maps as
``jcl-gen train``), whose items are the ``(x, y, task label)`` triples every stock Avalanche
strategy unpacks (``x, y, t = batch``: DER, ER_ACE, MIR, MAS, GEM)::

    input        float32 (C, S, S)      depth, R, G, B (data.network_input)
    target       float32 (2 + 4·S·S,)   class label, the sample's index in its split, then the
                                        four maps flattened (quality, cos 2φ, sin 2φ, width / W):
                                        a GraspTarget, see packing.py
    task label   int64   ()             appended by Avalanche: the position in the order in a
                                        stream with task labels, 0 without

Why one flat target: Avalanche 0.6 moves every element of a mini-batch with ``.to(device)``
(a dict fails) and hands ``batch[1]`` alone to the criterion (the strategy's, and EWC's and
AGEM's own passes), so the maps, the class label and the index by which the evaluation places
each prediction travel as one tensor. All elements have fixed shapes, so Avalanche's plain
``DataLoader`` (no task labels, no ``collate_fn``) batches them with PyTorch's default collate
as well as its own loaders do with ours.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import torch
from torch.utils.data import ConcatDataset, Dataset, default_collate
from torch.utils.data._utils.collate import default_collate_fn_map

from avalanche.benchmarks.scenarios.dataset_scenario import benchmark_from_datasets
from avalanche.benchmarks.utils import data_loader as _avalanche_loaders
from avalanche.benchmarks.utils.classification_dataset import (
    TaskAwareSupervisedClassificationDataset,
)
from avalanche.benchmarks.utils.data_attribute import DataAttribute
from avalanche.benchmarks.utils.flat_data import FlatData

from .. import data as _data
from ..batching import tiled_base
from ..torch_data import GraspDataset, batch_items, concat_parts, continual_stream
from .packing import HEAD, empty_targets
from .scenario import stream_task_labels, with_classes, with_stream_task_labels

#: Avalanche stream names (``benchmark.train_stream``, ``.valid_stream``, ``.test_stream``) by split
STREAMS = {"train": "train", "valid": "val", "test": "test"}


@dataclass(frozen=True)
class GraspBenchmarkInfo:
    """What the plugins need to know of a benchmark (``benchmark.grasp_info``).

    Attributes
    ----------
    build : Path
        The build's ``.h5`` file.
    order : tuple of str
        Task ids in training order (experience ``i`` of every stream is ``order[i]``).
    task_labels : bool
        Whether the training stream's experiences carry task labels (``exp.task_labels``) and
        its items their position.
    test_task_labels : bool
        The same for the validation and test streams.
    size : int
        Network input size ``S`` (pixels).
    source_size : int
        The build's ``image_size``.
    width_scale : float
        ``W`` at ``S``: width map value 1 = an opening of ``W`` pixels.
    classes : tuple of str
        Class names; ``n_classes`` of the model's class head is their number.
    augment, seed : bool, int
        The training streams' augmentation and its seed.
    task_classes : tuple of tuple of int
        The class labels of each task of the order (experience ``i``'s
        ``classes_in_this_experience``): the build's scenario record, every label without one.
    scenario : dict or None
        The build's scenario record (``jacquard_cl_gen.data.scenario``), None without one.
    """

    build: Path
    order: tuple
    task_labels: bool
    size: int
    source_size: int
    width_scale: float
    classes: tuple
    augment: bool
    seed: int
    test_task_labels: bool = False
    task_classes: tuple = ()
    scenario: Optional[dict] = None

    @property
    def n_classes(self) -> int:
        return len(self.classes)

    @property
    def class_head(self) -> str:
        """The build's class head (``all``, ``seen`` or ``per-task``; ``all`` without a
        scenario): over which classes its class accuracy is scored."""
        return "all" if self.scenario is None else self.scenario["class_head"]


class _EpochClock:
    """The epoch whose augmentation the training items draw (set by ``GraspPlugin``)."""

    def __init__(self):
        self.epoch = 0


class GraspItems(Dataset):
    """A :class:`GraspDataset` whose items are ``(input, target)`` pairs (the packed target).

    The maps are drawn straight into the target tensor (no copy); ``dataset``'s
    epoch follows ``clock`` so that the augmentation is the one of the strategy's epoch.
    """

    def __init__(self, dataset: GraspDataset, clock: _EpochClock):
        self.dataset = dataset
        self.clock = clock

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, index: int) -> tuple:
        return self.items([index])[0]

    def items(self, indices: Sequence[int]) -> list:
        """The tuples of ``indices``, fetched as ``GraspDataset.__getitems__`` fetches a batch."""
        return _grasp_tuples([(self, int(i)) for i in indices])


class GraspTuple(tuple):
    """An item ``(input, target[, task label, ...])`` of a batch fetch: a plain tuple that
    torch's ``default_collate`` batches without copying the batch tensors the fetch wrote.

    The inputs and targets of one fetch are consecutive slices of one ``(B, C, S, S)`` and one
    ``(B, 2 + 4·S·S)`` tensor, which the collate hands on whole; any other column is collated
    as torch does. The batch is the list ``default_collate`` gives for tuples, equal to it.
    """

    __slots__ = ()


def _collate_tuples(batch, *, collate_fn_map=None) -> list:
    columns = []
    for column in zip(*batch):
        whole = tiled_base(column) if isinstance(column[0], torch.Tensor) else None
        columns.append(default_collate(list(column)) if whole is None else whole)
    return columns


# torch >= 2.0 dispatches default_collate on the item's exact type through this table (as for
# jacquard_cl_gen.batching.GraspItem); no other type is touched
default_collate_fn_map.setdefault(GraspTuple, _collate_tuples)


def _grasp_tuples(leaves: Sequence[tuple]) -> list:
    """``(input, target)`` of ``(GraspItems, index)`` pairs of one size and input depth, fetched
    as one batch: one map drawing, straight into the rows of one target tensor."""
    if not leaves:
        return []
    for items, _ in leaves:
        items.dataset.epoch = items.clock.epoch
    count, side = len(leaves), leaves[0][0].dataset.size
    target = empty_targets(count, side)
    maps = target.numpy()[:, HEAD:]
    maps.shape = (count, 4, side, side)  # a view (raises rather than copy)
    entries = batch_items([(items.dataset, index) for items, index in leaves], maps=maps)
    head = target.numpy()[:, :HEAD]
    head[:, 0] = [items.dataset.labels[index] for items, index in leaves]
    head[:, 1] = [entry["index"] for entry in entries]
    return [(entry["input"], target[position]) for position, entry in enumerate(entries)]


def _fetch(pairs: Sequence[tuple]) -> list | None:
    """The items of ``(GraspAvalancheDataset, index)`` pairs as one batch fetch (equal to
    ``[dataset[index] ...]``), or None where one is not a plain :class:`GraspItems` item or the
    items differ in size or input depth."""
    leaves = []
    for dataset, index in pairs:
        leaf = _leaf(dataset._flat_data, index)
        if leaf is None:
            return None
        leaves.append(leaf)
    if len({(items.dataset.size, items.dataset._channels) for items, _ in leaves}) > 1:
        return None
    out = []
    for (dataset, index), item in zip(pairs, _grasp_tuples(leaves)):
        extras = tuple(da[index] for da in dataset._data_attributes.values() if da.use_in_getitem)
        out.append(GraspTuple(item + extras))
    return out


class GraspAvalancheDataset(TaskAwareSupervisedClassificationDataset):
    """An Avalanche dataset (with ``targets``, ``targets_task_labels`` and ``task_set``, as the
    classification benchmarks' datasets that stock strategies expect: LwF reads ``task_set``)
    that fetches a batch of :class:`GraspItems` at once.

    ``DataLoader`` calls ``__getitems__`` for a batch: the indices are resolved through the
    concatenations and subsets Avalanche made (replay buffers, ``concat``, ``subset``; the
    class survives them) to the :class:`GraspItems` below, whose maps are then drawn per
    batch. The items are those of ``[self[i] for i in indices]`` (tested), which is what any
    other case (transform groups, foreign datasets) falls back to.
    """

    def __getitems__(self, indices: Sequence[int]) -> list:
        pairs = [(self, int(i) + (len(self) if int(i) < 0 else 0)) for i in indices]
        items = _fetch(pairs)
        return [self[i] for _, i in pairs] if items is None else items


def _leaf(flat, index: int):
    """``(GraspItems, its index)`` behind item ``index`` of a FlatData tree, or None where a
    transform would apply or the leaf is another dataset."""
    while True:
        groups = [
            getattr(flat, name, None) for name in ("_transform_groups", "_frozen_transform_groups")
        ]
        if any(
            g is not None and any(t is not None for t in g.transform_groups.values())
            for g in groups
        ):
            return None
        if not isinstance(flat, FlatData):
            return (flat, index) if isinstance(flat, GraspItems) else None
        if index >= len(flat):
            raise IndexError(f"index {index} out of range for {len(flat)} samples")
        if flat._indices is not None:
            index = flat._indices[index]
        part = 0 if len(flat._datasets) == 1 else bisect.bisect_right(flat._cumulative_sizes, index)
        if part:
            index -= flat._cumulative_sizes[part - 1]
        flat, index = flat._datasets[part], int(index)


class _BatchedConcat(ConcatDataset):
    """torch's ``ConcatDataset``, through which Avalanche's own loaders fetch, with a
    ``__getitems__``: a batch of :class:`GraspAvalancheDataset` parts (the experience, a replay
    buffer) is fetched at once, one map drawing for all; any other part is read item by item.
    Equal to ``[self[i] for i in indices]`` (tested)."""

    def __getitems__(self, indices: Sequence[int]) -> list:
        pairs = concat_parts(self, indices)
        items = (
            _fetch(pairs) if all(isinstance(d, GraspAvalancheDataset) for d, _ in pairs) else None
        )
        return [dataset[index] for dataset, index in pairs] if items is None else items


def batched_loader(loader):
    """Make an Avalanche loader fetch batches as ``GraspDataset`` does; returns ``loader``.

    Avalanche's task-balanced, replay and evaluation loaders (every
    ``MultiDatasetDataLoader``) read their datasets through a plain ``ConcatDataset``, so a
    ``DataLoader`` fetches them item by item and every item's maps are drawn alone (about
    half the batched speed at 224 px). This swaps, on this loader only, the concatenation for
    :class:`_BatchedConcat`; the batches are the same. Any other loader (a plain
    ``DataLoader``, which already calls our ``__getitems__``) is returned untouched.
    :class:`~jacquard_cl_gen.avalanche.GraspPlugin` applies it to the strategy's loaders.
    """
    if isinstance(
        loader, _avalanche_loaders.MultiDatasetDataLoader
    ) and "_make_pytorch_loader" not in vars(loader):

        def make_pytorch_loader(datasets, batch_sampler):
            return _avalanche_loaders._make_data_loader_with_batched_sampler(
                _BatchedConcat(datasets),
                batch_sampler=batch_sampler,
                data_loader_args=loader.loader_kwargs,
            )

        loader._make_pytorch_loader = make_pytorch_loader
    return loader


def _experience_dataset(
    dataset: GraspDataset, clock: _EpochClock, task_label: int
) -> GraspAvalancheDataset:
    return GraspAvalancheDataset(
        [GraspItems(dataset, clock)],
        data_attributes=[
            DataAttribute(dataset.targets, "targets"),
            DataAttribute([task_label] * len(dataset), "targets_task_labels", use_in_getitem=True),
        ],
    )


def grasp_benchmark(
    build,
    order=0,
    *,
    task_labels: bool | None = None,
    size: int | None = None,
    augment: bool = True,
    seed: int = 0,
    **dataset_kwargs,
):
    """An Avalanche benchmark of a build, one experience per task of a training order, set up
    as the build's scenario says (``docs/scenarios.md``).

    Parameters
    ----------
    build : str or Path
        Build folder or ``.h5`` file.
    order : int or sequence of str
        Index into the build's stored orders (``jacquard_cl_gen.data.orders``; 0 = the
        recipe's first) or explicit task ids.
    task_labels : bool, optional
        None (the default): as the build's scenario says, for the training stream
        (``scenario.task_labels.train``) and for the validation and test streams (``.test``);
        no task labels without a scenario (the paper's domain-incremental setting). In a stream
        with task labels experience ``i`` has ``task_label = i`` and ``task_labels = [i]``
        (Avalanche then trains with its task-balanced loader and task-aware forward) and its
        items carry ``i``; without, items carry 0 and experiences have no ``task_labels``.
        True on a build without a scenario gives every stream task labels; on a scenario
        build an explicit value must agree with the scenario (else ``ArgumentError``).
    size : int, optional
        Network input size (default the build's ``image_size``).
    augment : bool
        The paper's augmentation on the training stream (validation and test never are).
    seed : int
        Augmentation seed (the same draws as ``GraspDataset(seed=...)``).
    **dataset_kwargs
        Passed to every ``GraspDataset`` (``rotations``, ``zoom_range``, ``depth_only``, ``cache``).

    Returns
    -------
    avalanche.benchmarks.CLScenario
        With ``train_stream``, ``valid_stream`` and ``test_stream`` (experience ``i`` = task
        ``order[i]`` in each, with ``classes_in_this_experience`` = that task's classes and
        ``previous_classes``, ``classes_seen_so_far``, ``future_classes``) and ``grasp_info``
        (:class:`GraspBenchmarkInfo`).

    Raises
    ------
    ArgumentError
        ``task_labels`` contradicting the build's scenario, in one line.
    """
    scenario = _data.scenario(build)
    labelled = stream_task_labels(_data.build_file(build), scenario, task_labels)
    stream = continual_stream(build, order, augment=augment, size=size, seed=seed, **dataset_kwargs)
    clock = _EpochClock()
    streams = {
        name: [
            _experience_dataset(getattr(t, split), clock, t.position if labelled[name] else 0)
            for t in stream
        ]
        for name, split in STREAMS.items()
    }
    task_classes = tuple(tuple(t.train.task_classes) for t in stream)
    benchmark = with_stream_task_labels(benchmark_from_datasets(**streams), labelled)
    benchmark = with_classes(benchmark, task_classes)
    first = stream[0].train
    benchmark.grasp_info = GraspBenchmarkInfo(
        build=_data.build_file(build),
        order=tuple(t.task_id for t in stream),
        task_labels=labelled["train"],
        size=first.size,
        source_size=first.source_size,
        width_scale=first.width_scale,
        classes=tuple(first.classes),
        augment=bool(augment),
        seed=int(seed),
        test_task_labels=labelled["test"],
        task_classes=task_classes,
        scenario=scenario,
    )
    benchmark._grasp_clock = clock
    return benchmark
