"""Scenario recipes (docs/scenarios.md): the shipped four built from the tiny sample, their
invariants read back from the HDF5 file, their committed manifests, byte-identical rebuilds, and
broken scenario recipes refused in one line naming the key."""

import json

import h5py
import pytest
from click.testing import CliRunner

from jacquard_cl_gen import buildfile
from jacquard_cl_gen.builder import build
from jacquard_cl_gen.builder.verify import verify
from jacquard_cl_gen.cli import main
from jacquard_cl_gen.errors import RecipeError
from jacquard_cl_gen.recipe import load_recipe, parse_recipe

from tests.conftest import RECIPES, ROOT

SCENARIOS = ("class-incremental", "object-incremental", "pose-incremental", "nic")
#: what each shipped recipe's tasks must not share (the scenario's own axis)
AXIS = {
    "class-incremental": "category",
    "object-incremental": "object",
    "pose-incremental": "view",
    "nic": "category",
}


def _build(recipe, sample, out, workers=1):
    return build(
        recipe, out, jacquard_root=sample, metadata=sample / "metadata.csv", workers=workers
    )


@pytest.fixture(scope="module")
def scenario_builds(tiny_sample, tmp_path_factory):
    """``{name: BuildResult}`` of the four shipped scenario recipes, built once with 1 worker."""
    root = tmp_path_factory.mktemp("scenario-builds")
    return {name: _build(RECIPES / f"{name}.yaml", tiny_sample, root / name) for name in SCENARIOS}


def _read(h5_path):
    """``{task: {split: [(sample_id, label), ...]}}`` and the scenario attribute of a build."""
    with h5py.File(h5_path, "r") as handle:
        scenario = json.loads(handle.attrs["scenario"])
        tasks = {}
        for task in json.loads(handle["tasks"].attrs["task_ids"]):
            tasks[task] = {}
            for split in buildfile.SPLITS:
                group = handle[f"tasks/{task}/{split}"]
                ids = buildfile.read_strings(group["sample_id"])
                tasks[task][split] = list(zip(ids, group["label"][()].tolist()))
    return tasks, scenario


def _axis(sample_id, label, axis):
    object_id, scene = sample_id.rsplit("/", 1)
    return {"category": label, "object": object_id, "view": int(scene)}[axis]


@pytest.mark.parametrize("name", SCENARIOS)
def test_invariants_of_each_shipped_scenario(scenario_builds, name):
    result = scenario_builds[name]
    recipe = load_recipe(RECIPES / f"{name}.yaml")
    tasks, scenario = _read(result.h5_path)
    selection = json.loads(result.manifest_path.read_text())["selection"]
    split_of = {row["sample_id"]: row["split"] for row in selection}
    assert scenario["type"] == recipe.scenario.type == name
    # every selected scene is in exactly one task, in the split the whole selection gave it
    held = [
        (sid, split)
        for by_split in tasks.values()
        for split, rows in by_split.items()
        for sid, _ in rows
    ]
    assert sorted(sid for sid, _ in held) == sorted(split_of)
    assert all(split_of[sid] == split for sid, split in held)
    totals = {split: sum(len(t[split]) for t in tasks.values()) for split in buildfile.SPLITS}
    assert totals == {"train": 32, "val": 8, "test": 10}  # 0.64 / 0.16 / 0.2 of all 50 scenes
    # what the scenario brings per task is disjoint between tasks
    seen = {}
    for task, by_split in tasks.items():
        values = {
            _axis(sid, label, AXIS[name]) for rows in by_split.values() for sid, label in rows
        }
        assert not values & set(seen), f"{task} shares {values & set(seen)} with {seen}"
        seen.update(dict.fromkeys(values, task))
        labels = sorted({label for rows in by_split.values() for _, label in rows})
        assert scenario["tasks"][task]["classes"] == labels
        assert scenario["tasks"][task]["scenes"] == {s: len(r) for s, r in by_split.items()}
        assert all(by_split[split] for split in buildfile.SPLITS), f"{task} lacks a split"
    if name in ("class-incremental", "nic"):  # one new category per task, in recipe order
        assert [scenario["tasks"][t]["classes"] for t in tasks] == [[0], [1], [2], [3], [4]]
        assert scenario["class_head"] == "seen"
    else:  # the same categories in every task
        assert all(scenario["tasks"][t]["classes"] == [0, 1, 2, 3, 4] for t in tasks)
        assert scenario["class_head"] == "all"


@pytest.mark.parametrize("name", SCENARIOS)
def test_shipped_scenario_matches_its_committed_manifest(scenario_builds, name):
    result = scenario_builds[name]
    report = verify(result.h5_path.parent, manifest=ROOT / "manifests" / f"{name}-tiny-sample.json")
    assert report.ok, report.problems
    manifest = json.loads(result.manifest_path.read_text())
    info = buildfile.read_info(result.h5_path)
    assert info.scenario == manifest["build"]["scenario"]
    croissant = json.loads((result.h5_path.parent / "croissant.json").read_text())
    (row,) = next(r for r in croissant["recordSet"] if r["@id"] == "scenario")["data"]
    assert row["scenario/type"] == name and name in croissant["keywords"]


@pytest.mark.parametrize("name", SCENARIOS)
def test_scenario_rebuilds_byte_identically_with_two_workers(
    scenario_builds, tiny_sample, tmp_path, name
):
    again = _build(RECIPES / f"{name}.yaml", tiny_sample, tmp_path / "out", workers=2)
    first = scenario_builds[name]
    assert again.h5_path.read_bytes() == first.h5_path.read_bytes()
    assert again.manifest_path.read_bytes() == first.manifest_path.read_bytes()


def test_a_build_without_scenario_records_none(tiny_build):
    assert buildfile.read_info(tiny_build.h5_path).scenario is None
    with h5py.File(tiny_build.h5_path, "r") as handle:
        assert "scenario" not in handle.attrs


CLASS = (RECIPES / "class-incremental.yaml").read_text()
POSE = (RECIPES / "pose-incremental.yaml").read_text()
OBJECT = (RECIPES / "object-incremental.yaml").read_text()

BROKEN = {
    "shared category": (
        CLASS,
        "scenes: {categories: [desk lamp]}",
        "scenes: {categories: [airplane]}",
        "tasks[1].scenes.categories[0]: 'airplane' is already in tasks[0]: class-incremental "
        "tasks must not share categories",
    ),
    "task without its categories": (
        CLASS,
        ", scenes: {categories: [pencil]}",
        "",
        "tasks[4]: a class-incremental task must say scenes.categories",
    ),
    "unknown category": (
        CLASS,
        "categories: [bowl]",
        "categories: [bowel]",
        "tasks[2].scenes.categories[0]: unknown category 'bowel' (did you mean 'bowl'?)",
    ),
    "unknown scenario": (
        CLASS,
        "type: class-incremental",
        "type: class-incremetal",
        "scenario.type:",
    ),
    "scenes without scenario": (
        CLASS,
        "scenario:\n  type: class-incremental\n  task_labels: {train: false, test: false}\n",
        "",
        "tasks[0].scenes: restricts the task's scenes, which needs a top-level scenario: section",
    ),
    "category in no task": (
        CLASS,
        '  - {id: pencil, description: "pencils, original rendering", seed: 4, scenes: {categories: [pencil]}}\n',
        "",
        "scenario: no task holds the scenes of category 'pencil', view 0: every selected scene "
        "must be in a task",
    ),
    "overlapping views": (
        POSE,
        "scenes: {views: [4]}",
        "scenes: {views: [3, 4]}",
        "tasks[2].scenes.views[0]: 3 is already in tasks[1]: pose-incremental tasks must not "
        "share views",
    ),
    "view out of range": (
        POSE,
        "scenes: {views: [4]}",
        "scenes: {views: [5]}",
        "tasks[2].scenes.views[0]: must be >= 0 and <= 4, got 5",
    ),
    "object group beyond the count": (
        OBJECT,
        "object_groups: [1]",
        "object_groups: [2]",
        "tasks[1].scenes.object_groups[0]: must be >= 0 and <= 1, got 2",
    ),
    "object groups without a count": (
        OBJECT,
        "  object_groups: {count: 2, seed: 0}\n",
        "",
        "tasks[0].scenes.object_groups: needs scenario.object_groups: {count: N}",
    ),
    "task labels as yes": (
        CLASS,
        "task_labels: {train: false, test: false}",
        "task_labels: {train: yes, test: false}",
        "scenario.task_labels.train:",
    ),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_broken_scenario_recipes_are_refused_in_one_line(case):
    text, old, new, expected = BROKEN[case]
    assert old in text, f"the edit of {case!r} no longer applies"
    with pytest.raises(RecipeError) as caught:
        parse_recipe(text.replace(old, new, 1), path="my.yaml")
    message = str(caught.value)
    assert "\n" not in message and message.startswith("my.yaml:")
    assert expected in message, message


def test_a_scene_left_out_of_every_task_is_refused():
    text = POSE.replace("views: [2, 3]", "views: [2]")
    with pytest.raises(RecipeError) as caught:
        parse_recipe(text, path="my.yaml")
    assert (
        "scenario: no task holds the scenes of view 3: every selected scene must be in a task"
        in str(caught.value)
    )


def test_shared_scenes_lets_tasks_overlap():
    text = POSE.replace("scenes: {views: [4]}", "scenes: {views: [0, 4]}").replace(
        "type: pose-incremental", "type: domain-incremental\n  shared_scenes: true"
    )
    recipe = parse_recipe(text)
    assert recipe.scenario.shared_scenes and recipe.scenario.task_scenes("view-4").views == (0, 4)


def test_the_cli_refuses_a_broken_scenario_in_one_line(tmp_path):
    broken = tmp_path / "broken.yaml"
    broken.write_text(CLASS.replace("categories: [bowl]", "categories: [airplane]"))
    result = CliRunner().invoke(main, ["build", str(broken), "--out", str(tmp_path / "out")])
    assert result.exit_code != 0 and not (tmp_path / "out").exists()
    (line,) = result.output.strip().splitlines()
    assert "tasks[2].scenes.categories[0]: 'airplane' is already in tasks[0]" in line


def test_load_and_the_torch_dataset_expose_the_task_classes(scenario_builds, tiny_build):
    from jacquard_cl_gen import data

    folder = scenario_builds["class-incremental"].h5_path.parent
    assert data.task_classes(folder, "bowl") == [2]
    assert data.scenario(folder)["type"] == "class-incremental"
    with data.load(folder, "soda-can", "test") as split:
        assert split.task_classes == [3] and set(split.labels.tolist()) == {3}
        assert split.scenario["class_head"] == "seen"
    assert data.task_classes(tiny_build.h5_path, "T3") == [0, 1, 2, 3, 4]
    assert data.scenario(tiny_build.h5_path) is None
    with pytest.raises(data.LoadError, match="unknown task 'T3'; valid tasks: airplane, desk-lamp"):
        data.task_classes(folder, "T3")
    pytest.importorskip("torch")
    from jacquard_cl_gen.torch_data import GraspDataset

    assert GraspDataset(folder, "pencil", "train").task_classes == [4]


def test_a_scenario_attribute_without_class_lists_is_refused(scenario_builds, tmp_path):
    import shutil

    copy = tmp_path / "copy.h5"
    shutil.copy(scenario_builds["nic"].h5_path, copy)
    with h5py.File(copy, "r+") as handle:
        scenario = json.loads(handle.attrs["scenario"])
        scenario["tasks"]["pencil-fabric"]["classes"] = [9]
        handle.attrs["scenario"] = json.dumps(scenario)
    with pytest.raises(buildfile.LoadError) as caught:
        buildfile.read_info(copy)
    assert "root attribute 'scenario': task 'pencil-fabric' has no list of class labels" in str(
        caught.value
    )


def test_info_prints_the_scenario_and_each_task_s_scenes(scenario_builds):
    result = CliRunner().invoke(main, ["info", str(scenario_builds["class-incremental"].h5_path)])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert (
        "scenario   class-incremental: task labels at training no, at test no; class head seen"
        in lines
    )
    assert "         classes soda can; scenes train 6, val 2, test 2" in lines


@pytest.fixture(scope="module")
def original_build(tiny_sample, tmp_path_factory):
    """The scenario recipes' selection, splits and image size without a scenario: one task in
    the original rendering holding every selected scene (as the paper's build does)."""
    text = (RECIPES / "class-incremental.yaml").read_text()
    head = text[: text.index("scenario:")]
    assert "image_size: 224" in head and "at_most: 130" in head
    folder = tmp_path_factory.mktemp("original")
    recipe = folder / "original.yaml"
    recipe.write_text(head + "tasks:\n  - {id: T5, description: original rendering, seed: 5}\n")
    return _build(recipe, tiny_sample, folder / "out")


@pytest.mark.parametrize("name", ["class-incremental", "pose-incremental"])
def test_a_task_holds_the_same_samples_as_the_paper_s_build(scenario_builds, original_build, name):
    """Original rendering: every array of a scene in a scenario task equals the same scene in
    a build without a scenario (its one task T5 holds every scene), grasps and labels included."""
    from jacquard_cl_gen import data

    reference = {}
    for split in buildfile.SPLITS:
        with data.load(original_build.h5_path, "T5", split) as part:
            for n, sample_id in enumerate(part.sample_ids):
                reference[sample_id] = part[n]
    folder, compared = scenario_builds[name].h5_path, 0
    for task in data.tasks(folder):
        for split in buildfile.SPLITS:
            with data.load(folder, task, split) as part:
                for n, sample_id in enumerate(part.sample_ids):
                    ours, theirs = part[n], reference[sample_id]
                    for field in ("image", "depth", "mask", "grasps"):
                        assert (getattr(ours, field) == getattr(theirs, field)).all()
                    assert ours.label == theirs.label
                    compared += 1
    assert compared == len(reference) == 50  # every scene of the tiny sample, once


def test_mlcroissant_validates_a_scenario_build_s_croissant(scenario_builds):
    mlc = pytest.importorskip("mlcroissant")
    folder = scenario_builds["class-incremental"].h5_path.parent
    dataset = mlc.Dataset(jsonld=str(folder / "croissant.json"))
    issues = dataset.metadata.ctx.issues
    assert not issues.errors, issues.report()
    (row,) = list(dataset.records("scenario"))
    assert row["scenario/class_head"] in ("seen", b"seen")
    tasks = {
        (t["tasks/id"].decode() if isinstance(t["tasks/id"], bytes) else t["tasks/id"]): t
        for t in dataset.records("tasks")
    }
    assert json.loads(tasks["bowl"]["tasks/classes"]) == [2]
    assert json.loads(tasks["bowl"]["tasks/scenes"])["scenes"] == {"train": 6, "val": 2, "test": 2}
