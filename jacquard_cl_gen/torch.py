"""The old import path of the PyTorch datasets (0.2.0's ``jacquard_cl_gen.torch``), kept so that
existing scripts still run; importing it warns.

The datasets live in :mod:`jacquard_cl_gen.torch_data`: a module named ``torch`` inside the
package shadowed the library's own name for anyone reading or importing relatively. ``from
jacquard_cl_gen.torch import GraspDataset, collate, continual_stream`` still works and gives the
same objects.
"""

import warnings

from .torch_data import (
    GraspDataset,
    GraspItem,
    JointDataset,
    TaskData,
    WorkerBatch,
    batch_items,
    collate,
    concat_parts,
    continual_stream,
    joint_dataset,
    retain_freed_memory,
)

__all__ = [
    "GraspDataset",
    "GraspItem",
    "JointDataset",
    "TaskData",
    "WorkerBatch",
    "batch_items",
    "collate",
    "concat_parts",
    "continual_stream",
    "joint_dataset",
    "retain_freed_memory",
]

warnings.warn(
    "the module jacquard_cl_gen.torch is deprecated: import from jacquard_cl_gen.torch_data "
    "instead (e.g. 'from jacquard_cl_gen.torch_data import GraspDataset, collate')",
    FutureWarning,
    stacklevel=2,
)
