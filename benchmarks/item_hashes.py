"""Fingerprint of everything the loaders return for a build: run it before and after a change.

Not a timing: one sha256 per (task, split) over every :func:`jacquard_cl_gen.load` sample (image,
depth, mask, label, grasps, sample id) and every ``GraspDataset`` item (plain and augmented),
and one sha256 over all of them. A refactor of the readers must leave every line unchanged::

    python benchmarks/item_hashes.py BUILD > before.txt   # on the old code
    python benchmarks/item_hashes.py BUILD > after.txt    # on the new code
    diff before.txt after.txt
"""

import hashlib
import sys

import numpy as np


def _update(digest, value) -> None:
    if isinstance(value, str):
        digest.update(value.encode("utf-8"))
    elif value is None:
        digest.update(b"\0none")
    else:
        array = np.ascontiguousarray(np.asarray(value))
        digest.update(f"{array.dtype.str}{array.shape}".encode())
        digest.update(array.tobytes())


def item_hashes(build) -> dict:
    """``{"load T0/train": hex, "torch T0/train": hex, "torch-augmented T0/train": hex, ...}``."""
    import torch
    import jacquard_cl_gen as jcl
    from jacquard_cl_gen.torch_data import GraspDataset

    out = {}
    for task in jcl.tasks(build):
        for split in ("train", "val", "test"):
            digest = hashlib.sha256()
            with jcl.load(build, task, split) as data:
                for sample in data:
                    for value in sample:
                        _update(digest, value)
                _update(digest, data.labels)
                _update(digest, str(data.classes))
                for rows in data.all_grasps():
                    _update(digest, rows)
            out[f"load {task}/{split}"] = digest.hexdigest()
            for name, options in (("torch", {}), ("torch-augmented", {"augment": True, "seed": 3})):
                digest = hashlib.sha256()
                dataset = GraspDataset(build, task, split, **options)
                for n in range(len(dataset)):
                    for key, value in sorted(dataset[n].items()):
                        _update(digest, key)
                        _update(digest, value.numpy() if isinstance(value, torch.Tensor) else value)
                out[f"{name} {task}/{split}"] = digest.hexdigest()
    out["all"] = hashlib.sha256("".join(out.values()).encode()).hexdigest()
    return out


if __name__ == "__main__":
    for key, value in item_hashes(sys.argv[1]).items():
        print(f"{key:<28} {value}")
