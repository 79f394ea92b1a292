"""Checking recipe values: types, ranges, known keys; one-line errors naming file, line and key."""

from __future__ import annotations

import dataclasses
import decimal
import difflib
import math
import re

from jacquard_cl_gen.errors import RecipeError
from jacquard_cl_gen.recipe.yamltree import Tree, format_path

_HEX_COLOR = re.compile(r"^#([0-9a-fA-F]{6})$")
#: A number in exponent notation as YAML 1.2 reads it. PyYAML follows YAML 1.1, which needs a dot
#: and a signed exponent (``1.0e+9``), so ``1e9`` or ``2.5e3`` written in a recipe arrive as strings.
_EXPONENT_NUMBER = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)[eE][-+]?[0-9]+")
_NUMBER = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?")
#: How YAML 1.2 (and docs/recipes.md) write a boolean; YAML 1.1 also reads yes/no/on/off/y/n.
_BOOLEAN_WORDS = ("true", "false", "True", "False", "TRUE", "FALSE")


def suggestion(word: str, options) -> str:
    """`` (did you mean 'x'?)`` for the nearest option, or ``""``."""
    close = difflib.get_close_matches(str(word), [str(o) for o in options], n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def type_name(value) -> str:
    return {
        dict: "a mapping",
        list: "a list",
        str: "a string",
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        type(None): "null",
    }.get(type(value), type(value).__name__)


class Context:
    """The file being checked and its key lines; builds the errors."""

    def __init__(self, filename: str, tree: Tree):
        self.filename = filename
        self.tree = tree

    def error(self, path: tuple, message: str) -> RecipeError:
        line = self.tree.line(path)
        where = f"{self.filename}:{line}" if line is not None else self.filename
        return RecipeError(f"{where}: {format_path(path)}: {message}")

    # -- containers ---------------------------------------------------------------------------
    def mapping(self, value, path: tuple, allowed, required=()) -> dict:
        """``value`` as a mapping with only ``allowed`` keys and every ``required`` key."""
        if not isinstance(value, dict):
            raise self.error(path, f"must be a mapping, got {type_name(value)}")
        allowed = list(allowed)
        for key in value:
            if key not in allowed:
                raise self.error(path + (key,), f"unknown key '{key}'{suggestion(key, allowed)}")
        for key in required:
            if key not in value:
                raise self.error(path, f"missing required key '{key}'")
        return value

    def sequence(self, value, path: tuple, min_length: int = 0) -> list:
        if not isinstance(value, list):
            raise self.error(path, f"must be a list, got {type_name(value)}")
        if len(value) < min_length:
            raise self.error(path, f"needs at least {min_length} item(s), got {len(value)}")
        return value

    # -- scalars ------------------------------------------------------------------------------
    def string(
        self,
        value,
        path: tuple,
        pattern: str | None = None,
        what: str = "",
        max_length: int | None = None,
    ) -> str:
        if not isinstance(value, str):
            hint = (
                " (quote it)"
                if isinstance(value, (int, float)) and not isinstance(value, bool)
                else ""
            )
            raise self.error(path, f"must be a string, got {type_name(value)}{hint}")
        if not value.strip():
            raise self.error(path, "must not be empty")
        if max_length is not None and len(value) > max_length:
            raise self.error(path, f"is {len(value)} characters long, at most {max_length} allowed")
        if pattern is not None and re.fullmatch(pattern, value) is None:
            raise self.error(path, f"'{value}' is not {what or 'valid'}")
        return value

    def choice(self, value, path: tuple, choices) -> str:
        if not isinstance(value, str) or value not in choices:
            shown = "', '".join(choices)
            raise self.error(
                path,
                f"unknown value {value!r}, expected one of '{shown}'{suggestion(value, choices)}",
            )
        return value

    def boolean(self, value, path: tuple) -> bool:
        if not isinstance(value, bool):
            raise self.error(path, f"must be true or false, got {type_name(value)}")
        written = self.tree.raw.get(path)
        if written is not None and written not in _BOOLEAN_WORDS:
            raise self.error(path, f"write true or false, not {written!r}")
        return value

    def number(
        self, value, path: tuple, lo=None, hi=None, *, integer: bool = False, lo_open: bool = False
    ):
        """An int (``integer``) or a finite number within ``[lo, hi]`` (``(lo, hi]`` if ``lo_open``).

        An unquoted ``1e9`` or ``2.5e-3`` (a string to YAML 1.1) is read as the number it writes;
        for an integer it must be a whole number (``1e3`` is 1000).
        """
        if isinstance(value, str) and path in self.tree.plain and _EXPONENT_NUMBER.fullmatch(value):
            exact = decimal.Decimal(value)
            value = int(exact) if integer and exact == exact.to_integral_value() else float(exact)
        ok = isinstance(value, int) if integer else isinstance(value, (int, float))
        if isinstance(value, bool) or not ok:
            quoted = isinstance(value, str) and _NUMBER.fullmatch(value.strip()) is not None
            raise self.error(
                path,
                f"must be {'an integer' if integer else 'a number'}, "
                f"got {type_name(value)} {value!r}"
                f"{' (a number in quotes is a string: remove the quotes)' if quoted else ''}",
            )
        if not integer and not math.isfinite(value):
            raise self.error(path, f"must be finite, got {value!r}")
        low_bad = lo is not None and (value <= lo if lo_open else value < lo)
        if low_bad or (hi is not None and value > hi):
            low = "" if lo is None else (f"> {lo}" if lo_open else f">= {lo}")
            high = "" if hi is None else f"<= {hi}"
            raise self.error(
                path, f"must be {' and '.join(b for b in (low, high) if b)}, got {value!r}"
            )
        return int(value) if integer else float(value)

    def color(self, value, path: tuple) -> tuple[int, int, int]:
        """``[r, g, b]`` integers 0..255 or ``"#rrggbb"``."""
        if isinstance(value, str):
            match = _HEX_COLOR.match(value)
            if match is None:
                raise self.error(path, f"colour {value!r} is not '#rrggbb' or [r, g, b]")
            digits = match.group(1)
            return tuple(int(digits[i : i + 2], 16) for i in (0, 2, 4))
        if not isinstance(value, list) or len(value) != 3:
            raise self.error(path, f"a colour is [r, g, b] (0..255) or '#rrggbb', got {value!r}")
        return tuple(self.number(c, path + (i,), 0, 255, integer=True) for i, c in enumerate(value))


# -- frozen dataclasses described by field metadata --------------------------------------------
def param(
    default=dataclasses.MISSING,
    kind: str = "float",
    lo=None,
    hi=None,
    *,
    lo_open=False,
    choices=None,
    spec=None,
    user: bool = True,
    record: bool = False,
    unit: str = "",
):
    """A dataclass field whose metadata says how to read it from a recipe.

    ``user=False`` fields are filled by the parser (resolved paths, file hashes), not read from
    the recipe; ``record=True`` keeps such a field in :func:`to_json` anyway. ``unit`` (``"px"``,
    ``"K"``, ...) is written after the value where the operations are described in words.
    """
    return dataclasses.field(
        default=default,
        metadata=dict(
            kind=kind,
            lo=lo,
            hi=hi,
            lo_open=lo_open,
            choices=choices,
            spec=spec,
            user=user,
            record=record,
            unit=unit,
        ),
    )


def user_fields(cls) -> list:
    return [f for f in dataclasses.fields(cls) if f.metadata.get("user", True)]


def read_params(ctx: Context, cls, value, path: tuple, extra_keys=(), given=None):
    """Build ``cls`` from a recipe mapping using each field's ``param`` metadata."""
    given = dict(given or {})
    names = [f.name for f in user_fields(cls)]
    required = [
        f.name for f in user_fields(cls) if f.default is dataclasses.MISSING and f.name not in given
    ]
    value = ctx.mapping({} if value is None else value, path, names + list(extra_keys), required)
    kwargs = dict(given)
    for f in user_fields(cls):
        if f.name in value:
            kwargs[f.name] = read_value(ctx, f.metadata, value[f.name], path + (f.name,))
    return cls(**kwargs)


def read_value(ctx: Context, meta, value, path: tuple):
    kind = meta["kind"]
    if kind in ("float", "int"):
        return ctx.number(
            value, path, meta["lo"], meta["hi"], integer=kind == "int", lo_open=meta["lo_open"]
        )
    if kind == "bool":
        return ctx.boolean(value, path)
    if kind == "color":
        return ctx.color(value, path)
    if kind == "colors":
        items = ctx.sequence(value, path, min_length=2)
        return tuple(ctx.color(c, path + (i,)) for i, c in enumerate(items))
    if kind == "pair":
        if not isinstance(value, list) or len(value) != 2:
            raise ctx.error(path, f"must be a pair [x, y], got {value!r}")
        return tuple(
            ctx.number(v, path + (i,), meta["lo"], meta["hi"]) for i, v in enumerate(value)
        )
    if kind == "path":
        return ctx.string(value, path)
    if kind == "choice":
        return ctx.choice(value, path, meta["choices"])
    if kind == "spec":
        return None if value is None else read_params(ctx, meta["spec"], value, path)
    raise AssertionError(f"unknown field kind {kind}")


def to_json(value):
    """A spec dataclass (or value) as JSON-ready dicts / lists / numbers, user fields only."""
    if dataclasses.is_dataclass(value):
        data = {}
        if hasattr(type(value), "family"):
            data["family"] = type(value).family
        for f in dataclasses.fields(value):
            if f.metadata.get("user", True) or f.metadata.get("record", False):
                data[f.name] = to_json(getattr(value, f.name))
        return data
    if isinstance(value, (tuple, list)):
        return [to_json(v) for v in value]
    return value
