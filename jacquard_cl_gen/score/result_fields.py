"""The provenance fields of a result file that ``jcl-gen report`` prints or compares, checked.

Result files are shared, so they are hostile input. A field of the wrong type (``build.classes``
``[1, 2, 3]``, ``tasks`` ``5``, ``memory`` ``[true]``) must give one line naming the file and the
field, not a traceback from deep inside the report; and a text that reaches Table 1, its CSV or
Figure 6 must be one short line (a 10 MB label kept matplotlib's legend busy for minutes). The
reader of result files (:func:`.results.read_result`) checks the matrices; this module checks
the rest of what the report reads, so that :func:`check_result_fields` can be called from that
reader as it stands.

Torch-free; nothing here changes the result.
"""

import math
import re
from typing import Any, Callable, Mapping, Optional, Tuple

from ..errors import ResultError

#: The longest text (a label, a method, a build name, ...) a result may hand to the report.
MAX_TEXT = 200
#: The most classes a build record may list.
MAX_CLASSES = 1000

_SHA256 = re.compile(r"[0-9a-f]{64}")
_SCENARIO_NAME = re.compile(r"[a-z0-9][a-z0-9-]{0,63}")


def _text(value) -> bool:
    return isinstance(value, str) and len(value) <= MAX_TEXT and value.isprintable()


def _whole(low: int) -> Callable[[Any], bool]:
    return lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= low


def _positive_number(value) -> bool:
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(value)
        and value > 0
    )


def _texts(limit: int) -> Callable[[Any], bool]:
    return lambda v: isinstance(v, list) and len(v) <= limit and all(map(_text, v))


TEXT = f"one line of at most {MAX_TEXT} printable characters"

#: (dotted field, test, what it must be) for the fields report reads; absent or null passes.
RULES: Tuple[Tuple[str, Callable[[Any], bool], str], ...] = (
    ("method", _text, TEXT),
    ("label", _text, TEXT),
    ("profile", _text, TEXT),
    ("tool_version", _text, TEXT),
    ("quick", lambda v: isinstance(v, bool), "true or false"),
    ("joint", lambda v: isinstance(v, bool), "true or false"),
    ("memory", lambda v: isinstance(v, bool), "true or false"),
    ("tasks", _texts(10_000), f"a list of task ids ({TEXT} each)"),
    ("size", _whole(1), "a number of pixels (a whole number >= 1)"),
    ("epochs_per_task", _whole(0), "a number of epochs (a whole number >= 0)"),
    ("config", lambda v: isinstance(v, Mapping), "an object"),
    ("config.seed", _whole(-(2**63)), "a whole number"),
    ("config.epochs", _whole(0), "a number of epochs (a whole number >= 0)"),
    ("build", lambda v: isinstance(v, Mapping), "an object (the build record)"),
    ("build.build", _text, TEXT),
    ("build.build_version", _text, TEXT),
    (
        "build.recipe_sha256",
        lambda v: isinstance(v, str) and bool(_SHA256.fullmatch(v)),
        "64 hex digits",
    ),
    ("build.image_size", _whole(1), "a number of pixels (a whole number >= 1)"),
    ("build.width_scale", _positive_number, "a number > 0 (pixels)"),
    (
        "build.classes",
        _texts(MAX_CLASSES),
        f"a list of at most {MAX_CLASSES} class names ({TEXT} each)",
    ),
)


#: The fields of :data:`RULES` that list texts.
_TEXT_LISTS = ("tasks", "build.classes")


def _field(content: Mapping, dotted: str) -> Optional[Any]:
    """The value at ``a.b`` (None where a part is absent, or ``a`` is not an object)."""
    value: Any = content
    for part in dotted.split("."):
        if not isinstance(value, Mapping):
            return None
        value = value.get(part)
    return value


def _got(value) -> str:
    """What a value is, in the words of JSON, short whatever its size."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        if len(value) > MAX_TEXT:
            return f"a string of {len(value)} characters"
        return (
            "a string with a line break or control character"
            if not value.isprintable()
            else "a string"
        )
    if isinstance(value, (int, float)):
        return f"{value!r}" if abs(value) < 1e15 else "a number"  # -5, 1.5; not 10**4000
    if isinstance(value, Mapping):
        return "an object"
    if isinstance(value, list):
        return f"a list of {len(value)}" if len(value) > MAX_CLASSES else "a list"
    if value is None:
        return "null"
    return type(value).__name__


def check_result_fields(content: Mapping, where: str) -> None:
    """Refuse a result whose provenance fields (:data:`RULES`) have the wrong type or size.

    Parameters
    ----------
    content : mapping
        A result file's content, as read (a dict of JSON values).
    where : str
        The file, at the start of the message.

    Raises
    ------
    ResultError
        ``r.json: build.classes[0] must be one line of at most 200 printable characters,
        got a number``: the first field that is wrong.

    Examples
    --------
    >>> check_result_fields({"method": "mine", "label": "My method", "memory": True}, "r.json")
    >>> check_result_fields({"method": "mine", "memory": [True]}, "r.json")
    Traceback (most recent call last):
    ...
    jacquard_cl_gen.errors.ResultError: r.json: memory must be true or false, got a list
    """
    for dotted, test, what in RULES:
        value = _field(content, dotted)
        if value is None or test(value):
            continue
        if dotted in _TEXT_LISTS and isinstance(value, list):  # name the item that is wrong
            bad = next((i for i, item in enumerate(value) if not _text(item)), None)
            if bad is not None:
                raise ResultError(
                    f"{where}: {dotted}[{bad}] must be {TEXT}, got {_got(value[bad])}"
                )
        raise ResultError(f"{where}: {dotted} must be {what}, got {_got(value)}")


# -- the scenario and the anytime curve (checked on construction and on reading) ----------------

#: The class heads a scenario record may name (``docs/scenarios.md``).
CLASS_HEADS = ("all", "seen", "per-task")
#: The most tasks a scenario record may list.
MAX_TASKS = 10_000
#: The most points an anytime curve may hold.
MAX_POINTS = 100_000
#: What report calls a result without a scenario (the paper's benchmark).
DEFAULT_SCENARIO = "domain-incremental"


def _sequence(value) -> bool:
    return isinstance(value, (list, tuple))


def _fraction(value) -> bool:
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(value)
        and 0 <= value <= 1
    )


def check_scenario(scenario, where: str) -> None:
    """Refuse a result's ``scenario`` (the build's record, ``data.scenario(build)``) that the
    report could not group by: ``type`` a scenario name (``[a-z0-9][a-z0-9-]*``, at most 64:
    the report names its files after it), ``class_head`` one of
    :data:`CLASS_HEADS`, ``task_labels`` two flags, ``tasks`` at most :data:`MAX_TASKS` task
    records whose ``classes`` list at most :data:`MAX_CLASSES` labels. Null passes.

    Examples
    --------
    >>> check_scenario({"type": "class-incremental", "class_head": "seen"}, "r.json")
    >>> check_scenario({"type": "class-incremental", "class_head": "two"}, "r.json")
    Traceback (most recent call last):
    ...
    jacquard_cl_gen.errors.ResultError: r.json: scenario.class_head must be one of all, seen, per-task, got a string
    """
    if scenario is None:
        return
    if not isinstance(scenario, Mapping):
        raise ResultError(f"{where}: scenario must be an object (the build's scenario record)")
    kind = scenario.get("type")
    if not isinstance(kind, str) or not _SCENARIO_NAME.fullmatch(kind):
        # the report names files after it: no path, no surprise characters
        raise ResultError(
            f"{where}: scenario.type must be a scenario name (lower-case letters, digits and "
            f"'-', at most 64), got {_got(kind)}"
        )
    head = scenario.get("class_head")
    if head is not None and head not in CLASS_HEADS:
        raise ResultError(
            f"{where}: scenario.class_head must be one of {', '.join(CLASS_HEADS)}, got {_got(head)}"
        )
    labels = scenario.get("task_labels")
    if labels is not None and not (
        isinstance(labels, Mapping) and all(isinstance(v, bool) for v in labels.values())
    ):
        raise ResultError(f"{where}: scenario.task_labels must map train and test to true or false")
    tasks = scenario.get("tasks")
    if tasks is None:
        return
    if not isinstance(tasks, Mapping) or len(tasks) > MAX_TASKS:
        raise ResultError(
            f"{where}: scenario.tasks must be an object of at most {MAX_TASKS} tasks, got {_got(tasks)}"
        )
    for task_id, task in tasks.items():
        classes = task.get("classes") if isinstance(task, Mapping) else None
        if (
            not _text(task_id)
            or not isinstance(task, Mapping)
            or (
                classes is not None
                and not (
                    _sequence(classes)
                    and len(classes) <= MAX_CLASSES
                    and all(_whole(0)(label) for label in classes)
                )
            )
        ):
            raise ResultError(
                f"{where}: scenario.tasks.{str(task_id)[:MAX_TEXT]} must be an object whose "
                f"classes list at most {MAX_CLASSES} class labels (whole numbers >= 0)"
            )


def check_anytime(
    anytime, where: str, tasks: Optional[int], metrics: Tuple[str, ...], optional=()
) -> None:
    """Refuse a result's ``anytime`` curve (the online protocol's) that is not one the report
    can draw and integrate.

    ``{"eval_every": N, "batch_size": B, "points": [{"samples", "task", "accuracy"}, ...]}``:
    ``N``, ``B`` whole numbers >= 1; at most :data:`MAX_POINTS` points, ``samples`` (training
    samples seen, cumulative) and ``task`` (position in the order, ``0 <= task < tasks``) never
    decreasing; ``accuracy`` maps each of ``metrics`` to ``tasks`` values, fractions in [0, 1]
    for the tasks seen (``j <= task``) and null for the others (a metric of ``optional`` may be
    null or absent as a whole). Null passes.
    """
    if anytime is None:
        return
    name = f"{where}: anytime"
    if not isinstance(anytime, Mapping):
        raise ResultError(f"{name} must be an object (eval_every, batch_size, points)")
    for key in ("eval_every", "batch_size"):
        if not _whole(1)(anytime.get(key)):
            raise ResultError(
                f"{name}.{key} must be a whole number >= 1, got {_got(anytime.get(key))}"
            )
    points: Any = anytime.get("points")
    if not _sequence(points) or not 1 <= len(points) <= MAX_POINTS:
        raise ResultError(f"{name}.points must list 1 to {MAX_POINTS} points, got {_got(points)}")
    last: Tuple[int, int] = (0, 0)
    for k, point in enumerate(points):
        here = f"{name}.points[{k}]"
        if not isinstance(point, Mapping):
            raise ResultError(f"{here} must be an object (samples, task, accuracy)")
        samples: Any = point.get("samples")
        task: Any = point.get("task")
        if not _whole(0)(samples) or not _whole(0)(task) or (tasks is not None and task >= tasks):
            raise ResultError(
                f"{here}: samples must be a whole number >= 0 and task a position in the "
                f"order (0 to {'T-1' if tasks is None else tasks - 1})"
            )
        if samples < last[0] or task < last[1]:
            raise ResultError(f"{here}: samples and task must never decrease along the curve")
        last = (samples, task)
        _check_point_accuracy(point.get("accuracy"), here, task, tasks, metrics, optional)


def _check_point_accuracy(accuracy, here: str, task: int, tasks, metrics, optional) -> None:
    if not isinstance(accuracy, Mapping):
        raise ResultError(f"{here}: accuracy must map metric names to per-task accuracies")
    for metric in metrics:
        values: Any = accuracy.get(metric)
        if values is None and metric in optional:
            continue
        ok = (
            _sequence(values)
            and (tasks is None or len(values) == tasks)
            and all(_fraction(v) if j <= task else v is None for j, v in enumerate(values))
        )
        if not ok:
            raise ResultError(
                f"{here}: accuracy.{metric} must list one value per task of the order: "
                f"accuracies in [0, 1] for tasks 0..{task} (seen), null after"
            )
