"""YAML text → plain Python values plus the line of every key, for error messages.

PyYAML's composer gives nodes with ``start_mark``; we construct the values
ourselves so that each key path (``("tasks", 3, "background", "family")``)
remembers its 1-based line, and each scalar its text exactly as written
(WordNet offsets such as ``02691156`` must not go through YAML's int rules).
"""
from __future__ import annotations

import yaml

from jacquard_cl_gen.errors import RecipeError


class Tree:
    """Values of a YAML document with the source line and raw text of every path."""

    def __init__(self, value, lines: dict, raw: dict):
        self.value = value
        self.lines = lines   # path tuple -> 1-based line
        self.raw = raw       # path tuple -> scalar text as written

    def line(self, path: tuple):
        """Line of ``path``, or of its nearest ancestor that has one (``None`` for the document)."""
        path = tuple(path)
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return self.lines.get((), None)


def parse_yaml(text: str, filename: str) -> Tree:
    """Compose and construct one YAML document.

    Raises
    ------
    RecipeError
        Malformed YAML (one line with the line number), or several documents.
    """
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        lines, raw = {}, {}
        value = _construct(loader, node, (), lines, raw) if node is not None else None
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
    return Tree(value, lines, raw)


def _construct(loader, node, path, lines, raw):
    lines.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        result = {}
        for key_node, value_node in _merged_pairs(loader, node):
            key = loader.construct_object(key_node, deep=True)
            if not isinstance(key, str):
                key = str(key)
            if key in result:
                raise _marked_error(key_node, f"duplicate key '{key}'")
            child = path + (key,)
            lines[child] = key_node.start_mark.line + 1
            result[key] = _construct(loader, value_node, child, lines, raw)
        return result
    if isinstance(node, yaml.SequenceNode):
        return [_construct(loader, item, path + (index,), lines, raw)
                for index, item in enumerate(node.value)]
    raw[path] = node.value
    return loader.construct_object(node, deep=True)


def _merged_pairs(loader, node):
    """Key/value node pairs of a mapping with YAML merge keys (``<<: *anchor``) expanded."""
    pairs, merged = [], []
    for key_node, value_node in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            sources = value_node.value if isinstance(value_node, yaml.SequenceNode) else [value_node]
            for source in sources:
                if not isinstance(source, yaml.MappingNode):
                    raise _marked_error(source, "'<<' merges only mappings")
                merged.extend(_merged_pairs(loader, source))
        else:
            pairs.append((key_node, value_node))
    # explicit keys win over merged ones; among merged mappings the first wins (YAML merge rules)
    seen = {loader.construct_object(k) for k, _ in pairs if isinstance(k, yaml.ScalarNode)}
    kept = []
    for key_node, value_node in merged:
        key = loader.construct_object(key_node)
        if key not in seen:
            seen.add(key)
            kept.append((key_node, value_node))
    return kept + pairs


def _marked_error(node, message):
    """A MarkedYAMLError at ``node`` (turned into a one-line RecipeError by :func:`parse_yaml`)."""
    return yaml.MarkedYAMLError(problem=message, problem_mark=node.start_mark)
