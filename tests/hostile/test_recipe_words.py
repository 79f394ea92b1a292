"""Recipe words that said the wrong thing (issue 25, class 9), through the parser and the CLI."""

import json
import os
import shutil

import pytest

from jacquard_cl_gen.errors import RecipeError
from jacquard_cl_gen.recipe import parse_recipe
from jacquard_cl_gen.source import scan

from tests.conftest import RECIPES, ROOT
from tests.support.limited_cli import assert_one_line, run_jcl

TINY = RECIPES / "tiny.yaml"


def recipe(ops="description: x", name="t", per_category="4", size="64"):
    return (
        f"name: {name}\nversion: '1'\ncategories: {{top: 2}}\n"
        f"select: {{per_category: {per_category}}}\nsplits: {{train: 2, val: 1, test: 1}}\n"
        f"image_size: {size}\ntasks:\n  - {{id: A, {ops}}}\n"
    )


def error(text) -> str:
    with pytest.raises(RecipeError) as caught:
        parse_recipe(text)
    return str(caught.value)


@pytest.mark.parametrize(
    "written, value", [("1e0", 1.0), ("2.5e-1", 0.25), ("+1E1", 10.0), (".5e1", 5.0)]
)
def test_exponent_numbers_are_numbers(written, value):
    """YAML 1.1 (PyYAML) reads 1e9 as a string; a recipe reads it as the number it writes."""
    assert (
        parse_recipe(recipe(f"blur: {{sigma: {written}}}")).tasks[0].operation("blur").sigma
        == value
    )


def test_exponent_numbers_for_integers_and_ranges():
    parsed = parse_recipe(recipe(per_category="1e1", size="6.4e1"))
    assert parsed.select.per_category == 10 and isinstance(parsed.select.per_category, int)
    assert parsed.image_size == 64
    assert error(recipe(per_category="1.5e0")).endswith(
        "select.per_category: must be an integer, got a number 1.5"
    )
    assert error(recipe(size="1e9")).endswith(
        "image_size: must be >= 8 and <= 1024, got 1000000000"
    )
    assert error(recipe("light: {temperature: 1e9}")).endswith(
        "tasks[0].light.temperature: must be >= 1000 and <= 40000, got 1000000000.0"
    )


def test_a_quoted_number_is_a_string_and_says_so():
    assert error(recipe("blur: {sigma: '1e9'}")).endswith(
        "tasks[0].blur.sigma: must be a number, got a string '1e9' (a number in quotes is a string: "
        "remove the quotes)"
    )
    assert "remove the quotes" not in error(recipe("blur: {sigma: 'wide'}"))


@pytest.mark.parametrize("word", ["yes", "no", "on", "off", "y", "Yes", "OFF"])
def test_yaml11_boolean_words_are_refused_naming_the_key(word):
    message = error(recipe(f"blur: {{sigma: 1, depth: {word}}}"))
    if word in ("y",):  # PyYAML reads a lone y as a string: the type is wrong
        assert message.endswith("tasks[0].blur.depth: must be true or false, got a string")
    else:
        assert message.endswith(f"tasks[0].blur.depth: write true or false, not '{word}'")
    assert message.startswith("<recipe>:8: ")


@pytest.mark.parametrize(
    "word, value", [("true", True), ("false", False), ("True", True), ("FALSE", False)]
)
def test_true_and_false_are_accepted(word, value):
    assert (
        parse_recipe(recipe(f"blur: {{sigma: 1, depth: {word}}}")).tasks[0].operation("blur").depth
        is value
    )


def test_names_and_task_ids_are_bounded():
    assert parse_recipe(recipe(name="n" * 128)).name == "n" * 128
    assert (
        error(recipe(name="n" * 300))
        == "<recipe>:1: name: is 300 characters long, at most 128 allowed"
    )
    text = recipe().replace("id: A", "id: " + "t" * 65)
    assert error(text) == "<recipe>:8: tasks[0].id: is 65 characters long, at most 64 allowed"


def _jcl(*args):
    return run_jcl(args, memory=3 << 30, timeout=120, cwd=ROOT)


def _build_args(root, out, path):
    return [
        "build",
        path,
        "--jacquard-root",
        root,
        "--metadata",
        root / "metadata.csv",
        "--out",
        out,
        "--workers",
        "1",
    ]


@pytest.mark.e2e
def test_long_name_is_one_line_not_enametoolong(tiny_sample, tmp_path):
    path = tmp_path / "long.yaml"
    path.write_text(TINY.read_text().replace("name: jacquard-cl-tiny", "name: " + "x" * 300, 1))
    assert "x" * 300 in path.read_text()
    out = tmp_path / "out"
    assert_one_line(
        _jcl(*_build_args(tiny_sample, out, path)), f"{path}:", "name: is 300 characters long"
    )
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.e2e
def test_yes_for_a_boolean_is_one_line(tiny_sample, tmp_path):
    path = tmp_path / "yes.yaml"
    path.write_text(TINY.read_text().replace("depth: false}", "depth: yes}", 1))
    assert "depth: yes" in path.read_text()
    assert_one_line(
        _jcl(*_build_args(tiny_sample, tmp_path / "out", path)),
        "blur.depth: write true or false, not 'yes'",
    )


@pytest.mark.e2e
def test_theta_just_over_a_full_turn_prints_its_digits(tiny_sample, tiny_build, tmp_path):
    """360.0000001 was reported as 'got 360', which reads as if 360 were refused."""
    root = tmp_path / "jacquard"
    shutil.copytree(tiny_sample, root, copy_function=os.link)
    selected = json.loads(tiny_build.manifest_path.read_text())["selection"][0]["sample_id"]
    grasps = next(s for s in scan(root) if s.sample_id == selected).grasps
    lines = grasps.read_text().splitlines()
    grasps.unlink()  # replaced, not written through: the shared sample stays as it was
    grasps.write_text("\n".join(lines) + "\n500;500;360.0000001;50;20\n")
    proc = _jcl(*_build_args(root, tmp_path / "out", TINY))
    assert_one_line(
        proc, f"{grasps}:{len(lines) + 1}:", "theta must be within +-360 degrees, got 360.0000001"
    )
