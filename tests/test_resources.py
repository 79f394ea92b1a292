"""Shipped recipes and manifests by name: the rule, `jcl-gen recipes`, build and verify by name."""

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from jacquard_cl_gen import resources
from jacquard_cl_gen.cli import main
from jacquard_cl_gen.recipe import load_recipe
from jacquard_cl_gen.resources import ResourceError, is_path_argument, resolve

ROOT = Path(__file__).resolve().parent.parent


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.mark.parametrize(
    "argument, is_path",
    [
        ("default", False),
        ("jacquard-samples", False),
        ("tiny-sample", False),
        ("my_recipe.v2", False),
        ("./default", True),
        ("recipes/default.yaml", True),
        ("default.yaml", True),
        ("x.YML", True),
        ("out/manifest.json", True),
        ("m.json", True),
        ("/abs/default", True),
    ],
)
def test_the_rule_looks_at_the_text_only(argument, is_path):
    assert is_path_argument(argument) is is_path


def test_every_shipped_file_is_found_and_valid():
    recipes = {item.name: item for item in resources.shipped("recipe")}
    manifests = {item.name: item for item in resources.shipped("manifest")}
    # the single source: the repository's folders, nothing else
    assert set(recipes) == {p.stem for p in (ROOT / "recipes").glob("*.yaml")}
    assert set(manifests) == {p.stem for p in (ROOT / "manifests").glob("*.json")}
    assert {"default", "tiny", "object-wise", "jacquard-samples"} <= set(recipes)
    assert {"jacquard-cl-sample", "tiny-sample"} <= set(manifests)
    for item in recipes.values():
        assert load_recipe(item.path).name and item.description, item.name
    assert "shipped recipe 'tiny'" in manifests["tiny-sample"].description
    assert "40 scenes x 10 tasks at 64 px" in manifests["tiny-sample"].description


def test_a_file_named_like_a_recipe_does_not_change_the_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("default").write_text("name: not-the-benchmark\n")
    assert resolve("default", "recipe") == ROOT / "recipes" / "default.yaml"
    assert resolve("./default", "recipe") == Path("./default")


def test_unknown_name_says_what_was_tried(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ResourceError) as err:
        resolve("defualt", "recipe")
    text = str(err.value)
    assert "no shipped recipe of that name (did you mean 'default'?)" in text
    assert "jacquard-samples" in text and "./defualt.yaml" in text
    Path("mine").write_text("x")
    with pytest.raises(ResourceError, match=r"a file named 'mine' is here: pass it as \./mine"):
        resolve("mine", "recipe")


def test_cli_lists_and_copies(tmp_path):
    result = run("recipes")
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0] == "recipes:" and "manifests:" in lines
    default = next(line for line in lines if line.split()[:1] == ["default"])
    assert "Jacquard-CL" in default
    target = tmp_path / "my.yaml"
    result = run("recipes", "--copy", "default", target)
    assert result.exit_code == 0, result.output
    assert target.read_bytes() == (ROOT / "recipes" / "default.yaml").read_bytes()
    result = run("recipes", "--copy", "default", target)
    assert result.exit_code == 2 and "already exists; use --force" in result.output
    target.write_text("edited")
    assert run("recipes", "--copy", "default", target, "--force").exit_code == 0
    assert target.read_bytes() == (ROOT / "recipes" / "default.yaml").read_bytes()
    result = run("recipes", "--copy", "tiny-sample", tmp_path)  # a folder: keeps the name
    assert result.exit_code == 0 and (tmp_path / "tiny-sample.json").is_file()
    result = run("recipes", "--copy", "nope", tmp_path / "x.yaml")
    assert result.exit_code == 2 and "no shipped recipe or manifest of that name" in result.output
    assert not (tmp_path / "x.yaml").exists()


def test_copy_does_not_write_through_a_link(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    link = tmp_path / "my.yaml"
    link.symlink_to(victim)
    result = run("recipes", "--copy", "default", link, "--force")
    assert result.exit_code == 2 and "not a regular file" in result.output
    assert victim.read_text() == "keep"


def test_build_and_verify_by_name(tiny_sample, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # names work from any folder
    result = run(
        "build",
        "tiny",
        "--jacquard-root",
        tiny_sample,
        "--metadata",
        tiny_sample / "metadata.csv",
        "--workers",
        "1",
        "--out",
        "out",
    )
    assert result.exit_code == 0, result.output
    result = run("verify", "out/", "--manifest", "tiny-sample")
    assert result.exit_code == 0, result.output
    assert result.output.startswith("OK:") and "tiny-sample.json" in result.output
    # the path form still works, and a wrong name fails in one line before anything is read
    result = run("verify", "out/", "--manifest", str(ROOT / "manifests" / "tiny-sample.json"))
    assert result.exit_code == 0, result.output
    result = run("verify", "out/", "--manifest", "tiny_sample")
    assert result.exit_code == 2
    assert "no shipped manifest of that name (did you mean 'tiny-sample'?)" in result.output
    result = run("build", "tinyy", "--sample", "tiny")
    assert result.exit_code == 2 and "did you mean 'tiny'?" in result.output
    assert not Path("out2").exists()


def test_help_shows_what_works_when_installed():
    top = run("--help").output
    assert "jcl-gen build default --sample" in top and "recipes/default.yaml" not in top
    assert "recipes" in top
    build = run("build", "--help").output
    assert "jcl-gen build tiny --sample tiny" in build and "[demo|tiny]" in build
    assert "--manifest jacquard-cl-sample" in run("verify", "--help").output


def test_manifest_names_match_the_readme():
    readme = (ROOT / "README.md").read_text()
    for name in ("jacquard-cl-sample", "tiny-sample"):
        assert f"--manifest {name}" in readme
    data = json.loads((ROOT / "manifests" / "tiny-sample.json").read_text())
    assert data["recipe"]["name"] == load_recipe(ROOT / "recipes" / "tiny.yaml").name


def test_a_sample_too_small_for_the_recipe_says_which_would_do(tiny_sample, tmp_path, monkeypatch):
    """`build default --sample tiny`: one line naming the shortfall and what to run instead."""
    from jacquard_cl_gen.builder.inputs import sample_cache

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("JCL_CACHE", str(tmp_path / "cache"))
    sample_cache("tiny").parent.mkdir(parents=True)
    sample_cache("tiny").symlink_to(tiny_sample, target_is_directory=True)  # the cached tiny sample
    result = run("build", "default", "--sample", "tiny", "--workers", "1", "--out", "out")
    assert result.exit_code != 0
    line = result.output.strip().splitlines()[-1]
    assert (
        "select.per_category asks for 150" in line and "synthetic tiny sample is too small" in line
    )
    assert "--sample demo" in line and "jcl-gen build tiny --sample tiny" in line
    assert not Path("out").exists()
