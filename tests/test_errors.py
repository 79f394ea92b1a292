"""Errors in one place: every error class in ``errors.py``, no bare ``ValueError`` raised.

The package is read as source (AST), so a class or a ``raise`` in any module counts, imported or
not. The old homes of the moved classes still give the same class objects.
"""

from __future__ import annotations

import ast
import builtins
import importlib
import re
from pathlib import Path

import pytest

from jacquard_cl_gen import errors

PACKAGE = Path(__file__).resolve().parents[1] / "jacquard_cl_gen"
DOCS = Path(__file__).resolve().parents[1] / "docs" / "architecture.md"

#: ``raise ValueError(...)`` sites left on purpose, by the qualified name of their function: none
#: (the torch adapter's size check became an ArgumentError once torch.py was renamed torch_data.py).
ALLOWED_VALUE_ERRORS: set = set()

#: Class names of the old homes, which must keep importing the moved classes.
OLD_HOMES = {
    "jacquard_cl_gen.buildfile": ["LoadError"],
    "jacquard_cl_gen.data": ["LoadError", "OrderError"],
    "jacquard_cl_gen.train.config": ["TrainError"],
    "jacquard_cl_gen.score.outputs": ["RecorderError"],
    "jacquard_cl_gen.score.scoring": ["ScoresWriteError"],
    "jacquard_cl_gen.resources": ["ResourceError"],
    "jacquard_cl_gen.builder.pool": ["RemoteTraceback"],
}


def _trees():
    for path in sorted(PACKAGE.rglob("*.py")):
        yield path.relative_to(PACKAGE).as_posix(), ast.parse(path.read_text(encoding="utf-8"))


def _base_name(node: ast.expr) -> str:
    if isinstance(node, ast.Attribute):
        return node.attr
    return node.id if isinstance(node, ast.Name) else ""


def _is_exception_base(name: str) -> bool:
    return name in {"Exception", "BaseException"} or name.endswith(("Error", "Warning"))


def _value_error_raises(tree: ast.AST) -> list:
    """Qualified function names (``Class.method``) of every ``raise ValueError`` in ``tree``."""
    found = []

    def visit(node, scope):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                visit(child, scope + [child.name])
                continue
            if isinstance(child, ast.Raise) and child.exc is not None:
                target = child.exc.func if isinstance(child.exc, ast.Call) else child.exc
                if _base_name(target) == "ValueError":
                    found.append((".".join(scope) or "<module>", child.lineno))
            visit(child, scope)

    visit(tree, [])
    return found


def test_every_error_class_is_defined_in_errors_py():
    outside = [
        f"{name}:{node.lineno} class {node.name}"
        for name, tree in _trees()
        if name != "errors.py"
        for node in ast.walk(tree)
        if isinstance(node, ast.ClassDef)
        and any(_is_exception_base(_base_name(base)) for base in node.bases)
    ]
    assert outside == []


def test_no_bare_value_error_is_raised():
    raised = [
        f"{name}:{line} in {where}"
        for name, tree in _trees()
        for where, line in _value_error_raises(tree)
        if where not in ALLOWED_VALUE_ERRORS
    ]
    assert raised == []


def test_the_ast_walk_finds_a_value_error():
    """The checks above can fail: a planted ``raise ValueError`` and error class are found."""
    tree = ast.parse("class A:\n    def f(self):\n        raise ValueError('x')\n")
    assert _value_error_raises(tree) == [("A.f", 3)]
    tree = ast.parse("class OopsError(errors.JclError):\n    pass\n")
    (node,) = [n for n in ast.walk(tree) if isinstance(n, ast.ClassDef)]
    assert _is_exception_base(_base_name(node.bases[0]))


@pytest.mark.parametrize("module", sorted(OLD_HOMES))
def test_old_homes_still_import_the_same_classes(module):
    loaded = importlib.import_module(module)
    for name in OLD_HOMES[module]:
        assert getattr(loaded, name) is getattr(errors, name)


def test_argument_error_is_a_jcl_error_and_a_value_error():
    from jacquard_cl_gen.grasp.decode import decode_preset

    with pytest.raises(ValueError, match="unknown decode preset 'nope'") as caught:
        decode_preset("nope")
    assert type(caught.value) is errors.ArgumentError
    assert isinstance(caught.value, errors.JclError)


def test_architecture_doc_lists_every_error_class():
    classes = {
        name
        for name, value in vars(errors).items()
        if isinstance(value, type) and issubclass(value, (Exception, Warning))
    }
    section = DOCS.read_text(encoding="utf-8").split("## Errors", 1)[1].split("\n## ", 1)[0]
    named = set(re.findall(r"`(\w+(?:Error|Warning|Traceback))`", section))
    documented = named - set(dir(builtins))  # ``ValueError`` and the like are Python's
    assert documented == classes
