"""Croissant (MLCommons) metadata and the selection CSV, derived from a build's manifest.

Both files are pure functions of the manifest dict (and of the ``.h5`` file record it holds),
so they cannot disagree with it: :func:`derived_files` makes their bytes when a build writes
them, and :func:`check_derived` makes them again when ``verify`` checks a build.

- ``selection.csv``: one row per scene of the splits (``sample_id, object_id, scene,
  category, label, split``), in the file's order (split, then sample id). Useful on its own,
  and the source that mlcroissant can load (it cannot read HDF5).
- ``croissant.json``: Croissant 1.1 JSON-LD. The ``.h5`` and the CSV are ``cr:FileObject``
  with their sha256; record sets: ``splits`` (``cr:Split``), ``classes``, ``tasks`` (id,
  description, operations in words, the exact ops as JSON), ``samples`` (from the CSV, so
  ``mlcroissant load`` yields the split lists) and ``arrays`` (one field per stored array of a
  sample, with its HDF5 path, shape, dtype and unit; read them with h5py, not mlcroissant).
"""

import csv
import io
import json

from . import store
from ..recipe.ops import describe_ops  # the tasks' operations in words, from the table

CROISSANT_NAME, SELECTION_NAME = "croissant.json", "selection.csv"
DERIVED_NAMES = (SELECTION_NAME, CROISSANT_NAME)
CONFORMS_TO = "http://mlcommons.org/croissant/1.1"
SELECTION_COLUMNS = ("sample_id", "object_id", "scene", "category", "label", "split")

#: the standard Croissant 1.1 JSON-LD context (as the Croissant spec and mlcroissant write it)
CONTEXT = {
    "@language": "en",
    "@vocab": "https://schema.org/",
    "arrayShape": "cr:arrayShape",
    "citeAs": "cr:citeAs",
    "column": "cr:column",
    "conformsTo": "dct:conformsTo",
    "containedIn": "cr:containedIn",
    "cr": "http://mlcommons.org/croissant/",
    "rai": "http://mlcommons.org/croissant/RAI/",
    "data": {"@id": "cr:data", "@type": "@json"},
    "dataType": {"@id": "cr:dataType", "@type": "@vocab"},
    "dct": "http://purl.org/dc/terms/",
    "equivalentProperty": "cr:equivalentProperty",
    "examples": {"@id": "cr:examples", "@type": "@json"},
    "extract": "cr:extract",
    "field": "cr:field",
    "fileProperty": "cr:fileProperty",
    "fileObject": "cr:fileObject",
    "fileSet": "cr:fileSet",
    "format": "cr:format",
    "includes": "cr:includes",
    "isArray": "cr:isArray",
    "isLiveDataset": "cr:isLiveDataset",
    "jsonPath": "cr:jsonPath",
    "key": "cr:key",
    "md5": "cr:md5",
    "parentField": "cr:parentField",
    "path": "cr:path",
    "recordSet": "cr:recordSet",
    "references": "cr:references",
    "regex": "cr:regex",
    "repeated": "cr:repeated",
    "replace": "cr:replace",
    "samplingRate": "cr:samplingRate",
    "sc": "https://schema.org/",
    "separator": "cr:separator",
    "source": "cr:source",
    "subField": "cr:subField",
    "transform": "cr:transform",
}

JACQUARD_URL = "https://jacquard.liris.cnrs.fr/"
LICENSE = (
    "Derived from the Jacquard dataset (rendered from ShapeNet models): use of a build is subject "
    f"to the Jacquard terms of use accepted at download ({JACQUARD_URL}) and to ShapeNet's terms; "
    "the build must not be redistributed (publish the recipe and the manifest; users rebuild). "
    "The software that builds it, jacquard-cl-gen, is MIT-licensed."
)
CITATION = (
    "@misc{jacquard_cl,\n"
    "  title = {When Continual Learning Meets Robotic Grasp Detection: A Novel Benchmark on the "
    "Jacquard Dataset}\n}\n"
    "@article{depierre2018jacquard,\n"
    "  author = {Depierre, Amaury and Dellandr{\\'e}a, Emmanuel and Chen, Liming},\n"
    "  title = {Jacquard: A Large Scale Dataset for Robotic Grasp Detection},\n"
    "  journal = {CoRR}, volume = {abs/1803.11469}, year = {2018}\n}\n"
)
_SPLIT_URLS = {"train": "cr:TrainSplit", "val": "cr:ValidationSplit", "test": "cr:TestSplit"}


def selection_csv(selection) -> bytes:
    """The selection CSV (UTF-8, LF, minimal quoting) from the manifest's ``selection`` list."""
    text = io.StringIO(newline="")
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(SELECTION_COLUMNS)
    for row in selection:
        object_id, scene = row["sample_id"].rsplit("/", 1)
        writer.writerow(
            [row["sample_id"], object_id, scene, row["class"], row["label"], row["split"]]
        )
    return text.getvalue().encode("utf-8")


def _field(record_set, name, data_type, description, **extra) -> dict:
    return {
        "@type": "cr:Field",
        "@id": f"{record_set}/{name}",
        "name": name,
        "description": description,
        "dataType": data_type,
        **extra,
    }


def _csv_field(name, data_type, description, **extra) -> dict:
    source = {"fileObject": {"@id": SELECTION_NAME}, "extract": {"column": name}}
    return _field("samples", name, data_type, description, source=source, **extra)


def _array_fields(data, h5_id) -> list:
    """One field per stored array of a sample, with HDF5 path, shape (of one sample), dtype, unit."""
    build, arrays = data["build"], data["arrays"]
    size = build["image_size"]
    first = build["tasks"][0]["id"]

    def stored(name):
        record = arrays.get(f"tasks/{first}/train/{name}") or next(
            (r for path, r in sorted(arrays.items()) if path.endswith(f"/{name}")), {}
        )
        return record.get("dtype", "?")

    spec = [  # name, Croissant data type, shape of one sample, what it is
        (store.RGB, "sc:ImageObject", [size, size, 3], "RGB image, channels R, G, B"),
        (store.DEPTH, "sc:Float", [size, size], "depth: camera distance in metres"),
        (
            store.MASK,
            "sc:Integer",
            [size, size],
            "object coverage 0..255 (soft alpha of the compositing)",
        ),
        (store.LABEL, "sc:Integer", None, "class index into /classes (label order of the recipe)"),
        (
            store.SAMPLE_ID,
            "sc:Text",
            None,
            'scene id "<object_id>/<scene>" (fixed-length UTF-8 bytes)',
        ),
        (
            store.GRASPS,
            "sc:Float",
            [-1, 5],
            f"grasp rectangles x, y, theta_deg, opening, jaw in pixels at {size} px, Jacquard convention "
            "(y down, theta in degrees clockwise as displayed); the rows of sample n are "
            f"grasps[{store.GRASP_OFFSETS}[n]:{store.GRASP_OFFSETS}[n+1]]",
        ),
    ]
    fields = []
    for name, data_type, shape, what in spec:
        path = f"/tasks/<task_id>/<split>/{name}"
        extra = {"isArray": True, "arrayShape": ",".join(str(s) for s in shape)} if shape else {}
        fields.append(
            _field(
                "arrays",
                name,
                data_type,
                f"{what}. HDF5 dataset {path}, dtype {stored(name)}"
                + (
                    f", one sample of shape ({', '.join(str(s) for s in shape)})"
                    if shape
                    else ", one value per sample"
                )
                + "; samples in sample-id order.",
                source={"fileObject": {"@id": h5_id}, "extract": {"column": path}},
                **extra,
            )
        )
    return fields


def croissant_dict(data: dict, h5_name: str) -> dict:
    """The Croissant JSON-LD of a build, from its manifest dict.

    Parameters
    ----------
    data : dict
        The manifest (:func:`.manifest.make_manifest`); ``data["outputs"]`` must hold the
        records of ``h5_name`` and of ``selection.csv``.
    h5_name : str
        File name of the HDF5 file beside it.
    """
    build, recipe, outputs = data["build"], data["recipe"], data["outputs"]
    classes, tasks, splits = build["classes"], build["tasks"], build["splits"]
    size = build["image_size"]
    description = (
        f"Jacquard-CL continual grasp detection benchmark, built by jacquard-cl-gen "
        f"{data['tool']['version']} from the recipe '{recipe['name']}' {recipe['version']} "
        f"(sha256 {recipe['sha256']}). {len(classes)} categories ({', '.join(classes)}), "
        f"{build['n_scenes']} scenes split train/val/test = {splits['train']}/{splits['val']}/"
        f"{splits['test']}, the same split in every task, rendered as {len(tasks)} domain-incremental "
        f"tasks at {size}x{size} px: "
        + "; ".join(f"{t['id']} {t['description']}" for t in tasks)
        + ". Depth, masks and grasp rectangles are shared by the tasks. Arrays are in one HDF5 file "
        f"({h5_name}: /tasks/<task_id>/<split>/...); {SELECTION_NAME} lists the scenes. "
        "manifest.json beside it records every source file and array hash (jcl-gen verify)."
    )
    h5_id, csv_id = h5_name, SELECTION_NAME
    distribution = [
        {
            "@type": "cr:FileObject",
            "@id": h5_id,
            "name": h5_name,
            "contentUrl": h5_name,
            "encodingFormat": "application/x-hdf5",
            "sha256": outputs[h5_name]["sha256"],
            "contentSize": f"{outputs[h5_name]['bytes']} B",
            "description": "the arrays of every task and split (HDF5, gzip; see docs/benchmark.md)",
        },
        {
            "@type": "cr:FileObject",
            "@id": csv_id,
            "name": SELECTION_NAME,
            "contentUrl": SELECTION_NAME,
            "encodingFormat": "text/csv",
            "sha256": outputs[SELECTION_NAME]["sha256"],
            "contentSize": f"{outputs[SELECTION_NAME]['bytes']} B",
            "description": "one row per scene of the splits: " + ", ".join(SELECTION_COLUMNS),
        },
    ]
    record_sets = [
        {
            "@type": "cr:RecordSet",
            "@id": "splits",
            "name": "splits",
            "dataType": "cr:Split",
            "description": "the splits; every task has the same scenes in each split",
            "key": {"@id": "splits/name"},
            "field": [
                _field(
                    "splits", "name", "sc:Text", "split name (HDF5 group /tasks/<task_id>/<name>)"
                ),
                _field("splits", "url", "sc:URL", "Croissant split type"),
                _field("splits", "scenes", "sc:Integer", "scenes in the split"),
            ],
            "data": [
                {"splits/name": s, "splits/url": _SPLIT_URLS[s], "splits/scenes": splits[s]}
                for s in store.SPLITS
            ],
        },
        {
            "@type": "cr:RecordSet",
            "@id": "classes",
            "name": "classes",
            "description": "the object categories in label order (HDF5 /classes)",
            "key": {"@id": "classes/label"},
            "field": [
                _field("classes", "label", "sc:Integer", "class index"),
                _field(
                    "classes", "name", "sc:Text", "category name (a WordNet category of ShapeNet)"
                ),
            ],
            "data": [{"classes/label": i, "classes/name": name} for i, name in enumerate(classes)],
        },
        {
            "@type": "cr:RecordSet",
            "@id": "tasks",
            "name": "tasks",
            "description": "the tasks in recipe order: the same scenes and grasps, other pixels; "
            f"task orders for evaluation: {json.dumps(build['orders'])}",
            "key": {"@id": "tasks/id"},
            "field": [
                _field("tasks", "id", "sc:Text", "task id (HDF5 group /tasks/<id>)"),
                _field("tasks", "description", "sc:Text", "what changes, in words"),
                _field(
                    "tasks", "operations", "sc:Text", "the resolved render operations, in words"
                ),
                _field(
                    "tasks",
                    "ops",
                    "sc:Text",
                    "the resolved operations as JSON (attribute ops of /tasks/<id>)",
                ),
                _field("tasks", "changes_depth", "sc:Boolean", "whether the task changes depth"),
            ],
            "data": [
                {
                    "tasks/id": t["id"],
                    "tasks/description": t["description"],
                    "tasks/operations": describe_ops(t["ops"]),
                    "tasks/ops": json.dumps(t["ops"], sort_keys=True, allow_nan=False),
                    "tasks/changes_depth": bool(t["changes_depth"]),
                }
                for t in tasks
            ],
        },
        {
            "@type": "cr:RecordSet",
            "@id": "samples",
            "name": "samples",
            "description": f"the scenes of the splits, from {SELECTION_NAME}; filter on samples/split "
            "for the split lists",
            "key": {"@id": "samples/sample_id"},
            "field": [
                _csv_field("sample_id", "sc:Text", 'scene id "<object_id>/<scene>"'),
                _csv_field(
                    "object_id", "sc:Text", "ShapeNet model id (the Jacquard object folder)"
                ),
                _csv_field(
                    "scene", "sc:Integer", "scene number of the object in Jacquard (file prefix)"
                ),
                _csv_field("category", "sc:Text", "category name"),
                _csv_field(
                    "label",
                    "sc:Integer",
                    "class index",
                    references={"field": {"@id": "classes/label"}},
                ),
                _csv_field(
                    "split", "sc:Text", "split", references={"field": {"@id": "splits/name"}}
                ),
            ],
        },
        {
            "@type": "cr:RecordSet",
            "@id": "arrays",
            "name": "arrays",
            "description": "what one sample holds in the HDF5 file, for every task and split "
            "(h5py, MATLAB, Julia or jacquard_cl_gen.load read it; mlcroissant cannot "
            "read HDF5). Arrays other than rgb are hard links shared by the tasks.",
            "field": _array_fields(data, h5_id),
        },
    ]
    keyword = "domain-incremental"
    if "scenario" in build:
        description, keyword = _scenario_description(build, h5_name), build["scenario"]["type"]
        _add_scenario(record_sets, build["scenario"])
    return {
        "@context": CONTEXT,
        "@type": "sc:Dataset",
        "conformsTo": CONFORMS_TO,
        "name": recipe["name"],
        "description": description,
        "version": str(recipe["version"]),
        "license": LICENSE,
        "url": JACQUARD_URL,
        "citeAs": CITATION,
        "keywords": [
            "continual learning",
            "robotic grasp detection",
            "Jacquard",
            "benchmark",
            keyword,
        ],
        "isBasedOn": JACQUARD_URL,
        "creator": {"@type": "sc:Organization", "name": "The jacquard-cl-gen contributors"},
        "distribution": distribution,
        "recordSet": record_sets,
    }


def _scenario_description(build, h5_name) -> str:
    """The dataset's description for a scenario build: what each task holds."""
    scenario, classes = build["scenario"], build["classes"]
    labels = scenario["task_labels"]

    def holds(task):
        spec = scenario["tasks"][task["id"]]
        names = ", ".join(classes[label] for label in spec["classes"])
        counts = "/".join(str(spec["scenes"][split]) for split in store.SPLITS)
        return f"{task['id']} ({task['description']}): classes {names}, scenes {counts}"

    return (
        f"Jacquard-CL continual grasp detection benchmark, {scenario['type']} scenario: "
        f"{len(build['tasks'])} tasks at {build['image_size']}x{build['image_size']} px, each "
        f"holding its own scenes (train/val/test): "
        + "; ".join(holds(t) for t in build["tasks"])
        + f". Task labels at training: {str(labels['train']).lower()}, at test: "
        f"{str(labels['test']).lower()}; class head: {scenario['class_head']}. A scene keeps its "
        f"split in every task that holds it. Arrays are in one HDF5 file ({h5_name}: "
        f"/tasks/<task_id>/<split>/..., root attribute 'scenario'); {SELECTION_NAME} lists the "
        "scenes; manifest.json records every source file and array hash (jcl-gen verify)."
    )


def _add_scenario(record_sets, scenario) -> None:
    """The scenario's own record set, and per task its classes and scenes."""
    tasks = next(r for r in record_sets if r["@id"] == "tasks")
    tasks["description"] = (
        "the tasks in recipe order, each with its own scenes; "
        + (tasks["description"].split("; ", 1)[1])
    )
    tasks["field"] += [
        _field("tasks", "classes", "sc:Text", "the task's class labels (JSON list)"),
        _field("tasks", "scenes", "sc:Text", "the task's scene restriction and counts (JSON)"),
    ]
    for row in tasks["data"]:
        spec = scenario["tasks"][row["tasks/id"]]
        row["tasks/classes"] = json.dumps(spec["classes"])
        row["tasks/scenes"] = json.dumps(
            {k: v for k, v in spec.items() if k != "classes"}, sort_keys=True
        )
    next(r for r in record_sets if r["@id"] == "splits")["description"] = (
        "the splits over the whole selection; a task holds part of each (tasks/scenes)"
    )
    record_sets.append(
        {
            "@type": "cr:RecordSet",
            "@id": "scenario",
            "name": "scenario",
            "description": "the continual-learning scenario (root attribute 'scenario' of the "
            "HDF5 file; docs/scenarios.md)",
            "field": [
                _field("scenario", "type", "sc:Text", "scenario name"),
                _field("scenario", "task_labels_train", "sc:Boolean", "task id given in training"),
                _field("scenario", "task_labels_test", "sc:Boolean", "task id given at test"),
                _field("scenario", "class_head", "sc:Text", "all, seen or per-task"),
                _field("scenario", "shared_scenes", "sc:Boolean", "a scene may be in two tasks"),
            ],
            "data": [
                {
                    "scenario/type": scenario["type"],
                    "scenario/task_labels_train": scenario["task_labels"]["train"],
                    "scenario/task_labels_test": scenario["task_labels"]["test"],
                    "scenario/class_head": scenario["class_head"],
                    "scenario/shared_scenes": scenario["shared_scenes"],
                }
            ],
        }
    )


def croissant_bytes(data: dict, h5_name: str) -> bytes:
    """``croissant.json`` as written: sorted keys, 1-space indent, LF, final newline."""
    return (
        json.dumps(
            croissant_dict(data, h5_name),
            sort_keys=True,
            indent=1,
            ensure_ascii=False,
            allow_nan=False,
        )
        + "\n"
    ).encode("utf-8")


def add_derived(data: dict, h5_name: str) -> dict:
    """Make the derived files of a manifest and record them in ``data["outputs"]``.

    Returns
    -------
    dict
        ``{file name: bytes}`` for ``selection.csv`` and ``croissant.json`` (the CSV first: the
        Croissant file records its sha256).
    """
    from .manifest import bytes_record

    files = {SELECTION_NAME: selection_csv(data["selection"])}
    data["outputs"][SELECTION_NAME] = bytes_record(files[SELECTION_NAME])
    files[CROISSANT_NAME] = croissant_bytes(data, h5_name)
    data["outputs"][CROISSANT_NAME] = bytes_record(files[CROISSANT_NAME])
    return files


def check_derived(h5_path, data: dict, h5_record: dict, notes=None) -> list:
    """Mismatch lines for the derived files beside ``h5_path`` against a manifest.

    Each is made again from the manifest and compared byte for byte. ``croissant.json`` records
    the sha256 of the ``.h5``; it passes when made with the record of the ``.h5`` present (a
    build whose writer laid out the same arrays differently, and wrote its Croissant file then)
    or with the record the manifest holds (the file as built, the ``.h5`` repacked since: a
    line in ``notes`` says so, and the ``.h5`` itself is checked by its arrays). Files a
    manifest does not list (an older build's) are not checked.
    """
    from pathlib import Path
    from .manifest import bytes_record
    from .. import __version__

    folder, h5_name = Path(h5_path).parent, Path(h5_path).name
    if not all(name in data.get("outputs", {}) for name in DERIVED_NAMES):
        return []
    csv_bytes = selection_csv(data["selection"])
    present = dict(
        data,
        outputs={**data["outputs"], h5_name: h5_record, SELECTION_NAME: bytes_record(csv_bytes)},
    )
    as_built = dict(present, outputs={**present["outputs"], h5_name: data["outputs"][h5_name]})
    expected = {
        SELECTION_NAME: [csv_bytes],
        CROISSANT_NAME: [croissant_bytes(present, h5_name), croissant_bytes(as_built, h5_name)],
    }
    tool = data.get("tool", {}).get("version", "?") if isinstance(data.get("tool"), dict) else "?"
    problems = []
    for name, contents in expected.items():
        path = folder / name
        if not path.is_file():
            problems.append(f"{path}: missing (the manifest lists it)")
            continue
        with open(path, "rb") as handle:  # bounded: never more than the file it should be, + 1
            found = handle.read(max(len(c) for c in contents) + 1)
        if found == contents[0]:
            continue
        if found in contents[1:]:
            if notes is not None and h5_record != data["outputs"][h5_name]:
                notes.append(
                    f"{name}: names {h5_name} by its sha256 as built; the file was rewritten "
                    "since (its arrays decide, above)"
                )
            continue
        made_by = (
            f"the build was made by jacquard-cl-gen {tool}, this is {__version__}: verify with "
            f"{tool}, or rebuild with --force"
            if tool != __version__
            else "the same jacquard-cl-gen version makes it from the manifest: it was edited after the "
            "build (or the manifest was); rebuild with --force"
        )
        problems.append(f"{path}: does not match the manifest ({made_by})")
    return problems
