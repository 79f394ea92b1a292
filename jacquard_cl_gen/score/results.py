"""The result file of one continual-learning run: its one type, writer and reader. Torch-free.

Every producer — the trainer, :class:`~jacquard_cl_gen.score.recorder.Recorder`, Avalanche's
``ResultPlugin``, ``jcl-gen record`` — makes a :class:`RunResult` and writes it with
:func:`write_result`; ``jcl-gen report`` reads it with :func:`read_result` (through
:func:`collect_results`). The type is frozen and validated both ways, as HF's ``DatasetInfo``:
:meth:`RunResult.from_dict` refuses what :meth:`RunResult.to_dict` could not have written, and
constructing one checks the same rules, so no producer can write a file the reader refuses.

Schema (``format = "jacquard-cl-train-result"``, ``format_version = 2``) is documented in
``docs/training.md``. Accuracies are fractions in [0, 1]; ``matrices[m][i][j]`` = accuracy on
the test set of the task at position j after training positions 0..i (one row for ``offline``
and joint runs). The matrices are named by the evaluation core's vocabulary
(:data:`METRIC_NAMES`, :mod:`.evaluation`); version 1 files (``class`` for ``class_accuracy``,
no ``ten_grasp_any``) are read and upgraded in memory, so older results still report.
"""

import dataclasses
import json
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Dict, List, Mapping, Optional

import numpy as np

from .. import data, fileio
from ..errors import ResultError
from .evaluation import METRIC_NAMES
from .result_fields import DEFAULT_SCENARIO, check_anytime, check_result_fields, check_scenario

FORMAT = "jacquard-cl-train-result"
FORMAT_VERSION = 2
#: Matrices a result may leave ``null``: a method without a class head, a version 1 file.
OPTIONAL_METRICS = ("ten_grasp_any", "class_accuracy")
READ_VERSIONS = (1, 2)
#: What wrote a result file (its ``producer`` field; None in files older than the field).
PRODUCERS = ("jcl-gen train", "recorder", "jcl-gen record", "avalanche")


def _clean(value):
    """Finite floats as floats, NaN / None as None (JSON null), arrays as lists."""
    if isinstance(value, np.ndarray):
        return [_clean(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return None if not np.isfinite(value) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    return value


def cl_summary(matrix) -> dict:
    """A_i and BF_i after each task, Lopez-Paz BWT and Chaudhry forgetting of one matrix.

    Parameters
    ----------
    matrix : (R, T) array_like of float
        R = T for a continual run, R = 1 for offline (then only ``A`` is defined).

    Returns
    -------
    dict
        ``A`` (R,), ``BF`` (R,) with None at i = 0, ``final_A``, ``final_BF``,
        ``lopez_paz_bwt``, ``forgetting`` (None where undefined).
    """
    from . import cl_metrics

    a = np.asarray(matrix, dtype=np.float64)
    rows = a.shape[0]
    average = [float(np.mean(a[i])) for i in range(rows)]
    if rows < 2 or rows != a.shape[1]:
        return {
            "A": average,
            "BF": [None] * rows,
            "final_A": average[-1],
            "final_BF": None,
            "lopez_paz_bwt": None,
            "forgetting": None,
        }
    final_a = float(np.ravel(cl_metrics.average_accuracy(a))[-1])
    bf = [None] + [
        float(np.ravel(cl_metrics.backward_transfer(a[: i + 1, : i + 1]))[-1])
        for i in range(1, rows)
    ]
    return {
        "A": average[:-1] + [final_a],
        "BF": bf,
        "final_A": final_a,
        "final_BF": bf[-1],
        "lopez_paz_bwt": float(np.ravel(cl_metrics.lopez_paz_bwt(a))[-1]),
        "forgetting": float(np.ravel(cl_metrics.forgetting(a))[-1]),
    }


def atomic_write(path, write: Callable[[Path], object], what: str = "file") -> Path:
    """:func:`jacquard_cl_gen.fileio.atomic_write` raising :class:`ResultError`: ``write(tmp)``
    for a temporary name beside ``path``, fsync, rename; a failed write leaves nothing behind."""
    return fileio.atomic_write(path, write, what, ResultError)


def write_json(path, data: dict, what: str = "result JSON") -> Path:
    """Write ``data`` as indented, key-sorted, strict JSON through :func:`atomic_write`
    (timing, sweep status and plan files; a result file goes through :func:`write_result`)."""
    text = json.dumps(_clean_tree(data), indent=2, sort_keys=True, allow_nan=False) + "\n"
    return atomic_write(path, lambda tmp: tmp.write_text(text), what)


def _clean_tree(value):
    if isinstance(value, dict):
        return {str(k): _clean_tree(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [
            _clean_tree(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)
        ]
    return _clean(value)


def build_provenance(build) -> dict:
    """The provenance of a build that a result records (``build`` field): ``build`` (name),
    ``build_version``, ``recipe_sha256``, ``image_size``, ``width_scale``, ``classes``.

    ``build`` is a build folder or ``.h5``, or its :class:`~jacquard_cl_gen.buildfile.BuildInfo`.
    The one builder of this record: the trainer, the recorder and every adapter call it.
    """
    info = build if hasattr(build, "recipe_sha256") else data.info(build)
    return {
        "build": info.name,
        "build_version": info.version,
        "recipe_sha256": info.recipe_sha256,
        "image_size": int(info.image_size),
        "width_scale": float(info.width_scale),
        "classes": list(info.classes),
    }


def _freeze(value):
    """JSON-like values made immutable: dicts -> read-only mappings, lists -> tuples."""
    if isinstance(value, Mapping):
        return MappingProxyType({str(k): _freeze(v) for k, v in value.items()})
    if isinstance(value, (list, tuple, np.ndarray)):
        return tuple(
            _freeze(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)
        )
    return _clean(value)


def _thaw(value):
    """The inverse of :func:`_freeze`: plain dicts and lists, ready for JSON."""
    if isinstance(value, Mapping):
        return {k: _thaw(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [_thaw(v) for v in value]
    return value


def _accuracy(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and 0 <= value <= 1


@dataclasses.dataclass(frozen=True)
class RunResult:
    """One continual-learning run's result: what every producer writes and the report reads.

    Attributes
    ----------
    method : str
        The method's name; Table 1 groups runs by it (one run per method and order).
    order : int or None
        Index of the build's task order trained (None: explicit task ids none of the
        build's orders begins with).
    tasks : tuple of str or None
        Task ids in training order (the matrix columns); None only in files that lack them.
    matrices : mapping metric -> tuple of rows, or None
        One ``(R, T)`` accuracy matrix per :data:`METRIC_NAMES` (fractions in [0, 1]);
        ``R = T`` for a continual run, 1 for offline / joint ones. ``ten_grasp_any`` and
        ``class_accuracy`` may be None (a version 1 file; no class head).
    validation : mapping metric -> tuple
        The selected checkpoint's current-task validation accuracy after each row
        (Figure 6), None where not measured.
    name, label, producer, joint, memory, quick, profile, epochs_per_task, protocol, config,
    decode, build, size, tool_version, python
        Provenance (``docs/training.md``); ``producer`` one of :data:`PRODUCERS`, ``build``
        a :func:`build_provenance` record, ``decode`` a ``DecodeConfig.to_dict()``.
    scenario : mapping or None
        The build's scenario record as :func:`jacquard_cl_gen.data.scenario` returns it (type,
        task labels, class head, tasks); None for the paper's domain-incremental builds.
    anytime : mapping or None
        The online protocol's curve: ``eval_every``, ``batch_size`` and ``points``, each
        ``{"samples", "task", "accuracy": {metric: [fraction or None] * T}}`` (``samples``
        training samples seen so far in the run, ``task`` the position being trained,
        None for the tasks after it); None for epoch-wise runs.
    reference : mapping or None
        ``{metric: [fraction] * T}``: the test accuracy of each task of the order before any
        training (the model at its initialisation), the ``b_j`` of forward transfer; None
        where not measured.
    extra : mapping
        What a producer records beyond the shared fields (the trainer's epoch log and
        device, ``record``'s predictions files, ...), written at the top level as given.
    upgraded_from : int or None
        1 when read from a version 1 file.
    scenario : mapping or None
        The build's scenario record (:func:`jacquard_cl_gen.data.scenario`); None (and absent
        from the file) for the paper's domain-incremental builds.

    Examples
    --------
    >>> result = RunResult(method="mine", order=0, tasks=("T0",),
    ...                    matrices={"one_grasp": [[0.5]], "ten_grasp": [[0.2]]},
    ...                    validation={"one_grasp": [0.4], "ten_grasp": [0.1]})
    >>> RunResult.from_dict(result.to_dict()) == result
    True
    """

    method: str
    order: Optional[int]
    tasks: Optional[tuple]
    matrices: Mapping[str, Any]
    validation: Mapping[str, Any]
    name: Optional[str] = None
    label: Optional[str] = None
    producer: Optional[str] = None
    joint: bool = False
    memory: Optional[bool] = None
    quick: bool = False
    profile: Optional[str] = None
    epochs_per_task: Optional[int] = None
    protocol: Optional[str] = None
    config: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    decode: Optional[Mapping[str, Any]] = None
    build: Optional[Mapping[str, Any]] = None
    size: Optional[int] = None
    tool_version: Optional[str] = None
    python: Optional[str] = None
    scenario: Optional[Mapping[str, Any]] = None
    anytime: Optional[Mapping[str, Any]] = None
    reference: Optional[Mapping[str, Any]] = None
    extra: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    upgraded_from: Optional[int] = None

    def __post_init__(self):
        if not isinstance(self.matrices, Mapping):
            raise ResultError("result: matrices must map metric names to matrices")
        matrices, validation = _filled(
            "result", {"matrices": self.matrices, "validation": self.validation}
        )
        object.__setattr__(self, "matrices", matrices)
        object.__setattr__(self, "validation", validation)
        for field in dataclasses.fields(self):
            object.__setattr__(self, field.name, _freeze(getattr(self, field.name)))
        _check(self, "result")

    @property
    def rows(self) -> int:
        """Matrix rows (training positions recorded)."""
        return len(self.matrices[METRIC_NAMES[0]])

    def summaries(self) -> dict:
        """:func:`summarize_matrices` of the matrices (``metrics`` in the file)."""
        return summarize_matrices(_thaw(self.matrices))

    def to_dict(self) -> dict:
        """The file's content: plain JSON-ready values, ``metrics`` derived from the matrices."""
        out = {"format": FORMAT, "format_version": FORMAT_VERSION}
        for field in dataclasses.fields(self):
            if field.name in _WRITTEN_WHEN_SET and getattr(self, field.name) is None:
                continue  # files without them read, and hash, as before the fields existed
            if field.name not in ("extra", "upgraded_from"):
                out[field.name] = _thaw(getattr(self, field.name))
        out["metrics"] = self.summaries()
        if self.upgraded_from is not None:
            out["upgraded_from"] = self.upgraded_from
        out.update(_thaw(self.extra))
        return out

    @classmethod
    def from_dict(cls, content: Mapping, where: str = "result") -> "RunResult":
        """A result from a file's content (format version 1 or 2), checked.

        Raises
        ------
        ResultError
            One line starting with ``where`` (the file) naming the first key that is wrong.
        """
        if not isinstance(content, Mapping) or content.get("format") != FORMAT:
            raise ResultError(f"{where}: not a jcl-gen training result (format != {FORMAT!r})")
        version = content.get("format_version")
        if isinstance(version, bool) or version not in READ_VERSIONS:
            raise ResultError(
                f"{where}: result format_version {version} "
                f"is not one of {', '.join(map(str, READ_VERSIONS))}"
            )
        content = _upgrade_v1(json.loads(json.dumps(content))) if version == 1 else content
        for key in ("method", "order", "matrices", "validation"):
            if key not in content:
                raise ResultError(f"{where}: result lacks the key {key!r}")
        names = {f.name for f in dataclasses.fields(cls)} - {"extra"}
        fields = {k: v for k, v in content.items() if k in names}
        extra = {
            k: v
            for k, v in content.items()
            if k not in names and k not in ("format", "format_version", "metrics", "extra", "_path")
        }
        fields["matrices"], fields["validation"] = _filled(where, content)
        _check_fields(fields, where)
        return cls(**fields, extra=extra)


#: Fields written only when not None (added after files existed that must keep their bytes).
_WRITTEN_WHEN_SET = ("scenario", "anytime", "reference")


def _upgrade_v1(content: dict) -> dict:
    """A version 1 result in the version 2 vocabulary: ``class`` -> ``class_accuracy``,
    ``ten_grasp_any`` null (v1 did not measure it)."""
    for key in ("matrices", "validation", "final_validation", "metrics"):
        part = content.get(key)
        if isinstance(part, dict) and "class" in part:
            part["class_accuracy"] = part.pop("class")
            part.setdefault("ten_grasp_any", None)
    content["upgraded_from"] = 1
    return content


def _filled(where: str, content: Mapping) -> tuple:
    """(matrices, validation) with an optional metric's absent or null curve filled with nulls."""
    matrices, validation = content["matrices"], content["validation"]
    if not isinstance(matrices, Mapping):
        raise ResultError(f"{where}: matrices must map metric names to matrices")
    if not isinstance(validation, Mapping):
        validation = {}
    rows = matrices.get(METRIC_NAMES[0])
    rows = len(rows) if isinstance(rows, (list, tuple)) else 0
    curves = {}
    for metric in METRIC_NAMES:
        curve = validation.get(metric)
        curves[metric] = [None] * rows if curve is None and metric in OPTIONAL_METRICS else curve
    return {m: matrices.get(m) for m in METRIC_NAMES}, curves


# (field, accepted types, what the error says) of the provenance a reader relies on
_FIELD_TYPES = (
    ("tasks", (list, tuple), "a list of task ids"),
    ("name", (str,), "a string"),
    ("label", (str,), "a string"),
    ("profile", (str,), "a string"),
    ("protocol", (str,), "a string"),
    ("tool_version", (str,), "a string"),
    ("python", (str,), "a string"),
    ("joint", (bool,), "true or false"),
    ("quick", (bool,), "true or false"),
    ("memory", (bool,), "true or false"),
    ("size", (int,), "a number of pixels"),
    ("epochs_per_task", (int,), "a number of epochs"),
    ("config", (Mapping,), "a mapping"),
    ("decode", (Mapping,), "a mapping"),
    ("build", (Mapping,), "a mapping"),
)


def _check(result: RunResult, where: str) -> None:
    """The rules every result obeys, on a constructed (frozen) one."""
    names = {f.name for f in dataclasses.fields(result)}
    taken = sorted(set(result.extra) & (names | {"format", "format_version", "metrics"}))
    if taken:  # to_dict writes extra last: it must not replace what the fields say
        raise ResultError(f"{where}: extra key {taken[0]!r} is a field of the result")
    _check_fields({f.name: getattr(result, f.name) for f in dataclasses.fields(result)}, where)


def _check_fields(fields: Mapping, where: str) -> None:
    method, order = fields.get("method"), fields.get("order")
    if not isinstance(method, str) or not method:
        raise ResultError(f"{where}: method must be a non-empty string")
    if order is not None and (not isinstance(order, int) or isinstance(order, bool)):
        raise ResultError(f"{where}: order must be an order index or null")
    producer = fields.get("producer")
    if producer is not None and producer not in PRODUCERS:
        raise ResultError(f"{where}: producer {producer!r} is not one of {', '.join(PRODUCERS)}")
    for key, kinds, what in _FIELD_TYPES:
        value = fields.get(key)
        if value is not None and (
            not isinstance(value, kinds) or isinstance(value, bool) != (bool in kinds)
        ):
            raise ResultError(f"{where}: {key} must be {what} or null, got {type(value).__name__}")
    tasks = fields.get("tasks")
    if tasks is not None and not all(isinstance(t, str) for t in tasks):
        raise ResultError(f"{where}: tasks must list task ids (strings)")
    matrices = fields["matrices"]
    shapes = {}
    for metric in METRIC_NAMES:
        matrix = matrices.get(metric)
        if matrix is None and metric in OPTIONAL_METRICS:
            continue
        ok = isinstance(matrix, (list, tuple)) and all(
            isinstance(row, (list, tuple)) and all(_accuracy(v) for v in row) for row in matrix
        )
        widths = {len(row) for row in matrix} if ok else set()
        if not ok or len(widths) != 1 or not 1 <= len(matrix) <= min(widths) or 0 in widths:
            raise ResultError(
                f"{where}: matrices.{metric} is not an (R, T) matrix of "
                f"accuracies in [0, 1] with R <= T"
            )
        shapes[metric] = (len(matrix), widths.pop())
    _check_shapes(where, fields, shapes)
    tasks = shapes[METRIC_NAMES[0]][1]
    check_scenario(fields.get("scenario"), where)
    check_anytime(fields.get("anytime"), where, tasks, METRIC_NAMES, OPTIONAL_METRICS)
    _check_reference(fields.get("reference"), where, tasks)


def _check_reference(reference, where: str, tasks: int) -> None:
    """``reference`` maps each metric to one accuracy per task (optional metrics may be null)."""
    if reference is None:
        return
    if not isinstance(reference, Mapping):
        raise ResultError(f"{where}: reference must map metric names to per-task accuracies")
    for metric in METRIC_NAMES:
        values = reference.get(metric)
        if values is None and metric in OPTIONAL_METRICS:
            continue
        if not (
            isinstance(values, (list, tuple))
            and len(values) == tasks
            and all(_accuracy(v) for v in values)
        ):
            raise ResultError(
                f"{where}: reference.{metric} must list {tasks} accuracies in [0, 1], "
                "one per task of the order"
            )


def _is_joint(fields: Mapping) -> bool:
    """A run with one matrix row: marked ``joint``, or the built-in ``offline`` (files written
    before the ``joint`` field). The only place the result file knows a method by name."""
    return fields.get("joint") is True or fields["method"] == "offline"


def _check_shapes(where: str, fields: Mapping, shapes: Dict[str, tuple]) -> None:
    """The matrices, the task list and the validation curves describe one run."""
    first = METRIC_NAMES[0]
    rows, tasks = shapes[first]
    for metric in shapes:
        if shapes[metric] != shapes[first]:
            raise ResultError(
                f"{where}: matrices.{metric} is {shapes[metric][0]}x{shapes[metric][1]} "
                f"but matrices.{first} is {rows}x{tasks}; the matrices of one run "
                f"must agree"
            )
    expected_rows = 1 if _is_joint(fields) else tasks
    if rows != expected_rows:
        raise ResultError(
            f"{where}: method {fields['method']} must have {expected_rows} matrix "
            f"row(s) for {tasks} tasks, has {rows}"
        )
    listed = fields.get("tasks")
    if isinstance(listed, (list, tuple)) and len(listed) != tasks:
        raise ResultError(f"{where}: {len(listed)} task ids but {tasks} matrix columns")
    validation = fields["validation"]
    for metric in METRIC_NAMES:
        curve = validation.get(metric)
        if (
            not isinstance(curve, (list, tuple))
            or len(curve) != rows
            or not all(v is None or _accuracy(v) for v in curve)
        ):
            raise ResultError(
                f"{where}: validation.{metric} must list {rows} value(s) "
                f"(accuracies in [0, 1] or null), one per matrix row"
            )


def write_result(path, result: RunResult) -> Path:
    """Write ``result`` to ``path``: indented, key-sorted, strict JSON, through
    :func:`atomic_write` (temporary name, fsync, rename; never over a non-regular file).
    The one writer of result files."""
    if not isinstance(result, RunResult):
        raise TypeError(f"write_result takes a RunResult, got {type(result).__name__}")
    return write_json(path, result.to_dict())


def read_result(path) -> RunResult:
    """The result file at ``path`` (version 1 or 2), checked; one-line error naming the file.

    Raises
    ------
    ResultError
        Not a regular file, not JSON, not a result, or a key that breaks the schema.
    """
    path = Path(path)
    text = fileio.read_regular_text(path, "result JSON", ResultError)  # a FIFO or device: refused
    try:
        content = json.loads(text)
    except RecursionError:  # [[[[...]]]] nested deeper than Python's stack
        raise ResultError(f"{path}: not a result JSON (nested too deeply)") from None
    except ValueError as exc:
        raise ResultError(
            f"{path}: not a readable result JSON ({exc.__class__.__name__})"
        ) from None
    if isinstance(content, dict):  # the fields report prints or compares, named one by one
        check_result_fields(content, str(path))
    return RunResult.from_dict(content, str(path))


def collect_runs(paths) -> List[tuple]:
    """``(path, RunResult)`` of every result file in ``paths`` (files, and ``*.json`` directly
    inside each folder), each read by :func:`read_result`, sorted by method, order, path.

    The reader ``jcl-gen report`` calls (through :func:`collect_results`); one table compares
    runs over the same number of tasks, so files of one scenario (:func:`scenario_type`) over
    different numbers are refused here.

    Raises
    ------
    ResultError
        No such file or folder, no result in them, a file that is not a result, or runs over
        different numbers of tasks (one line naming the files).
    """
    files: List[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            files.extend(sorted(q for q in p.glob("*.json") if not q.name.startswith(".")))
        elif p.is_file():
            files.append(p)
        else:
            raise ResultError(f"{p}: no such result file or folder")
    if not files:
        raise ResultError(f"no result JSONs in {', '.join(map(str, paths))}")
    runs = [(f, read_result(f)) for f in files]
    widths: Dict[str, Dict[int, str]] = {}  # per scenario: its tables are apart
    for f, run in runs:
        scenario = widths.setdefault(scenario_type(run.scenario), {})
        scenario.setdefault(len(run.matrices[METRIC_NAMES[0]][0]), str(f))
    for scenario in widths.values():
        if len(scenario) > 1:
            (n1, f1), (n2, f2) = sorted(scenario.items())[:2]
            raise ResultError(
                f"{f2}: {n2} tasks, but {f1} has {n1}; report runs over the same tasks only"
            )
    # an order given as a task list that is none of the build's has order null: first
    return sorted(
        runs, key=lambda fr: (fr[1].method, -1 if fr[1].order is None else fr[1].order, str(fr[0]))
    )


def scenario_type(scenario: Optional[Mapping]) -> str:
    """The scenario a result belongs to in a report: its record's ``type``, or
    ``"domain-incremental"`` (the paper's) for a result without one."""
    if scenario is None:
        return DEFAULT_SCENARIO
    return str(scenario.get("type"))


def collect_results(paths) -> List[dict]:
    """:func:`collect_runs` as the report's dicts: each :meth:`RunResult.to_dict` with
    ``_path``, the file it came from."""
    return [{**run.to_dict(), "_path": str(path)} for path, run in collect_runs(paths)]


def summarize_matrices(matrices: Dict[str, list]) -> dict:
    """:func:`cl_summary` for each accuracy matrix, keyed like ``matrices`` (None for a null one)."""
    return {
        name: None if matrices.get(name) is None else cl_summary(matrices[name])
        for name in METRIC_NAMES
    }
