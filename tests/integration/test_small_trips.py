"""What a new user tripped on: recipe object lists, quiet library calls, thread defaults, collate."""

import os

import pytest
from click.testing import CliRunner

from jacquard_cl_gen.cli import main
from jacquard_cl_gen.errors import RecipeError
from jacquard_cl_gen.recipe import parse_recipe
from jacquard_cl_gen.source import CategorySpec, ObjectLabels, resolve_categories

HEAD = """name: r
version: "1"
splits: {train: 1, val: 0, test: 1}
tasks: [{id: T0}]
select: {per_category: 1}
categories:
"""


def categories(text):
    return parse_recipe(HEAD + text, "r.yaml").categories


def test_objects_are_read_as_written():
    specs = categories(
        "  - {name: a, objects: [0123, abc]}\n  - {name: b, synsets: ['02691156']}\n"
    )
    assert specs[0].objects == ("0123", "abc") and not specs[0].needs_metadata
    assert specs[1].objects == () and specs[1].needs_metadata


@pytest.mark.parametrize(
    "text, message",
    [
        (
            "  - {name: a, objects: abc}\n",
            "r.yaml:7: categories[0].objects: must be a list, got a string",
        ),
        ("  - {name: a, objects: [a/b]}\n", "categories[0].objects[0]: 'a/b' is not an object id"),
        ("  - {name: a, objects: [null]}\n", "categories[0].objects[0]: must be an object id"),
        (
            "  - {name: a, objects: [x1]}\n  - {name: b, objects: [X1]}\n",
            "r.yaml:8: categories[1].objects[0]: object 'X1' is already in categories[0].objects[0]",
        ),
        (
            "  - {name: a, object: [x1]}\n",
            "categories[0].object: unknown key 'object' (did you mean 'objects'?)",
        ),
    ],
)
def test_object_list_errors_name_the_key(text, message):
    with pytest.raises(RecipeError) as err:
        categories(text)
    assert message in str(err.value)


def test_listed_objects_win_over_metadata_and_need_none():
    specs = [CategorySpec("bowl", synsets=("02880940",)), CategorySpec("mine", objects=("0abc",))]
    labels = {
        o: ObjectLabels(object_id=o, synsets=("02880940",), labels=("Bowl",), lemmas=("bowl",))
        for o in ("abc", "def")
    }
    found = resolve_categories(specs, labels, ["abc", "def", "zzz"])
    # "abc" is listed (a leading zero dropped, as Jacquard does); "zzz" has no metadata
    assert found.label == {"abc": 1, "def": 0} and found.unlabelled == ("zzz",)


def test_library_calls_are_quiet_and_the_cli_is_not(tiny_sample, tmp_path, capfd):
    from jacquard_cl_gen.builder import build
    from jacquard_cl_gen.progress import is_quiet, show_progress

    recipe = os.path.join(os.path.dirname(__file__), "..", "..", "recipes", "tiny.yaml")
    kwargs = dict(jacquard_root=tiny_sample, metadata=tiny_sample / "metadata.csv", workers=1)
    capfd.readouterr()
    build(recipe, tmp_path / "a", **kwargs)
    captured = capfd.readouterr()
    assert captured.err == "" and captured.out == ""
    with show_progress():
        build(recipe, tmp_path / "b", **kwargs)
    assert "built " in capfd.readouterr().err and is_quiet()
    result = CliRunner().invoke(
        main,
        [
            "build",
            recipe,
            "--jacquard-root",
            str(tiny_sample),
            "--metadata",
            str(tiny_sample / "metadata.csv"),
            "--workers",
            "1",
            "--out",
            str(tmp_path / "c"),
        ],
    )
    assert result.exit_code == 0 and "built " in result.output
    assert is_quiet()  # the command's setting does not leak into later library calls


def test_thread_default_follows_free_cpus(monkeypatch):
    torch = pytest.importorskip("torch")
    from jacquard_cl_gen.train import speed

    before = torch.get_num_threads()
    try:
        monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(8)), raising=False)
        monkeypatch.setattr(torch, "get_num_threads", lambda: 4)
        monkeypatch.setattr(os, "getloadavg", lambda: (6.4, 0.0, 0.0))
        assert speed.default_threads() == (2, "8 CPUs, load average 6.4")
        monkeypatch.setattr(os, "getloadavg", lambda: (0.2, 0.0, 0.0))
        assert speed.default_threads()[0] == 4  # never more than torch's one per core
        monkeypatch.setattr(os, "getloadavg", lambda: (30.0, 0.0, 0.0))
        assert speed.default_threads()[0] == 1
    finally:
        monkeypatch.undo()
        torch.set_num_threads(before)


def test_predict_has_threads():
    result = CliRunner().invoke(main, ["predict", "--help"])
    assert "--threads" in result.output and "free" in result.output


def test_default_collate_batches_items(tiny_build):
    torch = pytest.importorskip("torch")
    from torch.utils.data import DataLoader
    from jacquard_cl_gen.torch_data import GraspDataset, collate

    dataset = GraspDataset(tiny_build.h5_path, "T0", "train")
    counts = {len(dataset[i]["grasps"]) for i in range(len(dataset))}
    assert len(counts) > 1  # rows differ: torch's own stacking would fail
    plain = next(iter(DataLoader(dataset, batch_size=4)))
    ours = next(iter(DataLoader(dataset, batch_size=4, collate_fn=collate)))
    assert set(plain) == set(ours) and plain["sample_id"] == ours["sample_id"]
    for key in ("input", "maps", "label", "index"):
        assert torch.equal(plain[key], ours[key])
    assert all(torch.equal(a, b) for a, b in zip(plain["grasps"], ours["grasps"]))
    assert type(dataset[0]) is not dict and isinstance(dataset[0], dict)


def test_run_clock_estimates_the_rest():
    pytest.importorskip("torch")
    from jacquard_cl_gen.train.loop import RunClock

    clock = RunClock(epochs_left=20)
    assert clock.eta() == ""
    clock.started -= 90.0  # one epoch took 90 s
    clock.tick()
    assert clock.eta() == "run ~28 min left"  # 19 epochs x 90 s = 28.5 min
    clock.started -= 90.0 * 60
    assert clock.eta().startswith("run ~") and " h " in clock.eta()
