"""Reading a build safely: the layout check, reads that fail in one line, ``jcl-gen info``.

``info`` and ``preview`` call :func:`check_layout` on the open file before reading anything, so
that a build missing a task, a split or a dataset (or holding one of the wrong shape) is one line
naming the object, and read the arrays through :func:`read_array`, so that a chunk that does not
decompress is one line naming the dataset and the index.
"""
import json

import h5py
import numpy as np

from . import store
from .store import (GRASP_OFFSETS, GRASPS, LABEL, MASK, DEPTH, RGB, SAMPLE_ID, TASK_IDS_ATTR,
                    find_build, open_build, read_root_attrs, read_task_ids, split_group, task_group)
from ..errors import VerifyError
from ..recipe.ops import summarize_ops


def damaged(handle, what: str) -> VerifyError:
    """The one-line error for a build file that lacks or cannot read ``what``."""
    return VerifyError(f"{handle.filename}: {what} (damaged or incomplete build; "
                       "`jcl-gen verify` lists every difference)")


#: shape after the first axis of each per-split array, for image side S
_TRAILING_SHAPES = {RGB: lambda s: (s, s, 3), DEPTH: lambda s: (s, s), MASK: lambda s: (s, s),
                    LABEL: lambda s: (), SAMPLE_ID: lambda s: (), GRASPS: lambda s: (5,),
                    GRASP_OFFSETS: lambda s: ()}


def check_layout(handle) -> list:
    """Check the layout of an open build (names and shapes only, no data read); return the task ids.

    ``image_size`` must be a side in pixels; every task listed in ``/tasks`` must have its group
    with ``description`` and ``ops`` and every split with every array of :data:`store.ARRAYS` in its
    shape (``rgb (N,S,S,3)``, ``grasps (M,5)``...), and the arrays of a split must agree on the
    number of samples.

    Raises
    ------
    VerifyError
        ``"<file>: /tasks/T3 missing (damaged or incomplete build; ...)"``, naming the first
        missing group, dataset or attribute, or the first split whose arrays disagree.
    """
    for name in ("image_size", "classes", "orders"):   # what the readers use
        if name not in handle.attrs:
            raise damaged(handle, f"root attribute {name!r} missing")
    size = handle.attrs["image_size"]
    if not (isinstance(size, (int, np.integer)) and 1 <= size <= 1 << 16):
        raise damaged(handle, f"root attribute 'image_size' is {size!r}, not an image side in pixels")
    size = int(size)
    if not isinstance(handle.get("tasks"), h5py.Group):
        raise damaged(handle, "group /tasks missing")
    try:
        task_ids = read_task_ids(handle)
    except (TypeError, ValueError):
        raise damaged(handle, f"/tasks attribute {TASK_IDS_ATTR!r} is not a JSON list") from None
    if not task_ids:
        raise damaged(handle, "no task under /tasks")
    for task_id in task_ids:
        group = handle.get(task_group(task_id))
        if not isinstance(group, h5py.Group):
            raise damaged(handle, f"{task_group(task_id)} missing")
        if "description" not in group.attrs or "ops" not in group.attrs:
            raise damaged(handle, f"{task_group(task_id)} lacks its description or ops attribute")
        for split in store.SPLITS:
            path = split_group(task_id, split)
            split_node = handle.get(path)
            if not isinstance(split_node, h5py.Group):
                raise damaged(handle, f"{path} missing")
            counts = {}
            for name in store.ARRAYS:
                dataset = split_node.get(name)
                if not isinstance(dataset, h5py.Dataset):
                    raise damaged(handle, f"{path}/{name} missing")
                tail = _TRAILING_SHAPES[name](size)
                if len(dataset.shape) != 1 + len(tail) or tuple(dataset.shape[1:]) != tail:
                    raise damaged(handle, f"{path}/{name} has shape {dataset.shape}, expected "
                                          f"(n, {', '.join(map(str, tail))})".replace(", )", ")"))
                if name != GRASPS:   # (M, 5): M grasps, not samples
                    counts[name] = dataset.shape[0] - (name == GRASP_OFFSETS)
            if len(set(counts.values())) != 1:
                shown = ", ".join(f"{k} {v}" for k, v in counts.items())
                raise damaged(handle, f"{path}: arrays disagree on the number of samples ({shown})")
    return task_ids


def read_array(dataset, index=()):
    """``dataset[index]``, with a read failure (a corrupt chunk) as a one-line :class:`VerifyError`."""
    try:
        return dataset[index]
    except (OSError, ValueError) as exc:
        where = "" if index == () else f" at {index!r}"
        reason = str(exc).split("(", 1)[-1].rstrip(")") if "(" in str(exc) else str(exc)
        raise VerifyError(f"{dataset.file.filename}: cannot read {dataset.name}{where}: {reason} "
                          "(corrupt chunk? `jcl-gen verify` checks every array)") from None


def describe(target) -> dict:
    """Everything ``jcl-gen info`` shows, from the file's attributes and its ``manifest.json``.

    Returns
    -------
    dict
        ``path``, ``bytes``, ``attrs`` (decoded root attributes), ``tasks``
        (``[{id, description, ops}]`` in recipe order), ``counts``
        (``{split: {"samples", "grasps"}}``), ``libraries`` (from the manifest, if any).
    """
    path = find_build(target)
    with open_build(path) as handle:
        task_ids = check_layout(handle)
        try:
            attrs = read_root_attrs(handle)
        except (TypeError, ValueError):
            raise damaged(handle, "root attribute 'classes' or 'orders' is not JSON") from None
        tasks = []
        for t in task_ids:
            group_attrs = handle[task_group(t)].attrs
            try:
                ops = json.loads(group_attrs["ops"])
            except (TypeError, ValueError):
                raise damaged(handle, f"{task_group(t)} attribute 'ops' is not JSON") from None
            tasks.append({"id": t, "description": str(group_attrs["description"]), "ops": ops})
        counts = {}
        for split in store.SPLITS:
            group = handle[split_group(task_ids[0], split)]
            counts[split] = {"samples": int(group[LABEL].shape[0]), "grasps": int(group[GRASPS].shape[0])}
    libraries = {}
    manifest = path.with_name("manifest.json")
    if manifest.is_file():
        try:
            libraries = json.loads(manifest.read_text(encoding="utf-8")).get("libraries", {})
        except ValueError:
            libraries = {}
    return {"path": str(path), "bytes": path.stat().st_size, "attrs": attrs, "tasks": tasks,
            "counts": counts, "libraries": libraries}


def format_description(info: dict) -> str:
    """The text ``jcl-gen info`` prints for :func:`describe`'s result."""
    a = info["attrs"]
    lines = [f"{info['path']}  ({info['bytes'] / 2**20:.1f} MiB)",
             f"benchmark  {a.get('name')} {a.get('version')}  (format {a.get('format')} "
             f"v{a.get('format_version')}, built by jacquard-cl-gen {a.get('tool_version')})",
             f"images     {a.get('image_size')} px (from {a.get('source_size')} px), "
             f"width_scale {a.get('width_scale')}",
             f"recipe     sha256 {a.get('recipe_sha256')}",
             "classes    " + ", ".join(f"{i}={c}" for i, c in enumerate(a.get("classes", []))),
             "splits     " + ", ".join(f"{s} {c['samples']} scenes / {c['grasps']} grasps"
                                      for s, c in info["counts"].items()),
             f"tasks      {len(info['tasks'])}"]
    for task in info["tasks"]:
        lines.append(f"  {task['id']:<6} {task['description']}  [{summarize_ops(task['ops'])}]")
    lines.append("orders")
    for i, order in enumerate(a.get("orders", [])):
        lines.append(f"  {i}: " + " ".join(order))
    if info["libraries"]:
        lines.append("libraries  " + ", ".join(f"{k} {v}" for k, v in sorted(info["libraries"].items())))
    return "\n".join(lines)
