"""The package's import graph: no circles, and every import points down the floors.

The floors follow the layout of the style guide (the ground floor of shared utilities at the
bottom, the CLI at the top), adjusted to the dependencies as they truly are. Every import of a
``jacquard_cl_gen`` module counts, absolute or relative, at module level or inside a function,
under ``if TYPE_CHECKING:`` too: a circle through a function-level import is still a circle
that a newcomer must understand before changing either side. Importing from one's own parent
package (``from .. import __version__``) is not an edge: Python runs the parent first anyway.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "jacquard_cl_gen"

#: Lowest first. A module may import its own floor (without a circle) and the floors below it.
#: Top-level names not yet in the tree (helpers add them) are listed where they belong.
FLOORS = (
    ("errors", "progress", "seeds", "fileio", "signals", "buildfile", "resources"),  # ground floor
    ("source", "render", "grasp"),  # reading a release; pure image and grasp functions
    ("recipe", "sample"),  # recipe specs + the table of task operations (they
    # name render's steps); the synthetic generator
    ("builder", "build"),  # the pipeline (builder.inputs can generate a sample)
    ("data", "items", "torch_data", "torch", "batching"),  # loaders and framework adapters
    ("score",),  # predictions files, scoring, CL metrics
    ("train", "avalanche"),  # the reference trainer; Avalanche's plugins use its loss
    ("commands", "cli", "__main__", ""),  # the CLI and the lazy public API (the root package)
)
FLOOR = {name: level for level, names in enumerate(FLOORS) for name in names}


def _modules() -> dict:
    """``{dotted name: (path, is_package)}`` of every module of the package."""
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        found[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return found


@functools.lru_cache(maxsize=1)
def import_graph() -> dict:
    """``{module: {imported module, ...}}`` over the package, from the source (ast; nothing runs)."""
    modules = _modules()

    def resolve(name):
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name

    graph = {}
    for module, (path, is_package) in modules.items():
        package = module if is_package else module.rpartition(".")[0]
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = ".".join(
                        package.split(".")[: len(package.split(".")) - node.level + 1]
                        + ([node.module] if node.module else [])
                    )
                else:
                    base = node.module or ""
                # "from . import store" imports the module store; "from .x import name" the module x
                names = [
                    f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                    for a in node.names
                ]
            else:
                continue
            for name in names:
                if name == "jacquard_cl_gen" or name.startswith("jacquard_cl_gen."):
                    target = resolve(name)
                    if target != module and not module.startswith(target + "."):
                        targets.add(target)
        graph[module] = targets
    return graph


def _floor(module: str):
    top = module.split(".")[1] if "." in module else ""
    return top, FLOOR.get(top)


def circles(graph: dict) -> list:
    """The strongly connected groups of more than one module (Tarjan's algorithm, iterative)."""
    index, low, stack, on_stack, groups, counter = {}, {}, [], set(), [], [0]
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter[0]
                    counter[0] += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                group = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    group.append(member)
                    if member == node:
                        break
                if len(group) > 1:
                    groups.append(sorted(group))
    return groups


def test_the_graph_sees_every_kind_of_import():
    graph = import_graph()
    assert "jacquard_cl_gen.seeds" in graph["jacquard_cl_gen.builder.select"]  # absolute
    assert (
        "jacquard_cl_gen.builder.store" in graph["jacquard_cl_gen.builder.worker"]
    )  # from . import
    assert (
        "jacquard_cl_gen.builder.select" in graph["jacquard_cl_gen.builder.inputs"]
    )  # in a function
    assert "jacquard_cl_gen.grasp.rectangles" in graph["jacquard_cl_gen.items"]  # from .x import
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_circles():
    assert circles(import_graph()) == []


def test_every_module_has_a_floor():
    unknown = sorted({_floor(m)[0] for m in import_graph() if _floor(m)[1] is None})
    assert not unknown, f"add {unknown} to FLOORS in {Path(__file__).name}"


def test_imports_point_down_the_floors():
    upward = []
    for module, targets in import_graph().items():
        (top, level) = _floor(module)
        for target in targets:
            target_top, target_level = _floor(target)
            if level is not None and target_level is not None and target_level > level:
                upward.append(f"{module} -> {target} (floor {level} imports floor {target_level})")
    assert not upward, "\n".join(sorted(upward))


@pytest.mark.parametrize(
    "path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: str(p.relative_to(PACKAGE))
)
def test_new_style_annotations_have_the_future_import(path):
    """``X | None`` and ``dict[str, int]`` in an annotation need ``from __future__ import
    annotations`` on Python 3.9, which ``requires-python`` admits."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    future = any(
        isinstance(n, ast.ImportFrom)
        and n.module == "__future__"
        and any(a.name == "annotations" for a in n.names)
        for n in tree.body
    )
    if future:
        return
    lines = []
    for node in ast.walk(tree):
        annotations = []
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            arguments = node.args.posonlyargs + node.args.args + node.args.kwonlyargs
            annotations = [a.annotation for a in arguments if a.annotation] + [node.returns]
        elif isinstance(node, ast.AnnAssign):
            annotations = [node.annotation]
        for annotation in filter(None, annotations):
            for part in ast.walk(annotation):
                union = isinstance(part, ast.BinOp) and isinstance(part.op, ast.BitOr)
                builtin_generic = (
                    isinstance(part, ast.Subscript)
                    and isinstance(part.value, ast.Name)
                    and part.value.id in ("dict", "list", "tuple", "set", "frozenset", "type")
                )
                if union or builtin_generic:
                    lines.append(annotation.lineno)
    assert not lines, (
        f"{path.name}: lines {sorted(set(lines))} need 'from __future__ import annotations'"
    )


def architecture_map() -> set:
    """Module paths (``grasp/metric.py``) named by the tree in docs/architecture.md."""
    text = (PACKAGE.parent / "docs" / "architecture.md").read_text(encoding="utf-8")
    block = text.split("```text\n", 1)[1].split("```", 1)[0]
    paths, folders = set(), []
    for line in block.splitlines()[1:]:  # the first line is "jacquard_cl_gen/"
        name = line.strip().split(" ", 1)[0]
        indent = (len(line) - len(line.lstrip())) // 2 - 1
        if not name or indent < 0 or not (name.endswith(".py") or name.endswith("/")):
            continue  # a continuation line of a description
        folders = folders[:indent]
        if name.endswith("/"):
            folders.append(name[:-1])
        else:
            paths.add("/".join(folders + [name]))
    return paths


def test_the_architecture_map_is_the_tree():
    tree = {str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")}
    listed = architecture_map()
    assert sorted(tree - listed) == [], "modules missing from docs/architecture.md"
    assert sorted(listed - tree) == [], "docs/architecture.md names modules that do not exist"
