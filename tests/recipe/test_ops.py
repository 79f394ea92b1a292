"""The table of task operations: everything that knows the operations derives it from one place.

The toy operation below exists only in this test: added as one row (its spec and its step
function beside it), it must be read by the recipe schema, run by the renderer after every
operation already there, and described by both descriptions in words.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from jacquard_cl_gen.builder import croissant, reader
from jacquard_cl_gen.errors import RecipeError
from jacquard_cl_gen.recipe import ops, parse_recipe
from jacquard_cl_gen.recipe.fields import param
from jacquard_cl_gen.render import light, prepare_scene, render_background, render_task
from jacquard_cl_gen.render.pixels import to_uint8
from jacquard_cl_gen.seeds import task_rng

SIZE = 32


@dataclass(frozen=True)
class SwapSpec:
    """Toy operation: reverse the colour channels, optionally shift the image right."""

    order: str = param("bgr", "choice", choices=("bgr", "rgb"))
    shift: int = param(0, "int", 0, 8, unit="px")


def swap_step(frame, spec) -> None:
    image = frame.float_image()
    if spec.order == "bgr":
        image = image[:, :, ::-1]
    frame.image = np.ascontiguousarray(np.roll(image, spec.shift, axis=1))


@pytest.fixture
def with_swap(monkeypatch):
    """The table with the toy row appended: the only change a new operation makes to it."""
    row = ops.Operation("swap", SwapSpec, swap_step)
    monkeypatch.setattr(ops, "OPERATIONS", ops.OPERATIONS + (row,))
    monkeypatch.setattr(ops, "OPERATION", {**ops.OPERATION, "swap": row})
    return row


def recipe_text(task_ops: str) -> str:
    return (
        "name: t\nversion: '1'\ncategories: {top: 2}\nselect: {per_category: 4}\n"
        "splits: {train: 2, val: 1, test: 1}\n"
        f"tasks:\n  - {{id: A, {task_ops}}}\n"
    )


@pytest.fixture
def scene():
    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 256, (64, 64, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 0.7, (64, 64)).astype(np.float32)
    mask = np.zeros((64, 64), np.uint8)
    mask[16:48, 20:44] = 255
    return prepare_scene(rgb, depth, mask, SIZE)


def test_a_new_operation_flows_through_schema_render_and_descriptions(with_swap, scene):
    # schema: the key is known, read into its spec, held by the task and stored by ops()
    task = parse_recipe(recipe_text("light: {gain: 0.5}, swap: {shift: 2}")).tasks[0]
    assert task.operation("swap") == SwapSpec(order="bgr", shift=2)
    assert task.ops()["swap"] == {"order": "bgr", "shift": 2}
    assert not task.changes_depth
    with pytest.raises(
        RecipeError,
        match=r"tasks\[0\]\.swap\.shfit: unknown key 'shfit' \(did you mean 'shift'\?\)",
    ):
        parse_recipe(recipe_text("swap: {shfit: 2}"))
    # dispatch: a light alone used to return early (one lookup); the swap after it must still run
    rgb, depth = render_task(task, scene, "obj/0")
    relit = light.relight_levels(scene.rgb, scene.alpha, task.operation("light"))
    np.testing.assert_array_equal(rgb, to_uint8(np.roll(relit[:, :, ::-1], 2, axis=1)))
    assert depth is scene.depth
    # both descriptions in words, with the unit the spec declares
    assert croissant.describe_ops(task.ops()).endswith("; swap: order bgr, shift 2 px")
    assert reader.summarize_ops(task.ops()).endswith(", light, swap")


def test_without_the_row_the_key_is_unknown():
    with pytest.raises(RecipeError, match=r"tasks\[0\]\.swap: unknown key 'swap'"):
        parse_recipe(recipe_text("swap: {shift: 2}"))


def test_the_table_orders_the_chain_and_the_recipe_keys():
    assert [row.key for row in ops.OPERATIONS] == ["background", "light", "blur"]
    task = parse_recipe(
        recipe_text("blur: {sigma: 1}, background: {family: plain}, light: {gain: 2}")
    ).tasks[0]
    assert [key for key, _ in task.operations] == ["background", "light", "blur"]
    assert [step for step, _ in task.steps()] == [row.step for row in ops.OPERATIONS]
    assert list(task.ops()) == ["seed", "background", "light", "blur"]


def test_units_come_from_the_specs():
    """The units the Croissant description writes, as they were when they were a table of their own."""
    assert ops.units() == {
        "temperature": "K",
        "sigma": "px",
        "direction_deg": "deg",
        "offset": "px",
        "blur": "px",
    }


def test_background_families_are_registered_once(scene):
    """Each family's spec names its drawing function: nothing else lists the families."""
    assert sorted(ops.BACKGROUNDS) == [
        "fabric",
        "image",
        "marble",
        "noise",
        "plain",
        "tiles",
        "wood",
    ]
    for family, cls in ops.BACKGROUNDS.items():
        assert cls.family == family
        assert cls.draw.__module__ == "jacquard_cl_gen.render.backgrounds"
        assert cls.draw.__name__ == family
    spec = ops.BACKGROUNDS["tiles"]()
    image = render_background(spec, SIZE, task_rng(0, "x/0"))
    assert image.shape == (SIZE, SIZE, 3) and image.dtype == np.float32
    assert ops.OPERATION["background"].families is ops.BACKGROUNDS


def test_task_without_operations_is_the_source(scene):
    task = parse_recipe(recipe_text("description: none")).tasks[0]
    assert (
        task.operations == ()
        and task.operation("background") is None
        and task.operation("light") is None
    )
    rgb, depth = render_task(task, scene, "obj/0")
    assert rgb is scene.rgb and depth is scene.depth
    with pytest.raises(KeyError, match="'no_such_operation' is not a task operation"):
        task.operation("no_such_operation")
    with pytest.raises(AttributeError):  # an operation is asked for by its key, not an attribute
        _ = task.light
