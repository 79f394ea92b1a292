"""YAML text → plain Python values plus the line of every key, for error messages.

PyYAML's composer gives nodes with ``start_mark``; we construct the values
ourselves so that each key path (``("tasks", 3, "background", "family")``)
remembers its 1-based line, and each scalar its text exactly as written
(WordNet offsets such as ``02691156`` must not go through YAML's int rules).
"""

from __future__ import annotations

import re

import yaml

from jacquard_cl_gen.errors import RecipeError


class Tree:
    """Values of a YAML document with the source line and raw text of every path."""

    def __init__(self, value, lines: dict, raw: dict, plain=frozenset()):
        self.value = value
        self.lines = lines  # path tuple -> 1-based line
        self.raw = raw  # path tuple -> scalar text as written
        self.plain = plain  # paths of the scalars written without quotes

    def line(self, path: tuple):
        """Line of ``path``, or of its nearest ancestor that has one (``None`` for the document)."""
        path = tuple(path)
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return self.lines.get((), None)


#: Most values (mappings, lists and scalars, each alias use counted again) one recipe may expand
#: to. The default recipe has about 200; the cap stops "billion laughs" alias bombs early.
MAX_VALUES = 100_000
#: Deepest nesting of mappings and lists (the default recipe nests 5 deep).
MAX_DEPTH = 64

_SURROGATE = re.compile("[\ud800-\udfff]")
_CORE = "tag:yaml.org,2002:"
#: Tags a recipe may carry (all of them implicit in plain YAML): anything else, such as
#: ``!!python/object/apply:...`` or a custom ``!secret``, is refused by name.
_ALLOWED_TAGS = {
    _CORE + t for t in ("str", "int", "float", "bool", "null", "map", "seq", "timestamp")
}


def parse_yaml(text: str, filename: str) -> Tree:
    """Compose and construct one YAML document.

    Aliases are expanded (each use counts), at most :data:`MAX_VALUES` values and
    :data:`MAX_DEPTH` levels; a recursive alias, a tag outside plain YAML, a non-scalar key
    and a NUL or lone surrogate in a string are refused.

    Raises
    ------
    RecipeError
        Malformed YAML (one line with the line number), several documents, or one of the
        refusals above (naming the line and key path).
    """
    bad = _SURROGATE.search(text)
    if bad:  # only from a str built in Python: a file read as UTF-8 cannot hold one
        line = text.count("\n", 0, bad.start()) + 1
        raise RecipeError(
            f"{filename}:{line}: holds a lone surrogate \\u{ord(bad.group()):04x} "
            "(not valid Unicode text)"
        )
    loader = _DepthLimitedLoader(text)
    try:
        node = loader.get_single_node()
        builder = _Builder(loader, filename)
        value = builder.construct(node, ()) if node is not None else None
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        where = f"{filename}:{mark.line + 1}" if mark is not None else filename
        problem = error.problem or "invalid YAML"
        if error.context:
            problem += f" ({error.context})"
        raise RecipeError(f"{where}: malformed YAML: {problem}") from None
    except yaml.YAMLError as error:
        raise RecipeError(f"{filename}: malformed YAML: {str(error).splitlines()[0]}") from None
    finally:
        loader.dispose()
    return Tree(value, builder.lines, builder.raw, frozenset(builder.plain))


def format_path(path: tuple) -> str:
    """``("tasks", 3, "background", "family")`` → ``"tasks[3].background.family"``."""
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text or "(top level)"


class _DepthLimitedLoader(yaml.SafeLoader):
    """PyYAML's safe loader whose (recursive) composer stops at :data:`MAX_DEPTH` levels.

    Without the bound, ``[[[[...]]]]`` 5000 deep in a recipe is a RecursionError traceback.
    """

    _depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise yaml.MarkedYAMLError(
                    problem=f"nested more than {MAX_DEPTH} levels deep",
                    problem_mark=self.peek_event().start_mark,
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _tag_name(tag: str) -> str:
    """``tag:yaml.org,2002:python/name`` -> ``!!python/name`` (as a user writes it)."""
    return "!!" + tag[len(_CORE) :] if tag.startswith(_CORE) else tag


def _bad_text(value: str):
    """What is wrong with a string HDF5 and UTF-8 cannot store, or ``None``."""
    if "\x00" in value:
        return "holds a NUL character (\\0)"
    match = _SURROGATE.search(value)
    if match:
        return f"holds a lone surrogate \\u{ord(match.group()):04x} (not valid Unicode text)"
    return None


class _Builder:
    """Constructs values from composed nodes, recording lines and raw scalars, within budget."""

    def __init__(self, loader, filename: str):
        self.loader, self.filename = loader, filename
        self.lines, self.raw, self.plain = {}, {}, set()
        self.count = 0
        self.active = set()  # ids of the mapping/sequence nodes being constructed (cycle check)

    def fail(self, node, path, message):
        return RecipeError(
            f"{self.filename}:{node.start_mark.line + 1}: {format_path(path)}: {message}"
        )

    def construct(self, node, path):
        self.count += 1
        if self.count > MAX_VALUES:
            raise self.fail(
                node,
                path,
                f"the document expands to more than {MAX_VALUES} values "
                "(YAML aliases nested too deep?)",
            )
        if len(path) > MAX_DEPTH:
            raise self.fail(node, path, f"nested more than {MAX_DEPTH} levels deep")
        if node.tag not in _ALLOWED_TAGS:
            raise self.fail(
                node,
                path,
                f"YAML tag '{_tag_name(node.tag)}' is not allowed "
                "(the file holds plain mappings, lists, strings and numbers)",
            )
        self.lines.setdefault(path, node.start_mark.line + 1)
        if isinstance(node, yaml.ScalarNode):
            self.raw[path] = node.value
            if node.style is None:
                self.plain.add(path)
            value = self.scalar(node, path)
            problem = _bad_text(value) if isinstance(value, str) else None
            if problem:
                raise self.fail(node, path, f"string {problem}")
            return value
        if id(node) in self.active:
            raise self.fail(node, path, "recursive YAML alias (a value that contains itself)")
        self.active.add(id(node))
        try:
            if isinstance(node, yaml.SequenceNode):
                return [
                    self.construct(item, path + (index,)) for index, item in enumerate(node.value)
                ]
            result = {}
            for key_node, value_node in self.pairs(node, path):
                key = self.key(key_node, path)
                if key in result:
                    raise _marked_error(key_node, f"duplicate key '{key}'")
                child = path + (key,)
                self.lines[child] = key_node.start_mark.line + 1
                result[key] = self.construct(value_node, child)
            return result
        finally:
            self.active.discard(id(node))

    def scalar(self, node, path):
        """PyYAML's value of a scalar; its conversion errors (``2001-02-30``, 5000 digits) one line."""
        try:
            return self.loader.construct_object(node, deep=True)
        except (ValueError, OverflowError, TypeError) as exc:
            shown = node.value if len(node.value) <= 40 else node.value[:40] + "..."
            raise self.fail(
                node,
                path,
                f"cannot read {shown!r} as {_tag_name(node.tag)[2:]}: {str(exc).split(';')[0]}",
            ) from None

    def key(self, key_node, path) -> str:
        if not isinstance(key_node, yaml.ScalarNode):
            raise self.fail(key_node, path, "a key must be a plain string, not a mapping or list")
        if key_node.tag not in _ALLOWED_TAGS:
            raise self.fail(key_node, path, f"YAML tag '{_tag_name(key_node.tag)}' is not allowed")
        key = self.scalar(key_node, path)
        key = key if isinstance(key, str) else str(key)
        problem = _bad_text(key)
        if problem:
            raise self.fail(key_node, path, f"key {problem}")
        return key

    def pairs(self, node, path, merging=()):
        """Key/value node pairs of a mapping with YAML merge keys (``<<: *anchor``) expanded."""
        pairs, merged = [], []
        for key_node, value_node in node.value:
            if key_node.tag == _CORE + "merge":
                sources = (
                    value_node.value if isinstance(value_node, yaml.SequenceNode) else [value_node]
                )
                for source in sources:
                    if not isinstance(source, yaml.MappingNode):
                        raise _marked_error(source, "'<<' merges only mappings")
                    if id(source) in merging or id(source) == id(node):
                        raise self.fail(
                            source, path, "recursive YAML merge (a mapping merges itself)"
                        )
                    self.count += len(source.value)
                    if self.count > MAX_VALUES:
                        raise self.fail(
                            source,
                            path,
                            f"the document expands to more than {MAX_VALUES} "
                            "values (YAML merges nested too deep?)",
                        )
                    merged.extend(self.pairs(source, path, merging + (id(node),)))
            else:
                pairs.append((key_node, value_node))
        # explicit keys win over merged ones; among merged mappings the first wins (YAML merge rules)
        seen = {self.key(k, path) for k, _ in pairs}
        kept = []
        for key_node, value_node in merged:
            key = self.key(key_node, path)
            if key not in seen:
                seen.add(key)
                kept.append((key_node, value_node))
        return kept + pairs


def _marked_error(node, message):
    """A MarkedYAMLError at ``node`` (turned into a one-line RecipeError by :func:`parse_yaml`)."""
    return yaml.MarkedYAMLError(problem=message, problem_mark=node.start_mark)
