"""Batches of the PyTorch datasets: ``collate``, a worker's hand-over, the batches' memory.

What a ``DataLoader`` does with :class:`jacquard_cl_gen.torch_data.GraspDataset` items once they are
made: :func:`collate` (re-exported by :mod:`jacquard_cl_gen.torch_data`) hands on the batch tensors a
batch fetch wrote, :class:`WorkerBatch` carries a worker's batch to the main process, and
:func:`retain_freed_memory` lets each batch reuse the memory of the ones before it. Imports torch.
"""

from __future__ import annotations

import os
from typing import Sequence

import numpy as np
import torch
from torch.utils.data import get_worker_info

from .errors import ArgumentError


def collate(batch: Sequence[dict]) -> dict:
    """Batch items of :class:`GraspDataset`.

    ``input`` ``(B, C, S, S)``, ``maps`` ``(B, 4, S, S)``, ``label`` ``(B,)`` and ``index``
    ``(B,)`` are stacked; ``grasps`` (different ``M`` per image) and ``sample_id`` stay lists.
    Other keys (e.g. Avalanche's ``targets_task_labels``) are stacked when tensors or numbers,
    else kept as lists.

    In a DataLoader worker the dict is a :class:`WorkerBatch`, which reaches the main process
    as a plain dict with the same keys, types and bytes, its small tensors sent by value
    instead of one shared-memory segment each.
    """
    if not batch:
        raise ArgumentError("cannot collate an empty batch")
    out = WorkerBatch() if get_worker_info() is not None else {}
    for key in batch[0]:
        values = [item[key] for item in batch]
        if key in ("grasps", "sample_id"):
            out[key] = values
        elif isinstance(values[0], torch.Tensor) and all(
            v.shape == values[0].shape for v in values
        ):
            whole = tiled_base(values)
            out[key] = torch.stack(values) if whole is None else whole
        elif isinstance(values[0], (int, np.integer)):
            out[key] = torch.tensor([int(v) for v in values], dtype=torch.int64)
        else:
            out[key] = values
    return out


class GraspItem(dict):
    """One item of a :class:`~jacquard_cl_gen.torch_data.GraspDataset`: a plain dict (the same keys,
    tensors and bytes) that torch's ``default_collate`` batches with :func:`collate`.

    ``DataLoader(dataset, batch_size=8)`` without ``collate_fn`` therefore gives the batches
    of ``collate_fn=collate``: torch's own stacking fails on ``grasps``, whose row count
    differs from image to image.
    """

    __slots__ = ()


def _collate_items(batch, *, collate_fn_map=None) -> dict:
    return collate(batch)


def _register_default_collate() -> None:
    """Teach ``torch.utils.data.default_collate`` the :class:`GraspItem` type (torch >= 2.0
    dispatches on the item's exact type through this table; other types are untouched)."""
    try:
        from torch.utils.data._utils.collate import default_collate_fn_map
    except ImportError:  # a torch without the table: collate_fn=collate is still needed
        return
    default_collate_fn_map.setdefault(GraspItem, _collate_items)


_register_default_collate()


#: Largest tensor (bytes) that :class:`WorkerBatch` sends by value: one batch's grasp rows,
#: labels and indices are a few kB, a shared-memory segment costs ~0.45 ms apiece.
BY_VALUE_BYTES = 1 << 16
_NUMPY_DTYPES = {
    torch.bool,
    torch.uint8,
    torch.int8,
    torch.int16,
    torch.int32,
    torch.int64,
    torch.float16,
    torch.float32,
    torch.float64,
    torch.complex64,
    torch.complex128,
}


class WorkerBatch(dict):
    """A batch as :func:`collate` makes it in a DataLoader worker; unpickled, a plain dict.

    A worker hands each batch to the main process through a queue, where torch moves every
    tensor's storage into its own shared-memory segment and passes its file descriptor over a
    socket: about 0.45 ms per tensor here, 3.5–4 ms for a batch of 8 with its 8 grasp-row
    tensors, label and index (a quarter of a worker's time per batch). This dict pickles its
    small contiguous CPU tensors (at most :data:`BY_VALUE_BYTES`, alone or in a list) by value,
    as numpy arrays, and rebuilds them with ``torch.from_numpy``: the main process gets the same
    keys in the same order, plain lists, and tensors of the same dtype, shape, strides and
    bytes. ``input`` and ``maps`` still go through shared memory.
    """

    def __reduce__(self):
        entries = []
        for key, value in self.items():
            if _by_value(value):
                entries.append((key, "tensor", value.numpy()))
            elif isinstance(value, list) and value and all(_by_value(v) for v in value):
                entries.append((key, "tensors", [v.numpy() for v in value]))
            else:
                entries.append((key, None, value))
        return _unpickle_batch, (entries,)


def _by_value(value) -> bool:
    # plain dense tensors numpy can hold, contiguous (numpy pickles a strided view's values, not
    # its strides); anything else goes the usual way
    return (
        isinstance(value, torch.Tensor)
        and value.device.type == "cpu"
        and value.layout == torch.strided
        and value.dtype in _NUMPY_DTYPES
        and not value.requires_grad
        and not value.is_conj()
        and not value.is_neg()
        and value.is_contiguous()
        and value.numel() * value.element_size() <= BY_VALUE_BYTES
    )


def _unpickle_batch(entries) -> dict:
    """The plain dict a :class:`WorkerBatch` was."""
    out = {}
    for key, kind, value in entries:
        out[key] = (
            torch.from_numpy(value)
            if kind == "tensor"
            else [torch.from_numpy(v) for v in value]
            if kind == "tensors"
            else value
        )
    return out


def tiled_base(values: Sequence[torch.Tensor]) -> torch.Tensor | None:
    """The tensor ``torch.stack(values)`` would equal when ``values`` are its consecutive whole
    slices ``base[0], base[1], ...`` (as :meth:`GraspDataset.__getitems__` makes them), else None.
    Returning it instead of a stacked copy is exact: the slices are its memory."""
    base = values[0]._base
    if (
        base is None
        or base.shape[0] != len(values)
        or base.shape[1:] != values[0].shape
        or not base.is_contiguous()
    ):
        return None
    step = values[0].numel()
    for position, value in enumerate(values):
        if (
            value._base is not base
            or value.storage_offset() != base.storage_offset() + position * step
            or not value.is_contiguous()
        ):
            return None
    return base


def retain_freed_memory(threshold: int = 32 << 20) -> bool:
    """Let a training process reuse the memory of finished batches instead of faulting in new
    pages for every one (glibc's ``malloc`` only; opt-in, process-wide).

    Every batch is a fresh ``(B, C, S, S)`` and ``(B, 4, S, S)`` tensor (6.4 MB each at 224 px,
    batch 8). With glibc's defaults such blocks are mapped from the system and handed back when
    freed, or trimmed off the heap, so each new batch touches fresh pages: one page fault per
    4 kB, about a third of the time of a cached batch on the development machine. This sets
    ``M_MMAP_THRESHOLD`` to ``threshold`` (32 MiB, glibc's largest) and ``M_TRIM_THRESHOLD``
    to 1 GiB: blocks up to 32 MiB come from the heap and freed ones stay there for the next
    batch. The values the dataset returns do not change; the process keeps up to 1 GiB of
    freed heap instead of returning it to the system. ``jcl-gen train`` calls it; forked
    DataLoader workers inherit it.

    Returns
    -------
    bool
        True when set; False where the C library is not glibc (nothing is changed).
    """
    import ctypes

    try:
        if not os.confstr("CS_GNU_LIBC_VERSION").startswith("glibc"):
            return False
    except (AttributeError, ValueError, OSError):  # not a glibc system
        return False
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3  # <malloc.h>
    return bool(libc.mallopt(m_mmap_threshold, int(threshold))) and bool(
        libc.mallopt(m_trim_threshold, 1 << 30)
    )
