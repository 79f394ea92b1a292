"""The build file: its layout, and opening and reading it, in one place.

A build is one HDF5 file (``<out>/<name>.h5``). Its root attributes (:class:`BuildInfo`) say what
it holds; ``/classes`` lists the class names; ``/tasks/<task_id>/<split>/`` holds the arrays of
:data:`ARRAYS`, the ones that do not change between tasks stored once and hard-linked into every
task. The writer (:mod:`jacquard_cl_gen.builder.store`) takes its names from here, and every reader
(``load``, ``GraspDataset``, ``score``, the trainer, ``verify``, ``info``, ``preview``) opens the
file with :func:`open_build`, which checks the layout before anything is read.

What a valid build may contain (``docs/benchmark.md``, "What a valid build may contain"):

- hard links only: no soft or external links anywhere in the file;
- datasets whose bytes are inside the file: no external raw storage, no virtual datasets, and
  every chunk of a per-sample array allocated (an unallocated chunk reads as zeros);
- the dtypes the writer stores (``rgb`` ``uint8``, ``depth`` ``float32``, ``mask`` ``uint8``,
  ``label`` / ``grasp_offsets`` ``int64``, ``grasps`` ``float32``), with shapes that agree with
  ``image_size`` and with each other;
- strings of fixed types: ``sample_id`` and ``/classes`` fixed-length UTF-8 datasets, text
  attributes variable-length UTF-8, numbers as numbers;
- ``classes``, ``orders`` and ``task_ids`` as JSON lists, every order a permutation of the
  tasks (two orders may be equal: seeded orders of few tasks coincide);
- ``width_scale`` equal to ``image_size / 2``, as the writer stores it;
- nothing else: every group, dataset and attribute is one of the layout's (no ``/payload``,
  no ``/tasks/T99`` beside the task ids, no attribute the writer does not write);
- when a split is read: ``grasp_offsets`` rising strictly from 0 to the number of grasp rows
  (every sample has a grasp: the build leaves out scenes without one), labels within the
  classes, sample ids that decode as UTF-8 and are distinct within the task (a scene is in one
  split); depth and grasp rows finite when a sample is read, every value by ``verify``
  (:func:`check_values`).

Masks are object coverage 0..255 (edges are partial), so any ``uint8`` mask value is valid.

Anything else is refused with one line naming the object, as a :class:`BuildFileError` (a
:class:`LoadError`, as the loaders show it); ``verify``, ``info`` and ``preview`` show it as a
``VerifyError``, the trainer and the recorder as theirs, each converting at its own boundary with
:func:`errors_as`.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from .errors import BuildFileError, JclError, LoadError  # noqa: F401  (LoadError re-exported)

FORMAT = "jacquard-cl"
FORMAT_VERSION = 1
SPLITS = ("train", "val", "test")
#: per-split datasets, in the writer's creation order
RGB, DEPTH, MASK, LABEL, SAMPLE_ID, GRASPS, GRASP_OFFSETS = (
    "rgb",
    "depth",
    "mask",
    "label",
    "sample_id",
    "grasps",
    "grasp_offsets",
)
ARRAYS = (RGB, DEPTH, MASK, LABEL, SAMPLE_ID, GRASPS, GRASP_OFFSETS)
#: root attributes, in the writer's order
ROOT_ATTRS = (
    "format",
    "format_version",
    "name",
    "version",
    "tool_version",
    "recipe",
    "recipe_sha256",
    "image_size",
    "source_size",
    "width_scale",
    "classes",
    "orders",
)
#: the optional root attribute of a scenario build: the recipe's scenario as JSON
#: (:func:`jacquard_cl_gen.builder.scenario.scenario_record`); absent without ``scenario:``
SCENARIO_ATTR = "scenario"
#: the root dataset of class names in label order, and the group of the tasks
CLASSES, TASKS = "classes", "tasks"
#: attribute of ``/tasks`` listing the task ids in recipe order (JSON)
TASK_IDS_ATTR = "task_ids"
#: attributes of ``/tasks/<task_id>``
DESCRIPTION_ATTR, OPS_ATTR = "description", "ops"
#: stored dtype of each numeric per-split array (``sample_id``: fixed-length UTF-8 strings)
DTYPES = {
    RGB: np.dtype("u1"),
    DEPTH: np.dtype("<f4"),
    MASK: np.dtype("u1"),
    LABEL: np.dtype("<i8"),
    GRASPS: np.dtype("<f4"),
    GRASP_OFFSETS: np.dtype("<i8"),
}
#: shape after the first axis of each per-split array, for image side S
TRAILING_SHAPES = {
    RGB: lambda s: (s, s, 3),
    DEPTH: lambda s: (s, s),
    MASK: lambda s: (s, s),
    LABEL: lambda s: (),
    SAMPLE_ID: lambda s: (),
    GRASPS: lambda s: (5,),
    GRASP_OFFSETS: lambda s: (),
}
MAX_IMAGE_SIZE = 1 << 16
_TEXT_ATTRS = (
    "format",
    "name",
    "version",
    "tool_version",
    "recipe",
    "recipe_sha256",
    "classes",
    "orders",
)
_INT_ATTRS = ("format_version", "image_size", "source_size")
#: what h5py raises for a damaged file's metadata (a flipped byte in an object header or a B-tree)
H5_ERRORS = (OSError, KeyError, RuntimeError, ValueError, TypeError)


def split_group(task_id: str, split: str) -> str:
    """HDF5 path of one task's split group."""
    return f"/{TASKS}/{task_id}/{split}"


def task_group(task_id: str) -> str:
    """HDF5 path of one task's group."""
    return f"/{TASKS}/{task_id}"


def one_line(exc) -> str:
    """An exception's message on one line (h5py's can hold newlines)."""
    return " ".join(str(exc).split()) or type(exc).__name__


@contextlib.contextmanager
def errors_as(error):
    """Within the block, a :class:`BuildFileError` is raised as ``error`` (a :class:`JclError`
    class), with the same one-line message.

    Examples
    --------
    >>> from jacquard_cl_gen.errors import VerifyError
    >>> with errors_as(VerifyError):
    ...     find("no-such-build")
    Traceback (most recent call last):
    ...
    jacquard_cl_gen.errors.VerifyError: no-such-build: no such build file or folder
    """
    try:
        yield
    except BuildFileError as exc:
        raise error(str(exc)) from None


def damaged(path, what: str) -> JclError:
    """The one-line error for a build file that lacks or cannot read ``what``."""
    return BuildFileError(
        f"{path}: {what} (damaged or incomplete build; `jcl-gen verify` lists every difference)"
    )


@dataclass(frozen=True)
class TaskInfo:
    """One task as the file records it: ``id``, ``description`` (words), ``ops`` (JSON text)."""

    id: str
    description: str
    ops: str


@dataclass(frozen=True)
class BuildInfo:
    """The root attributes of a build, checked and typed (read once by :func:`check_layout`).

    Attributes
    ----------
    path : Path
        The ``.h5`` file.
    format, format_version : str, int
        :data:`FORMAT`, :data:`FORMAT_VERSION`.
    name, version, tool_version, recipe, recipe_sha256 : str
        Benchmark name and version, the jacquard-cl-gen version that built it, the recipe's
        text and its sha256.
    image_size, source_size : int
        Side ``S`` of the stored images and of the source images, in pixels.
    width_scale : float
        Pixels at size ``S`` that a width map value of 1 stands for.
    classes : tuple of str
        Class names in label order.
    orders : tuple of tuple of str
        The task orders for evaluation, as task ids.
    tasks : tuple of TaskInfo
        In recipe order.
    scenario : dict or None
        The scenario of a build whose recipe names one (``docs/scenarios.md``): type, task
        labels, class head and per task its restriction, classes and scenes per split; None for
        the paper's domain-incremental build, whose every task holds every scene.
    """

    path: Path
    format: str
    format_version: int
    name: str
    version: str
    tool_version: str
    recipe: str
    recipe_sha256: str
    image_size: int
    source_size: int
    width_scale: float
    classes: tuple
    orders: tuple
    tasks: tuple
    scenario: dict | None = None

    @property
    def task_ids(self) -> list:
        """Task ids in recipe order."""
        return [t.id for t in self.tasks]

    def task_classes(self, task_id: str) -> list:
        """The labels (in label order) of the classes task ``task_id`` holds: those its scenario
        records, every class of a build without a scenario (each task holds every scene)."""
        if self.scenario is None:
            return list(range(len(self.classes)))
        return list(self.scenario["tasks"][task_id]["classes"])

    def root_attrs(self) -> dict:
        """The root attributes as plain Python values (``classes`` and ``orders`` as lists)."""
        out = {key: getattr(self, key) for key in ROOT_ATTRS}
        out["classes"] = list(self.classes)
        out["orders"] = [list(order) for order in self.orders]
        return out


def not_a_file(path, what="build file") -> str:
    """Why ``path`` is no build file: ``"no such build file"`` or ``"is a FIFO (named pipe), ..."``."""
    from .fileio import file_kind

    try:
        mode = os.stat(path).st_mode
    except OSError:
        return f"no such {what}"
    return f"is {file_kind(mode)}, not a {what}"


def find(target) -> Path:
    """The ``.h5`` file of a build given the build folder (holding exactly one) or the file itself."""
    path = Path(target)
    if path.is_dir():
        found = sorted(path.glob("*.h5"))
        if len(found) != 1:
            what = (
                "no .h5 file"
                if not found
                else f"{len(found)} .h5 files ({', '.join(p.name for p in found)})"
            )
            raise BuildFileError(f"{path}: build folder holds {what}; pass the .h5 file itself")
        path = found[0]
    if not path.is_file():
        raise BuildFileError(f"{path}: {not_a_file(path, 'build file or folder')}")
    return path


def open_file(target) -> h5py.File:
    """Open a build read-only after checking its ``format`` attribute; no layout check (see
    :func:`open_build`). ``verify`` uses it to compare even a damaged file with its manifest."""
    path = find(target)
    try:
        handle = h5py.File(path, "r")
    except OSError as exc:
        raise BuildFileError(f"{path}: not a readable HDF5 file ({one_line(exc)})") from None
    try:
        fmt = handle.attrs.get("format")
    except H5_ERRORS as exc:
        handle.close()
        raise damaged(path, f"root attributes unreadable ({one_line(exc)})") from None
    if not isinstance(fmt, str) or fmt != FORMAT:
        handle.close()
        raise BuildFileError(
            f"{path}: not a {FORMAT} build (root attribute 'format' is {fmt!r}, expected {FORMAT!r})"
        )
    return handle


def open_build(target, splits=None) -> tuple:
    """Open a build read-only and check its layout (:func:`check_layout`, ``splits`` passed on).

    Returns
    -------
    (h5py.File, BuildInfo)
        The open file (close it, or use it in ``with``) and its checked root attributes.

    Raises
    ------
    BuildFileError
        One line naming the file and the object that is missing, of the wrong kind or refused.
    """
    handle = open_file(target)
    try:
        return handle, check_layout(handle, splits)
    except BaseException:
        handle.close()
        raise


def empty_splits(target, tasks, splits) -> list:
    """The ``(task_id, split)`` pairs among ``tasks`` x ``splits`` whose split holds no sample.

    A build may hold an empty split (a recipe's ``val: 0``); a reader that needs samples in
    it says so in one line instead of failing on an empty batch.
    """
    handle, info = open_build(target, splits=())
    with handle:
        empty = []
        for task in tasks:
            for split in splits:
                labels = handle.get(f"{split_group(task, split)}/{LABEL}")
                if task in info.task_ids and isinstance(labels, h5py.Dataset):
                    if labels.shape and labels.shape[0] == 0:
                        empty.append((task, split))
        return empty


def read_info(target) -> BuildInfo:
    """:class:`BuildInfo` of a build (opened, its root and storage checked, closed)."""
    handle, info = open_build(target, splits=())
    handle.close()
    return info


# -- the layout check ---------------------------------------------------------------------------


def check_layout(handle, splits=None) -> BuildInfo:
    """Check what a reader relies on, from metadata only (no array is read but ``/classes``).

    See the module docstring for the rules. Costs HDF5's walk over the file's links and objects
    and one low-level open per array (a few milliseconds on a 10-task build).

    ``splits``: the ``(task_id, split)`` groups whose arrays to check (default every one; a
    loader checks the one it reads, and each reader opens what it reads through this).

    Raises
    ------
    BuildFileError
        ``"<file>: /tasks/T3 missing (damaged or incomplete build; ...)"`` or
        ``"<file>: /tasks/T5/test/rgb is a virtual dataset; ..."``: the first problem found.
    """
    path = Path(handle.filename)
    try:
        check_storage(handle)
        return _check_layout(handle, path, splits)
    except JclError:
        raise
    except H5_ERRORS as exc:  # a damaged object header or B-tree below what the checks look at
        raise damaged(path, f"cannot read its structure ({one_line(exc)})") from None


#: files (path, device, inode, size, mtime) whose storage passed :func:`check_storage`
_STORAGE_CHECKED: set = set()


def _name(raw) -> str:
    return "/" + (raw.decode("utf-8", "backslashreplace") if isinstance(raw, bytes) else str(raw))


@dataclass(frozen=True)
class StorageProblem:
    """A link or dataset through which an HDF5 file would read bytes from elsewhere, or none.

    Attributes
    ----------
    where : str
        The object's path from the root (``/tasks/T5/test/rgb``).
    kind : {"link", "outside", "unallocated"}
        A soft, external or user-defined link; a virtual dataset or external raw storage; chunks
        or storage never written (they read as the fill value).
    text : str
        What is wrong, in a build's words: ``/tasks/T5/test/rgb is a virtual dataset (its
        bytes are in other files); a build stores every array in itself``.
    """

    where: str
    kind: str
    text: str


def storage_problem(handle, allocation: bool = True) -> StorageProblem | None:
    """The hostile-storage rules of every HDF5 file the package reads (a build, a predictions
    file): hard links only, every dataset's bytes in the file (no virtual dataset, no external
    raw storage) and, with ``allocation``, every chunk of a dataset allocated.

    Visits every link and every object of the file (HDF5's own walk, links first, each object
    once) and returns the first problem, or None. Nothing is read but the objects' headers.
    """
    links = handle.id.links

    def link(raw, info):
        if info.type == h5py.h5l.TYPE_HARD:
            return None
        where = _name(raw)
        if info.type == h5py.h5l.TYPE_SOFT:
            target = links.get_val(raw).decode("utf-8", "backslashreplace")
            text = f"{where} is a soft link to {target}; a build holds hard links only"
        elif info.type == h5py.h5l.TYPE_EXTERNAL:
            file_name, target = (v.decode("utf-8", "backslashreplace") for v in links.get_val(raw))
            text = (
                f"{where} is an external link to {file_name}:{target}; "
                "a build holds no links to other files"
            )
        else:
            text = f"{where} is a user-defined link; a build holds hard links only"
        return StorageProblem(where, "link", text)

    def dataset(raw, info):
        if info.type == h5py.h5o.TYPE_DATASET:
            return _dataset_problem(h5py.h5o.open(handle.id, raw), _name(raw), allocation)
        return None

    # a callback's return value other than None stops the walk and is returned
    return links.visit(link, info=True) or h5py.h5o.visit(handle.id, dataset, info=True)


def check_storage(handle) -> None:
    """Refuse links and storage that make the build file read bytes from elsewhere (or none at
    all): the first :func:`storage_problem`, chunk allocation included, in one line."""
    path = Path(handle.filename)
    try:  # the walk is most of the open cost: skipped for a file seen unchanged in this process
        stat = os.stat(path)
        key = (str(path.resolve()), stat.st_dev, stat.st_ino, stat.st_size, stat.st_mtime_ns)
    except OSError:
        key = None
    if key is not None and key in _STORAGE_CHECKED:
        return
    problem = storage_problem(handle)
    if problem:
        raise BuildFileError(f"{path}: {problem.text}")
    if key is not None:
        _STORAGE_CHECKED.add(key)


def _dataset_problem(dsid, where: str, allocation: bool) -> StorageProblem | None:
    """Why a dataset's bytes are not (all) in the file, or ``None``."""
    plist = dsid.get_create_plist()
    layout = plist.get_layout()
    if layout == h5py.h5d.VIRTUAL:
        return StorageProblem(
            where,
            "outside",
            f"{where} is a virtual dataset (its bytes are in other files); a build stores every array in itself",
        )
    if plist.get_external_count():
        name = plist.get_external(0)[0].decode("utf-8", "backslashreplace")
        return StorageProblem(
            where,
            "outside",
            f"{where} has external raw storage ({name}); a build stores every array in itself",
        )
    shape = dsid.shape or ()
    size = math.prod(shape)
    if size == 0 or not allocation:
        return None
    if layout == h5py.h5d.CHUNKED:
        expected = math.prod(-(-int(n) // int(c)) for n, c in zip(shape, plist.get_chunk()))
        stored = dsid.get_num_chunks()
        if stored != expected:
            return StorageProblem(
                where,
                "unallocated",
                f"{where} has {stored} of its {expected} chunks stored (unwritten samples "
                "read as zeros) (damaged or incomplete build; `jcl-gen verify` lists every difference)",
            )
    elif (
        layout == h5py.h5d.CONTIGUOUS
        and dsid.get_storage_size() < dsid.get_type().get_size() * size
    ):
        return StorageProblem(
            where,
            "unallocated",
            f"{where} has no storage allocated (it would read as zeros) (damaged or "
            "incomplete build; `jcl-gen verify` lists every difference)",
        )
    return None


def _text_attr(obj, name, path, where) -> str:
    """A variable-length UTF-8 string attribute (what the writer stores), as ``str``."""
    if name not in obj.attrs:
        raise damaged(path, f"{where} attribute {name!r} missing")
    kind = obj.attrs.get_id(name).get_type()
    value = obj.attrs[name] if isinstance(kind, h5py.h5t.TypeStringID) else None
    if not (
        isinstance(value, str) and kind.is_variable_str() and kind.get_cset() == h5py.h5t.CSET_UTF8
    ):
        raise damaged(path, f"{where} attribute {name!r} is not a variable-length UTF-8 string")
    try:
        value.encode("utf-8")  # h5py keeps undecodable bytes as surrogates
    except UnicodeEncodeError:
        raise damaged(path, f"{where} attribute {name!r} is not valid UTF-8") from None
    return value


def _json_list(text, path, where, name) -> list:
    try:
        value = json.loads(text)
    except (ValueError, RecursionError):
        value = None
    if not isinstance(value, list):
        raise damaged(path, f"{where} attribute {name!r} is not a JSON list")
    return value


def _strings(values, path, what, *, known=None) -> tuple:
    if (
        not values
        or not all(isinstance(v, str) and v for v in values)
        or len(set(values)) != len(values)
    ):
        raise damaged(path, f"{what} must be distinct non-empty strings")
    unknown = [v for v in values if known is not None and v not in known]
    if unknown:
        raise damaged(path, f"{what} names unknown task {unknown[0]!r}")
    return tuple(values)


def _check_layout(handle, path, splits) -> BuildInfo:
    attrs = handle.attrs
    values = {name: _text_attr(handle, name, path, "root") for name in _TEXT_ATTRS}
    for name in _INT_ATTRS:
        value = attrs.get(name)
        if not (isinstance(value, np.integer) and value.ndim == 0):
            raise damaged(path, f"root attribute {name!r} is {value!r}, not an integer")
        values[name] = int(value)
    if values["format_version"] != FORMAT_VERSION:
        raise BuildFileError(
            f"{path}: format_version {values['format_version']}; this jcl-gen reads {FORMAT_VERSION}"
        )
    for name in ("image_size", "source_size"):
        if not 1 <= values[name] <= MAX_IMAGE_SIZE:
            raise damaged(
                path,
                f"root attribute {name!r} is {values[name]}, not an image side in pixels",
            )
    width_scale = attrs.get("width_scale")
    if not (
        isinstance(width_scale, np.floating) and math.isfinite(width_scale) and width_scale > 0
    ):
        raise damaged(
            path, f"root attribute 'width_scale' is {width_scale!r}, not a positive float"
        )
    classes = _strings(
        _json_list(values["classes"], path, "root", "classes"),
        path,
        "root attribute 'classes'",
    )
    stored = handle.get(CLASSES)
    if not isinstance(stored, h5py.Dataset):
        raise damaged(path, f"/{CLASSES} missing")
    if tuple(read_strings(stored)) != classes:
        raise damaged(path, f"/{CLASSES} differs from the root attribute 'classes'")
    tasks_group = handle.get(TASKS)
    if not isinstance(tasks_group, h5py.Group):
        raise damaged(path, f"group /{TASKS} missing")
    task_ids = _strings(
        _json_list(
            _text_attr(tasks_group, TASK_IDS_ATTR, path, f"/{TASKS}"),
            path,
            f"/{TASKS}",
            TASK_IDS_ATTR,
        ),
        path,
        f"/{TASKS} task_ids",
    )
    orders = _json_list(values["orders"], path, "root", "orders")
    if not orders or not all(isinstance(o, list) for o in orders):
        raise damaged(path, "root attribute 'orders' must be a list of task id lists")
    orders = tuple(_strings(o, path, f"order {i}", known=task_ids) for i, o in enumerate(orders))
    for i, order in enumerate(orders):
        missing = [t for t in task_ids if t not in order]
        if missing:
            raise damaged(
                path,
                f"order {i} misses task {missing[0]!r}; an order is a permutation of the tasks",
            )
    size = values["image_size"]
    tasks = []
    for task_id in task_ids:
        group = handle.get(task_group(task_id))
        if not isinstance(group, h5py.Group):
            raise damaged(path, f"{task_group(task_id)} missing")
        if DESCRIPTION_ATTR not in group.attrs or OPS_ATTR not in group.attrs:
            raise damaged(path, f"{task_group(task_id)} lacks its description or ops attribute")
        tasks.append(
            TaskInfo(
                task_id,
                _text_attr(group, DESCRIPTION_ATTR, path, task_group(task_id)),
                _text_attr(group, OPS_ATTR, path, task_group(task_id)),
            )
        )
        for split in SPLITS:
            if splits is None or (task_id, split) in splits:
                _check_split(handle, split_group(task_id, split), size, path)
    first = (task_ids[0], SPLITS[0])
    if splits is not None and first not in splits:  # image_size against the arrays, then the scale
        _check_split(handle, split_group(*first), size, path)
    if float(width_scale) != values["image_size"] / 2:
        raise damaged(
            path,
            f"root attribute 'width_scale' is {float(width_scale)!r}; a build stores "
            f"image_size / 2 = {values['image_size'] / 2!r}",
        )
    _check_members(handle, task_ids, path)
    plain = {k: v for k, v in values.items() if k not in ("classes", "orders")}
    return BuildInfo(
        path=path,
        **plain,
        width_scale=float(width_scale),
        classes=classes,
        orders=orders,
        tasks=tuple(tasks),
        scenario=_scenario(handle, path, task_ids, len(classes)),
    )


def _scenario(handle, path, task_ids, n_classes) -> dict | None:
    """The optional root attribute ``scenario``: a JSON object naming every task."""
    if SCENARIO_ATTR not in handle.attrs:
        return None
    text = _text_attr(handle, SCENARIO_ATTR, path, "root")
    try:
        value = json.loads(text)
    except ValueError:
        value = None
    tasks = value.get("tasks") if isinstance(value, dict) else None
    if not isinstance(tasks, dict) or sorted(tasks) != sorted(task_ids):
        raise damaged(path, "root attribute 'scenario' is not a JSON object naming every task")
    for task_id, spec in tasks.items():
        labels = spec.get("classes") if isinstance(spec, dict) else None
        if not (
            isinstance(labels, list)
            and all(type(label) is int and 0 <= label < n_classes for label in labels)
        ):
            raise damaged(
                path,
                f"root attribute 'scenario': task {task_id!r} has no list of class labels",
            )
    return value


def _not_in_layout(path, what) -> JclError:
    return BuildFileError(
        f"{path}: {what}, which the layout does not have; a build holds nothing else "
        "(docs/benchmark.md, 'What a valid build may contain')"
    )


def _check_members(handle, task_ids, path) -> None:
    """Every group, dataset and attribute above the arrays is one of the layout's (the split
    groups' and arrays' own are checked with the split)."""
    expected = {
        "/": ((CLASSES, TASKS), ROOT_ATTRS + (SCENARIO_ATTR,)),
        f"/{TASKS}": (task_ids, (TASK_IDS_ATTR,)),
    }
    expected.update({task_group(t): (SPLITS, (DESCRIPTION_ATTR, OPS_ATTR)) for t in task_ids})
    for where, (members, attributes) in expected.items():
        group = handle[where]
        extra = sorted(set(group.keys()) - set(members))
        if extra:
            name = where.rstrip("/") + "/" + extra[0]
            raise _not_in_layout(path, f"{name} is in the file")
        extra = sorted(set(group.attrs.keys()) - set(attributes))
        if extra:
            raise _not_in_layout(path, f"{where} has an attribute {extra[0]!r}")
    classes_attrs = h5py.h5a.get_num_attrs(handle[CLASSES].id)
    if classes_attrs:
        raise _not_in_layout(path, f"/{CLASSES} has {classes_attrs} attributes")


def _open(parent_id, name: str):
    """The low-level object at ``name`` (much cheaper than h5py's high-level objects), or ``None``."""
    try:
        return h5py.h5o.open(parent_id, name.encode("utf-8"))
    except KeyError:
        return None


def _check_split(handle, where, size, path) -> None:
    group = _open(handle.id, where)
    if not isinstance(group, h5py.h5g.GroupID):
        raise damaged(path, f"{where} missing")
    extra = sorted({bytes(n).decode("utf-8", "backslashreplace") for n in group} - set(ARRAYS))
    if extra:
        raise _not_in_layout(path, f"{where}/{extra[0]} is in the file")
    if h5py.h5a.get_num_attrs(group):
        raise _not_in_layout(path, f"{where} has attributes")
    counts = {}
    for name in ARRAYS:
        dataset = _open(group, name)
        if not isinstance(dataset, h5py.h5d.DatasetID):
            raise damaged(path, f"{where}/{name} missing")
        if h5py.h5a.get_num_attrs(dataset):
            raise _not_in_layout(path, f"{where}/{name} has attributes")
        tail = TRAILING_SHAPES[name](size)
        shape = dataset.shape or ()
        if len(shape) != 1 + len(tail) or tuple(shape[1:]) != tail:
            raise damaged(
                path,
                f"{where}/{name} has shape {shape}, expected "
                f"(n, {', '.join(map(str, tail))})".replace(", )", ")"),
            )
        if name == SAMPLE_ID:
            _check_string_type(dataset, f"{where}/{name}", path)
        elif dataset.dtype != DTYPES[name]:
            raise damaged(path, f"{where}/{name} is {dataset.dtype}, expected {DTYPES[name]}")
        if name != GRASPS:  # (M, 5): M grasps, not samples
            counts[name] = shape[0] - (name == GRASP_OFFSETS)
    if len(set(counts.values())) != 1:
        shown = ", ".join(f"{k} {v}" for k, v in counts.items())
        raise damaged(path, f"{where}: arrays disagree on the number of samples ({shown})")


def _check_string_type(dataset, where, path) -> None:
    kind = (dataset.id if isinstance(dataset, h5py.Dataset) else dataset).get_type()
    if not (
        isinstance(kind, h5py.h5t.TypeStringID)
        and not kind.is_variable_str()
        and kind.get_cset() == h5py.h5t.CSET_UTF8
    ):
        raise damaged(path, f"{where} is not a fixed-length UTF-8 string dataset")


# -- reading ----------------------------------------------------------------------------------


def read_array(dataset, index=()):
    """``dataset[index]``; a read failure (a corrupt chunk) as one line naming dataset and index."""
    try:
        return dataset[index]
    except H5_ERRORS as exc:
        where = "" if index == () else f" at {index!r}"
        raise BuildFileError(
            f"{dataset.file.filename}: cannot read {dataset.name}{where}: {one_line(exc)} "
            "(corrupt chunk? `jcl-gen verify` checks every array)"
        ) from None


def read_strings(dataset) -> list:
    """A fixed-length UTF-8 string dataset as a list of ``str`` (one-line :class:`BuildFileError` if not UTF-8)."""
    _check_string_type(dataset, dataset.name, dataset.file.filename)
    try:
        return [bytes(v).decode("utf-8") for v in read_array(dataset, ()).reshape(-1)]
    except UnicodeDecodeError as exc:
        raise damaged(
            dataset.file.filename,
            f"{dataset.name} is not UTF-8 ({exc.reason} at byte {exc.start})",
        ) from None


@dataclass(frozen=True)
class SplitArrays:
    """One task's split, checked: the small arrays read, the image arrays as h5py datasets.

    Attributes
    ----------
    rgb, depth, mask, grasps : h5py.Dataset
        ``(N, S, S, 3) uint8``, ``(N, S, S) float32``, ``(N, S, S) uint8``, ``(M, 5) float32``.
    labels : ndarray, (N,) int64
        Within ``range(len(classes))``.
    sample_ids : list of str
    grasp_offsets : ndarray, (N + 1,) int64
        Rising from 0 to M: rows of sample ``n`` are ``grasps[offsets[n]:offsets[n + 1]]``.
    """

    rgb: h5py.Dataset
    depth: h5py.Dataset
    mask: h5py.Dataset
    grasps: h5py.Dataset
    labels: np.ndarray
    sample_ids: list
    grasp_offsets: np.ndarray


def read_split(handle, info: BuildInfo, task: str, split: str) -> SplitArrays:
    """The checked arrays of one split of a build opened with :func:`open_build`.

    Raises
    ------
    BuildFileError
        Unknown task or split (listing the valid ones); labels outside the classes, offsets that
        do not rise from 0 to the number of grasp rows, sample ids that are not UTF-8.
    """
    path = info.path
    if task not in info.task_ids:
        raise BuildFileError(
            f"{path}: unknown task {task!r}; valid tasks: {', '.join(info.task_ids)}"
        )
    if split not in SPLITS:
        raise BuildFileError(f"{path}: unknown split {split!r}; valid splits: {', '.join(SPLITS)}")
    group = handle[split_group(task, split)]
    where = split_group(task, split)
    labels = np.asarray(read_array(group[LABEL], ()), dtype=np.int64)
    bad = np.flatnonzero((labels < 0) | (labels >= len(info.classes)))
    if bad.size:
        raise damaged(
            path,
            f"{where}/{LABEL}[{bad[0]}] is {labels[bad[0]]}, not a class index "
            f"0..{len(info.classes) - 1}",
        )
    offsets = np.asarray(read_array(group[GRASP_OFFSETS], ()), dtype=np.int64)
    rows = group[GRASPS].shape[0]
    if offsets[0] != 0 or offsets[-1] != rows or np.any(np.diff(offsets) < 0):
        raise damaged(
            path,
            f"{where}/{GRASP_OFFSETS} must rise from 0 to {rows} (the rows of "
            f"{GRASPS}); it holds {offsets[0]}..{offsets[-1]}"
            + (", decreasing" if np.any(np.diff(offsets) < 0) else ""),
        )
    empty = np.flatnonzero(np.diff(offsets) == 0)
    if empty.size:
        raise damaged(
            path,
            f"{where}/{GRASP_OFFSETS} gives sample {empty[0]} no grasp rows (offsets "
            f"{offsets[empty[0]]}, {offsets[empty[0] + 1]}); every sample of a build has a grasp",
        )
    sample_ids = read_strings(group[SAMPLE_ID])
    _check_distinct_ids(handle, task, split, sample_ids, path)
    return SplitArrays(
        rgb=group[RGB],
        depth=group[DEPTH],
        mask=group[MASK],
        grasps=group[GRASPS],
        labels=labels,
        sample_ids=sample_ids,
        grasp_offsets=offsets,
    )


def _check_distinct_ids(handle, task, split, sample_ids, path) -> None:
    """A scene is in one split of a task, once: no sample id repeats across the task's splits."""
    seen = {}
    for other in SPLITS:
        if other == split:
            ids = sample_ids
        else:
            dataset = handle.get(f"{split_group(task, other)}/{SAMPLE_ID}")
            if not isinstance(dataset, h5py.Dataset):  # missing: refused when that split is read
                continue
            ids = read_strings(dataset)
        for n, sample_id in enumerate(ids):
            if sample_id in seen:
                raise damaged(
                    path,
                    f"{task_group(task)}: sample id {sample_id!r} is {seen[sample_id]} and "
                    f"{other}[{n}]; a scene is in one split, once",
                )
            seen[sample_id] = f"{other}[{n}]"


def check_values(arrays: SplitArrays, seen=None, block=64) -> None:
    """Every depth value and grasp row of a split is finite (``verify``; a loader checks the
    sample it reads with :func:`check_finite`). Reads ``block`` samples (or rows) at a time.

    ``seen``: ids of datasets already checked (hard-linked copies are read once), updated.
    """
    seen = set() if seen is None else seen
    for dataset, per in ((arrays.depth, block), (arrays.grasps, block * 256)):
        if dataset.id in seen:
            continue
        for start in range(0, dataset.shape[0], per):
            index = slice(start, min(start + per, dataset.shape[0]))
            values = read_array(dataset, index)
            bad = np.flatnonzero(~np.isfinite(values.reshape(len(values), -1)).all(axis=1))
            if bad.size:
                check_finite(values[bad[0]], dataset, start + int(bad[0]))
        seen.add(dataset.id)


def check_finite(values: np.ndarray, dataset, index) -> np.ndarray:
    """``values`` (read from ``dataset[index]``) unless it holds NaN or infinity."""
    if not np.isfinite(values).all():
        raise damaged(
            dataset.file.filename, f"{dataset.name}[{index}] holds NaN or infinite values"
        )
    return values
