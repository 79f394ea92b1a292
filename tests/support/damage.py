"""Editing a copy of a build the way an attacker or a bad disk would, and resealing its manifest
with the tool's own functions (so that only the layout rules can catch the edit)."""

import json
import shutil
from pathlib import Path

import h5py
import numpy as np

from jacquard_cl_gen import buildfile
from jacquard_cl_gen.builder import croissant, manifest


def copy_build(tiny_build, tmp_path, name="build") -> Path:
    """A private copy of the tiny build folder; returns its ``.h5``."""
    out = tmp_path / name
    shutil.copytree(tiny_build.h5_path.parent, out)
    return out / tiny_build.h5_path.name


def task_ids(h5):
    return json.loads(h5["tasks"].attrs["task_ids"])


def replace_everywhere(h5, split, name, make):
    """Delete ``split``'s dataset ``name`` in every task and hard-link one new dataset made by
    ``make(group, name)`` (in the first task) into all of them, as the writer shares arrays."""
    ids = task_ids(h5)
    for task in ids:
        del h5[f"tasks/{task}/{split}/{name}"]
    made = make(h5[f"tasks/{ids[0]}/{split}"], name)
    for task in ids[1:]:
        h5[f"tasks/{task}/{split}/{name}"] = made
    return made


def reseal(h5_path, statistics=True) -> None:
    """Make the manifest, ``selection.csv`` and ``croissant.json`` agree with the edited file again,
    with the functions the build uses (``hash_dataset``, ``object_records``, ``add_derived``).

    ``statistics=False``: record whole-array hashes only, without the per-sample digests and
    min/max/mean (a NaN there could not be written, and ``verify`` would see it)."""
    h5_path = Path(h5_path)
    path = h5_path.with_name(manifest.MANIFEST_NAME)
    data = json.loads(path.read_text())
    with h5py.File(h5_path, "r") as handle:
        arrays = {}
        for name, record in data["arrays"].items():
            offsets = None
            if name.endswith("/" + buildfile.GRASPS):
                offsets = handle[name.rsplit("/", 1)[0] + "/" + buildfile.GRASP_OFFSETS][()]
            fresh = manifest.hash_dataset(
                handle[name], offsets, per_sample=statistics and "samples" in record
            )
            if "links" in record:
                fresh["links"] = record["links"]
            arrays[name] = fresh
        data["arrays"] = arrays
        data["objects"] = manifest.object_records(handle)
    data["outputs"] = {h5_path.name: manifest.file_record(h5_path)}
    for name, content in croissant.add_derived(data, h5_path.name).items():
        (h5_path.parent / name).write_bytes(content)
    path.write_text(manifest.dumps(data))


def write_in_place(h5, path, change):
    """``h5[path][...] = change(h5[path][()])`` (same dtype and shape)."""
    values = h5[path][()]
    h5[path][...] = change(np.array(values))


def empty_split(h5, split) -> None:
    """Every task's ``split`` holds no sample, with a valid layout (a recipe's ``val: 0``)."""
    for task in task_ids(h5):
        group = h5[f"tasks/{task}/{split}"]
        for name in list(group):
            shape, dtype = group[name].shape, group[name].dtype
            del group[name]
            if name == buildfile.GRASP_OFFSETS:
                group.create_dataset(name, data=np.zeros(1, np.int64))
            else:
                group.create_dataset(name, shape=(0,) + shape[1:], dtype=dtype)
