"""The result file of one continual-learning run: writing, reading, CL metrics. Torch-free.

Every producer writes it (the trainer, :class:`~jacquard_cl_gen.score.recorder.Recorder`,
Avalanche's result plugin, ``jcl-gen record``) and ``jcl-gen report`` reads it, so it lives
here, below all of them.

Schema (``format = "jacquard-cl-train-result"``, ``format_version = 2``) is
documented in ``docs/training.md``. Accuracies are fractions in [0, 1];
``matrices[m][i][j]`` = accuracy on the test set of the task at position j
after training positions 0..i (one row for ``offline`` and joint runs). The
matrices are named as the score file names them (:data:`METRIC_NAMES`);
version 1 files (``class`` for ``class_accuracy``, no ``ten_grasp_any``) are
read and upgraded in memory, so older results still report.
"""

import json
from pathlib import Path
from typing import Callable, Dict, List

import numpy as np

from .. import fileio
from ..errors import ResultError

FORMAT = "jacquard-cl-train-result"
FORMAT_VERSION = 2
#: Accuracy matrices of a result, the score file's names (``jcl-gen score -o``).
METRIC_NAMES = ("one_grasp", "ten_grasp", "ten_grasp_any", "class_accuracy")
#: Matrices a result may leave ``null``: a method without a class head, a version 1 file.
OPTIONAL_METRICS = ("ten_grasp_any", "class_accuracy")
READ_VERSIONS = (1, 2)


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


def atomic_write(path, write: Callable[[Path], None], what: str = "file") -> Path:
    """:func:`jacquard_cl_gen.fileio.atomic_write` raising :class:`ResultError`: ``write(tmp)``
    for a temporary name beside ``path``, fsync, rename; a failed write leaves nothing behind."""
    return fileio.atomic_write(path, write, what, ResultError)


def write_json(path, data: dict, what: str = "result JSON") -> Path:
    """Write ``data`` as indented, key-sorted, strict JSON through :func:`atomic_write`."""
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


def _upgrade_v1(data: dict) -> dict:
    """A version 1 result in the version 2 vocabulary: ``class`` -> ``class_accuracy``,
    ``ten_grasp_any`` null (v1 did not measure it)."""
    for key in ("matrices", "validation", "final_validation", "metrics"):
        part = data.get(key)
        if isinstance(part, dict) and "class" in part:
            part["class_accuracy"] = part.pop("class")
            part.setdefault("ten_grasp_any", None)
    data["format_version"] = FORMAT_VERSION
    data["upgraded_from"] = 1
    return data


def read_result(path) -> dict:
    """Load one result JSON (version 1 or 2); one-line error naming the file when it is not one."""
    path = Path(path)
    text = fileio.read_regular_text(path, "result JSON", ResultError)  # a FIFO or device: refused
    try:
        data = json.loads(text)
    except RecursionError:  # [[[[...]]]] nested deeper than Python's stack
        raise ResultError(f"{path}: not a result JSON (nested too deeply)") from None
    except ValueError as exc:
        raise ResultError(
            f"{path}: not a readable result JSON ({exc.__class__.__name__})"
        ) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ResultError(f"{path}: not a jcl-gen training result (format != {FORMAT!r})")
    if data.get("format_version") not in READ_VERSIONS:
        raise ResultError(
            f"{path}: result format_version {data.get('format_version')} "
            f"is not one of {', '.join(map(str, READ_VERSIONS))}"
        )
    if data["format_version"] == 1:
        data = _upgrade_v1(data)
    for key in ("method", "order", "matrices", "validation"):
        if key not in data:
            raise ResultError(f"{path}: result lacks the key {key!r}")
    if not isinstance(data["method"], str) or not data["method"]:
        raise ResultError(f"{path}: method must be a non-empty string")
    if data["order"] is not None and (
        not isinstance(data["order"], int) or isinstance(data["order"], bool)
    ):
        raise ResultError(f"{path}: order must be an order index or null")
    if not isinstance(data["matrices"], dict):
        raise ResultError(f"{path}: matrices must map metric names to matrices")
    shapes = {}
    for metric in METRIC_NAMES:
        matrix = data["matrices"].get(metric)
        if matrix is None and metric in OPTIONAL_METRICS:
            data["matrices"][metric] = None
            continue
        try:
            a = np.asarray(matrix, dtype=np.float64)
        except (TypeError, ValueError):
            a = np.zeros(0)
        if a.ndim != 2 or not 1 <= a.shape[0] <= a.shape[1] or not np.all((a >= 0) & (a <= 1)):
            raise ResultError(
                f"{path}: matrices.{metric} is not an (R, T) matrix of "
                f"accuracies in [0, 1] with R <= T"
            )
        shapes[metric] = a.shape
    _check_shapes(path, data, shapes)
    return data


def _check_shapes(path, data: dict, shapes: Dict[str, tuple]) -> None:
    """The matrices, the task list and the validation curves describe one run."""
    first = METRIC_NAMES[0]
    rows, tasks = shapes[first]
    for metric in shapes:
        if shapes[metric] != shapes[first]:
            raise ResultError(
                f"{path}: matrices.{metric} is {shapes[metric][0]}x{shapes[metric][1]} "
                f"but matrices.{first} is {rows}x{tasks}; the matrices of one run "
                f"must agree"
            )
    joint = data["method"] == "offline" or data.get("joint") is True
    expected_rows = 1 if joint else tasks
    if rows != expected_rows:
        raise ResultError(
            f"{path}: method {data['method']} must have {expected_rows} matrix "
            f"row(s) for {tasks} tasks, has {rows}"
        )
    if isinstance(data.get("tasks"), list) and len(data["tasks"]) != tasks:
        raise ResultError(f"{path}: {len(data['tasks'])} task ids but {tasks} matrix columns")
    validation = data["validation"] if isinstance(data["validation"], dict) else {}
    for metric in METRIC_NAMES:
        curve = validation.get(metric)
        if curve is None and metric in OPTIONAL_METRICS:
            validation[metric] = [None] * rows
            continue
        if (
            not isinstance(curve, list)
            or len(curve) != rows
            or not all(v is None or (isinstance(v, (int, float)) and 0 <= v <= 1) for v in curve)
        ):
            raise ResultError(
                f"{path}: validation.{metric} must list {rows} value(s) "
                f"(accuracies in [0, 1] or null), one per matrix row"
            )


def collect_results(paths) -> List[dict]:
    """Result JSONs from files and folders (``*.json`` directly inside each folder), sorted."""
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
    results = [read_result(f) for f in files]
    for r, f in zip(results, files):
        r.setdefault("_path", str(f))
    widths = {}
    for r in results:  # one table compares runs over the same number of tasks
        widths.setdefault(len(r["matrices"]["one_grasp"][0]), r["_path"])
    if len(widths) > 1:
        (n1, f1), (n2, f2) = sorted(widths.items())[:2]
        raise ResultError(
            f"{f2}: {n2} tasks, but {f1} has {n1}; report runs over the same tasks only"
        )
    # an order given as a task list that is none of the build's has order null: first
    return sorted(
        results, key=lambda r: (r["method"], -1 if r["order"] is None else r["order"], r["_path"])
    )


def summarize_matrices(matrices: Dict[str, list]) -> dict:
    """:func:`cl_summary` for each accuracy matrix, keyed like ``matrices`` (None for a null one)."""
    return {
        name: None if matrices.get(name) is None else cl_summary(matrices[name])
        for name in METRIC_NAMES
    }
