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
