"""Recipes: the shipped files, defaults, orders, and every validation error (one line, key, line)."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from jacquard_cl_gen.errors import RecipeError
from jacquard_cl_gen.recipe import (
    ImageBackground,
    TaskSpec,
    WoodBackground,
    load_recipe,
    parse_recipe,
)
from jacquard_cl_gen.builder.select import hash_order

RECIPES = Path(__file__).resolve().parent.parent / "recipes"
TASK_IDS = tuple(f"T{i}" for i in range(10))

BASE = """\
name: demo
version: "1.0.0"
source: {root: null, metadata: null, depth: perfect}
categories:
  - {name: airplane, synsets: ["02691156"], labels: [Airplane]}
  - {name: bowl, synsets: ["02880940"]}
select: {per_category: 10, seed: 0}
splits: {train: 12, val: 4, test: 4, group_by: image, seed: 0}
image_size: 64
tasks:
  - id: A
    description: original
  - id: B
    seed: 3
    background: {family: wood}
  - id: C
    light: {gain: 0.5}
  - id: D
    background: {family: tiles, count: 4}
orders:
  - [A, B, C, D]
  - {seed: 1}
"""


def line_of(text: str, fragment, nth: int = 1) -> int:
    """1-based line of the ``nth`` line containing ``fragment`` (or ``(fragment, nth)``)."""
    if isinstance(fragment, tuple):
        fragment, nth = fragment
    found = [n for n, line in enumerate(text.splitlines(), start=1) if fragment in line]
    assert len(found) >= nth, fragment
    return found[nth - 1]


def error_of(text: str, path="demo.yaml") -> str:
    with pytest.raises(RecipeError) as info:
        parse_recipe(text, path)
    message = str(info.value)
    assert "\n" not in message
    return message


# -- the shipped recipes -------------------------------------------------------------------------
def test_selection_all_or_at_most_and_splits_by_shares():
    from fractions import Fraction

    recipe = parse_recipe(
        BASE.replace("per_category: 10", "per_category: all").replace(
            "train: 12, val: 4, test: 4", "train: 0.6, val: 0, test: 0.25"
        ),
        "demo.yaml",
    )
    assert (recipe.select.per_category, recipe.select.exactly) == (None, False)
    assert recipe.splits.proportional
    assert (recipe.splits.train, recipe.splits.val, recipe.splits.test) == (
        Fraction(3, 5),
        0,
        Fraction(1, 4),
    )
    recipe = parse_recipe(BASE.replace("per_category: 10", "per_category: {at_most: 12}"), "x")
    assert (recipe.select.per_category, recipe.select.exactly) == (12, False)
    assert not recipe.splits.proportional and recipe.splits.train == 12
    assert parse_recipe(BASE, "x").select.exactly  # a number: exactly that many


def test_default_recipe_is_the_papers_benchmark():
    recipe = load_recipe(RECIPES / "default.yaml")
    assert (recipe.name, recipe.version) == (
        "jacquard-cl",
        "2.0.0",
    )  # 2.0.0: exact-arithmetic pixels
    assert [c.name for c in recipe.categories] == [
        "airplane",
        "desk lamp",
        "bowl",
        "soda can",
        "pencil",
    ]
    assert recipe.categories[1].synsets == ("03636649", "04380533")
    assert recipe.categories[1].labels == ("DeskLamp",)
    assert recipe.top is None
    assert (
        recipe.select.per_category,
        recipe.splits.train,
        recipe.splits.val,
        recipe.splits.test,
        recipe.splits.group_by,
    ) == (150, 416, 104, 130, "image")
    assert recipe.image_size == 224
    assert recipe.source.root is None and recipe.source.depth == "perfect"
    assert recipe.task_ids == TASK_IDS
    t5 = recipe.task("T5")
    assert t5.operations == () and all(
        t5.operation(k) is None for k in ("background", "light", "blur")
    )
    assert [
        recipe.task(t).operation("background").family for t in ("T0", "T2", "T3", "T4", "T6", "T8")
    ] == [
        "wood",
        "tiles",
        "marble",
        "noise",
        "fabric",
        "plain",
    ]
    assert (
        recipe.task("T1").operation("light").temperature
        < 6500
        < recipe.task("T7").operation("light").temperature
    )
    assert (
        recipe.task("T7").operation("light").shadow is not None
        and recipe.task("T7").operation("light").gradient is not None
    )
    assert recipe.task("T9").operation("blur").sigma > 0 and not recipe.task("T9").changes_depth
    assert len(recipe.orders) == 3 and recipe.orders[0] == TASK_IDS
    assert all(sorted(order) == sorted(TASK_IDS) for order in recipe.orders)
    assert len(set(recipe.orders)) == 3
    assert len(recipe.sha256) == 64 and recipe.text == (RECIPES / "default.yaml").read_text()


def test_object_wise_and_tiny_recipes():
    default = load_recipe(RECIPES / "default.yaml")
    objectwise = load_recipe(RECIPES / "object-wise.yaml")
    assert objectwise.splits.group_by == "object" and objectwise.name != default.name
    assert [t.ops() for t in objectwise.tasks] == [t.ops() for t in default.tasks]
    tiny = load_recipe(RECIPES / "tiny.yaml")
    assert tiny.image_size == 64 and tiny.select.per_category == 8
    assert tiny.splits.train + tiny.splits.val + tiny.splits.test == 8 * len(tiny.categories)
    assert tiny.task_ids == TASK_IDS and len(tiny.orders) == 2
    assert [t.ops() for t in tiny.tasks] == [t.ops() for t in default.tasks]


def test_seeded_order_is_the_sha256_order_of_the_task_ids():
    recipe = load_recipe(RECIPES / "default.yaml")
    # computed once; a change in the hashing rule must show up here
    assert recipe.orders[1] == ("T0", "T1", "T4", "T8", "T3", "T7", "T6", "T9", "T5", "T2")
    assert recipe.orders[1] == tuple(hash_order(1, TASK_IDS))
    assert recipe.orders[2] == ("T3", "T4", "T2", "T9", "T5", "T6", "T8", "T7", "T0", "T1")


# -- defaults ------------------------------------------------------------------------------------
def test_defaults_are_filled_and_round_trip_through_ops():
    text = (
        "name: x\nversion: '1'\ncategories: {top: 3}\nsplits: {train: 300, val: 75, test: 75}\n"
        "tasks:\n  - {id: A, background: {family: wood}, light: {shadow: {}}, blur: {sigma: 1}}\n"
    )
    recipe = parse_recipe(text)
    assert recipe.top == 3 and recipe.categories is None
    assert (recipe.select.per_category, recipe.select.seed) == (150, 0)
    assert (recipe.splits.group_by, recipe.splits.seed, recipe.image_size) == ("image", 0, 224)
    assert recipe.source.depth == "perfect" and recipe.orders == (("A",),)
    task = recipe.tasks[0]
    assert (
        isinstance(task.operation("background"), WoodBackground)
        and task.operation("background") == WoodBackground()
    )
    ops = task.ops()
    assert ops["background"] == {
        "family": "wood",
        "light": [201, 152, 100],
        "dark": [122, 76, 40],
        "rings": 8.0,
        "turbulence": 0.6,
        "grain": 0.25,
        "planks": 3,
    }
    assert ops["light"]["shadow"] == {"offset": [6.0, 6.0], "blur": 4.0, "opacity": 0.5}
    assert ops["light"]["gradient"] is None and ops["blur"] == {"sigma": 1.0, "depth": False}
    json.dumps(ops)
    # writing the resolved operations back gives the same task
    again = yaml.safe_dump(
        {"id": "A", "seed": task.seed, **{k: v for k, v in ops.items() if k != "seed"}}
    )
    text2 = text.split("tasks:")[0] + "tasks:\n  - " + again.replace("\n", "\n    ")
    assert parse_recipe(text2).tasks[0] == task


def test_task_seed_defaults_from_the_id_and_depth_flag():
    recipe = parse_recipe(BASE)
    seeds = {t.id: t.seed for t in recipe.tasks}
    assert seeds["B"] == 3 and seeds["A"] != seeds["C"]
    assert parse_recipe(BASE).tasks[0].seed == seeds["A"]  # stable
    blurred = parse_recipe(BASE.replace("light: {gain: 0.5}", "blur: {sigma: 2, depth: true}"))
    assert blurred.task("C").changes_depth and not recipe.task("C").changes_depth
    assert recipe.task("A").ops() == {"seed": seeds["A"]}


def test_synsets_are_read_as_written_and_merge_keys_work():
    text = BASE.replace('synsets: ["02691156"]', "synsets: [01234567, n2691156]")
    text = text.replace(
        "  - id: D\n    background: {family: tiles, count: 4}",
        "  - &d {id: D, background: {family: tiles, count: 4}}",
    )
    text = text.replace("  - [A, B, C, D]", "  - [A, B, C, D, E]")
    text = text.replace("orders:", "  - {<<: *d, id: E}\norders:")
    recipe = parse_recipe(text)
    assert recipe.categories[0].synsets == ("01234567", "02691156")  # not YAML's octal 342391
    assert recipe.task("E").operation("background") == recipe.task("D").operation("background")


def test_image_background_resolves_against_the_recipe_folder(tmp_path):
    picture = np.zeros((40, 60, 3), np.uint8)
    picture[:, :30] = (0, 0, 255)
    cv2.imwrite(str(tmp_path / "cloth.png"), picture)
    path = tmp_path / "mine.yaml"
    path.write_text(BASE.replace("{family: wood}", "{image: cloth.png, fit: tile}"))
    task = load_recipe(path).task("B")
    assert isinstance(task.operation("background"), ImageBackground)
    assert task.operation("background").path == tmp_path / "cloth.png"
    ops = task.ops()["background"]
    assert ops["image"] == "cloth.png" and ops["fit"] == "tile" and "path" not in ops
    assert len(ops["sha256"]) == 64


# -- validation errors ---------------------------------------------------------------------------
CASES = [
    # (replace this, with this, fragment on the expected line, expected message tail)
    (
        "name: demo",
        "nmae: demo",
        "nmae:",
        "demo.yaml:1: nmae: unknown key 'nmae' (did you mean 'name'?)",
    ),
    (
        "{family: wood}",
        "{family: marbel}",
        "family: marbel",
        "tasks[1].background.family: unknown family 'marbel' (did you mean 'marble'?)",
    ),
    (
        "{family: wood}",
        "{family: wood, ring: 3}",
        "ring: 3",
        "tasks[1].background.ring: unknown key 'ring' (did you mean 'rings'?)",
    ),
    (
        "{family: wood}",
        "{family: wood, rings: -1}",
        "rings: -1",
        "tasks[1].background.rings: must be >= 0.5",
    ),
    (
        "{family: wood}",
        "{family: wood, light: [1, 2]}",
        "light: [1, 2]",
        "tasks[1].background.light: a colour is",
    ),
    (
        "{family: wood}",
        "{family: wood, dark: [1, 2, 300]}",
        "dark:",
        "tasks[1].background.dark[2]: must be >= 0 and <= 255",
    ),
    (
        "{family: wood}",
        "{family: wood, dark: '#12345'}",
        "dark:",
        "tasks[1].background.dark: colour '#12345'",
    ),
    ("{family: wood}", "{rings: 3}", "rings: 3", "tasks[1].background: needs 'family'"),
    (
        "{family: wood}",
        "{image: nowhere.png}",
        "nowhere.png",
        "tasks[1].background.image: background image not found",
    ),
    (
        "image_size: 64",
        "image_size: big",
        "image_size",
        "image_size: must be an integer, got a string 'big'",
    ),
    (
        "image_size: 64",
        "image_size: 4",
        "image_size",
        "image_size: must be >= 8 and <= 1024, got 4",
    ),
    ("image_size: 64", "image_size: 64.5", "image_size", "image_size: must be an integer"),
    (
        "light: {gain: 0.5}",
        "light: {gian: 0.5}",
        "gian",
        "tasks[2].light.gian: unknown key 'gian' (did you mean 'gain'?)",
    ),
    ("light: {gain: 0.5}", "light: {gamma: 0}", "gamma", "tasks[2].light.gamma: must be > 0"),
    (
        "light: {gain: 0.5}",
        "light: {gain: true}",
        "gain",
        "tasks[2].light.gain: must be a number, got a boolean",
    ),
    (
        "light: {gain: 0.5}",
        "light: {shadow: {opacity: 2}}",
        "shadow",
        "tasks[2].light.shadow.opacity: must be >= 0 and <= 1",
    ),
    (
        "light: {gain: 0.5}",
        "light: {shadow: {offset: 3}}",
        "shadow",
        "tasks[2].light.shadow.offset: must be a pair",
    ),
    ("light: {gain: 0.5}", "blur: {sigma: 0}", "sigma", "tasks[2].blur.sigma: must be > 0"),
    (
        "light: {gain: 0.5}",
        "blur: {depth: true}",
        "blur",
        "tasks[2].blur: missing required key 'sigma'",
    ),
    (
        "light: {gain: 0.5}",
        "blur: {sigma: 1, depth: 1}",
        "blur",
        "tasks[2].blur.depth: must be true or false",
    ),
    (
        "light: {gain: 0.5}",
        "light: {gain: 0.5}\n    blurr: {sigma: 1}",
        "blurr",
        "tasks[2].blurr: unknown key 'blurr' (did you mean 'blur'?)",
    ),
    ("  - id: C", "  - id: B", ("id: B", 2), "tasks[2].id: duplicate task id 'B' (also tasks[1])"),
    ("  - id: C", "  - id: 7", "id: 7", "tasks[2].id: must be a string, got an integer (quote it)"),
    ("  - id: C", "  - id: a/b", "id: a/b", "tasks[2].id: 'a/b' is not a valid task id"),
    ("  - [A, B, C, D]", "  - [A, B, X, D]", "[A, B, X, D]", "orders[0][2]: unknown task 'X'"),
    (
        "  - [A, B, C, D]",
        "  - [A, B, C]",
        "[A, B, C]",
        "orders[0]: is not a permutation of the tasks: misses D",
    ),
    (
        "  - [A, B, C, D]",
        "  - [A, B, C, D, D]",
        "[A, B, C, D, D]",
        "orders[0]: is not a permutation of the tasks: repeats D",
    ),
    (
        "  - {seed: 1}",
        "  - {sed: 1}",
        "{sed: 1}",
        "orders[1].sed: unknown key 'sed' (did you mean 'seed'?)",
    ),
    (
        "depth: perfect",
        "depth: stero",
        "depth: stero",
        "source.depth: unknown value 'stero', expected one of 'perfect', 'stereo' (did you mean 'stereo'?)",
    ),
    (
        "group_by: image",
        "group_by: objects",
        "group_by",
        "splits.group_by: unknown value 'objects'",
    ),
    (
        "train: 12",
        "train: 30",
        "splits:",
        "splits: train + val + test = 38 exceeds the 20 scenes selected",
    ),
    ("train: 12", "train: 0", "splits:", "splits.train: must be >= 1, got 0"),
    (
        "{train: 12, val: 4, test: 4, group_by: image, seed: 0}",
        "{train: 12, test: 4}",
        "splits:",
        "splits: missing required key 'val'",
    ),
    ("per_category: 10", "per_category: 0", "select:", "select.per_category: must be >= 1, got 0"),
    (
        "per_category: 10",
        "per_category: al",
        "select:",
        "select.per_category: must be a number of scenes (exactly that many per category), "
        "all, or {at_most: N}; got a string 'al'",
    ),
    (
        "per_category: 10",
        "per_category: {at_most: 0}",
        "select:",
        "select.per_category.at_most: must be >= 1, got 0",
    ),
    (
        "per_category: 10",
        "per_category: {atmost: 5}",
        "select:",
        "select.per_category.atmost: unknown key 'atmost' (did you mean 'at_most'?)",
    ),
    (
        "train: 12, val: 4, test: 4",
        "train: 0.6, val: 4, test: 0.2",
        "splits:",
        "splits.val: is the count 4, but the other sizes are shares of the selection",
    ),
    (
        "train: 12, val: 4, test: 4",
        "train: 0.7, val: 0.2, test: 0.2",
        "splits:",
        "splits: train + val + test = 1.1: shares add up to at most 1",
    ),
    (
        "train: 12, val: 4, test: 4",
        "train: 0.8, val: 0.2, test: 0.0",
        "splits:",
        "splits.test: must be > 0 and <= 1, got 0.0",
    ),
    (
        "per_category: 10",
        "per_category: {at_most: 5}",
        "splits:",
        "splits: train + val + test = 20 exceeds the at most 10 scenes selected",
    ),
    (
        'synsets: ["02880940"]',
        'synsets: ["bowl"]',
        "bowl",
        "categories[1].synsets[0]: not a WordNet synset offset: 'bowl'",
    ),
    (
        "- {name: bowl,",
        "- {name: airplane,",
        'name: airplane, synsets: ["0288',
        "categories[1].name: category 'airplane' already given at categories[0]",
    ),
    (
        "- {name: bowl,",
        "- {nam: bowl,",
        "nam: bowl",
        "categories[1].nam: unknown key 'nam' (did you mean 'name'?)",
    ),
    (
        'version: "1.0.0"',
        "version: 1.0",
        "version",
        "version: must be a string, got a number (quote it)",
    ),
    ('version: "1.0.0"', "", None, "(top level): missing required key 'version'"),
    ("tasks:\n", "tasks: []\nx:\n", "tasks: []", "tasks: needs at least 1 item(s), got 0"),
]


@pytest.mark.parametrize("old, new, fragment, expected", CASES)
def test_validation_errors_name_file_line_and_key(old, new, fragment, expected):
    assert old in BASE
    text = BASE.replace(old, new, 1)
    if old == "tasks:\n":
        text = text.split("x:\n")[0]
    message = error_of(text)
    assert expected in message
    if fragment is not None:
        assert message.startswith(f"demo.yaml:{line_of(text, fragment)}: ")


def test_categories_top_and_its_errors():
    text = (
        BASE.split("categories:")[0]
        + "categories: {top: 2}\n"
        + "select:"
        + BASE.split("select:")[1]
    )
    assert parse_recipe(text).top == 2
    message = error_of(text.replace("{top: 2}", "{tops: 2}"))
    assert "categories.tops: unknown key 'tops' (did you mean 'top'?)" in message


def test_malformed_yaml_gives_one_line_with_the_line_number():
    text = BASE.replace("image_size: 64", "image_size: [64")
    message = error_of(text)
    assert message.startswith("demo.yaml:") and "malformed YAML" in message
    number = int(message.split(":")[1])
    assert line_of(text, "image_size") <= number <= line_of(text, "image_size") + 2
    assert "duplicate key 'name'" in error_of(BASE + "name: again\n")


def test_top_level_must_be_a_mapping_and_file_must_exist(tmp_path):
    assert "(top level): must be a mapping, got a list" in error_of("- 1\n- 2\n")
    with pytest.raises(RecipeError, match="cannot read recipe"):
        load_recipe(tmp_path / "missing.yaml")


def test_unreadable_image_is_an_error(tmp_path):
    (tmp_path / "fake.txt").write_text("not an image")
    path = tmp_path / "r.yaml"
    path.write_text(BASE.replace("{family: wood}", "{image: fake.txt}"))
    with pytest.raises(
        RecipeError,
        match=r"tasks\[1\]\.background\.image: .*fake.txt: background image is not a file of a known image format",
    ):
        load_recipe(path)


def test_taskspec_is_frozen():
    task = parse_recipe(BASE).tasks[0]
    assert isinstance(task, TaskSpec)
    with pytest.raises(Exception):
        task.seed = 1


def test_source_paths_resolve_against_the_recipe_folder(tmp_path):
    path = tmp_path / "sub" / "r.yaml"
    path.parent.mkdir()
    path.write_text(
        BASE.replace(
            "{root: null, metadata: null, depth: perfect}",
            "{root: ../jacquard, metadata: meta.csv, depth: stereo}",
        )
    )
    source = load_recipe(path).source
    assert source.root == tmp_path / "sub" / ".." / "jacquard" and source.root.is_absolute()
    assert source.metadata == tmp_path / "sub" / "meta.csv" and source.depth == "stereo"
