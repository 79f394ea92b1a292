"""Reading a build for ``jcl-gen info`` and ``preview``: one-line errors as :class:`VerifyError`.

Both open the file with :func:`jacquard_cl_gen.buildfile.open_build`, which checks the layout
before anything is read (a build missing a task, a split or a dataset, holding one of the wrong
shape or dtype, or refering to bytes outside itself is one line naming the object), and read
arrays through :func:`read_array`, so that a chunk that does not decompress is one line naming
the dataset and the index.
"""

import json

from .. import buildfile
from ..buildfile import GRASPS, LABEL, SPLITS, split_group
from ..errors import VerifyError
from ..recipe.ops import summarize_ops


def damaged(handle, what: str) -> VerifyError:
    """The one-line error for a build file that lacks or cannot read ``what``."""
    return VerifyError(str(buildfile.damaged(handle.filename, what)))


def open_build(target):
    """``(h5py.File, BuildInfo)`` of a build, its layout checked; :class:`VerifyError` if refused."""
    with buildfile.errors_as(VerifyError):
        return buildfile.open_build(buildfile.find(target))


def read_array(dataset, index=()):
    """``dataset[index]``, with a read failure (a corrupt chunk) as a one-line :class:`VerifyError`."""
    with buildfile.errors_as(VerifyError):
        return buildfile.read_array(dataset, index)


def describe(target) -> dict:
    """Everything ``jcl-gen info`` shows, from the file's attributes and its ``manifest.json``.

    Returns
    -------
    dict
        ``path``, ``bytes``, ``attrs`` (decoded root attributes), ``tasks``
        (``[{id, description, ops}]`` in recipe order), ``counts``
        (``{split: {"samples", "grasps"}}`` of the first task), ``libraries`` (from the
        manifest, if any), and ``scenario`` (:attr:`BuildInfo.scenario`) for a build whose
        recipe names one.
    """
    handle, build = open_build(target)
    path = build.path
    with handle:
        tasks = []
        for task in build.tasks:
            try:
                ops = json.loads(task.ops)
            except (ValueError, RecursionError):
                raise damaged(
                    handle, f"{buildfile.task_group(task.id)} attribute 'ops' is not JSON"
                ) from None
            tasks.append({"id": task.id, "description": task.description, "ops": ops})
        counts = {}
        for split in SPLITS:
            group = handle[split_group(build.task_ids[0], split)]
            counts[split] = {
                "samples": int(group[LABEL].shape[0]),
                "grasps": int(group[GRASPS].shape[0]),
            }
    libraries = {}
    manifest = path.with_name("manifest.json")
    if manifest.is_file():
        try:  # informative only: a manifest that is no JSON object shows no libraries
            recorded = json.loads(manifest.read_text(encoding="utf-8"))
            libraries = recorded.get("libraries", {}) if isinstance(recorded, dict) else {}
        except (ValueError, RecursionError, OSError):
            libraries = {}
        libraries = libraries if isinstance(libraries, dict) else {}
    described = {
        "path": str(path),
        "bytes": path.stat().st_size,
        "attrs": build.root_attrs(),
        "tasks": tasks,
        "counts": counts,
        "libraries": libraries,
    }
    if build.scenario is not None:
        described["scenario"] = build.scenario
    return described


def _yes(flag) -> str:
    return "yes" if flag else "no"


def format_description(info: dict) -> str:
    """The text ``jcl-gen info`` prints for :func:`describe`'s result."""
    a = info["attrs"]
    lines = [
        f"{info['path']}  ({info['bytes'] / 2**20:.1f} MiB)",
        f"benchmark  {a.get('name')} {a.get('version')}  (format {a.get('format')} "
        f"v{a.get('format_version')}, built by jacquard-cl-gen {a.get('tool_version')})",
        f"images     {a.get('image_size')} px (from {a.get('source_size')} px), "
        f"width_scale {a.get('width_scale')}",
        f"recipe     sha256 {a.get('recipe_sha256')}",
        "classes    " + ", ".join(f"{i}={c}" for i, c in enumerate(a.get("classes", []))),
    ]
    scenario = info.get("scenario")
    if scenario is None:
        lines.append(
            "splits     "
            + ", ".join(
                f"{s} {c['samples']} scenes / {c['grasps']} grasps"
                for s, c in info["counts"].items()
            )
        )
    else:
        labels = scenario["task_labels"]
        lines.append(
            f"scenario   {scenario['type']}: task labels at training {_yes(labels['train'])}, "
            f"at test {_yes(labels['test'])}; class head {scenario['class_head']}"
        )
    lines.append(f"tasks      {len(info['tasks'])}")
    for task in info["tasks"]:
        lines.append(f"  {task['id']:<6} {task['description']}  [{summarize_ops(task['ops'])}]")
        if scenario is not None:
            spec = scenario["tasks"][task["id"]]
            names = a.get("classes", [])
            lines.append(
                "         classes "
                + ", ".join(names[label] for label in spec["classes"])
                + "; scenes "
                + ", ".join(f"{split} {spec['scenes'][split]}" for split in SPLITS)
            )
    lines.append("orders")
    for i, order in enumerate(a.get("orders", [])):
        lines.append(f"  {i}: " + " ".join(order))
    if info["libraries"]:
        lines.append(
            "libraries  " + ", ".join(f"{k} {v}" for k, v in sorted(info["libraries"].items()))
        )
    return "\n".join(lines)
