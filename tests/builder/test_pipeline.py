"""The build on the tiny sample: layout, contents, determinism, manifest, HDF5 tools."""

import hashlib
import json
import re
import shutil
import subprocess

import h5py
import numpy as np
import pytest

from jacquard_cl_gen.builder import store
from jacquard_cl_gen.builder import build
from jacquard_cl_gen.grasp.rectangles import scale
from jacquard_cl_gen.builder.manifest import dumps, file_record
from jacquard_cl_gen.builder.verify import verify
from jacquard_cl_gen.recipe import load_recipe
from jacquard_cl_gen.render import prepare_scene
from jacquard_cl_gen.source import load_scene, scan

from tests.conftest import RECIPES, ROOT

TINY = RECIPES / "tiny.yaml"


def sha256(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def recipe():
    return load_recipe(TINY)


@pytest.fixture(scope="module")
def h5(tiny_build):
    with h5py.File(tiny_build.h5_path, "r") as handle:
        yield handle


def test_result_and_files(tiny_build, recipe):
    out = tiny_build.h5_path.parent
    assert tiny_build.h5_path == out / f"{recipe.name}.h5"
    assert tiny_build.manifest_path == out / "manifest.json"
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [tiny_build.h5_path.name, "manifest.json", "selection.csv", "croissant.json"]
    )
    assert tiny_build.n_tasks == len(recipe.tasks) == 10
    assert tiny_build.n_scenes == recipe.splits.train + recipe.splits.val + recipe.splits.test
    assert tiny_build.bytes == tiny_build.h5_path.stat().st_size


def test_root_attributes(h5, recipe):
    a = h5.attrs
    assert a["format"] == "jacquard-cl" and a["format_version"] == 1
    assert (a["name"], a["version"]) == (recipe.name, recipe.version)
    assert a["recipe"] == recipe.text and a["recipe_sha256"] == recipe.sha256
    assert (a["image_size"], a["source_size"], a["width_scale"]) == (64, 1024, 32.0)
    names = [c.name for c in recipe.categories]
    assert json.loads(a["classes"]) == names == store.read_strings(h5["classes"])
    assert json.loads(a["orders"]) == [list(o) for o in recipe.orders]
    assert json.loads(h5["tasks"].attrs["task_ids"]) == list(recipe.task_ids)
    for task in recipe.tasks:
        group = h5[f"tasks/{task.id}"]
        assert group.attrs["description"] == task.description
        assert json.loads(group.attrs["ops"]) == task.ops()


def test_split_arrays(h5, recipe):
    s = recipe.image_size
    sizes = {"train": recipe.splits.train, "val": recipe.splits.val, "test": recipe.splits.test}
    seen = set()
    for split, n in sizes.items():
        g = h5[f"tasks/T0/{split}"]
        ids = store.read_strings(g["sample_id"])
        assert ids == sorted(ids) and len(ids) == n
        assert not seen & set(ids)
        seen |= set(ids)
        off = g["grasp_offsets"][()]
        assert off.dtype == np.int64 and off.shape == (n + 1,) and off[0] == 0
        assert np.all(np.diff(off) > 0) and off[-1] == g["grasps"].shape[0]
        for name, shape, dtype in (
            ("rgb", (n, s, s, 3), np.uint8),
            ("depth", (n, s, s), np.float32),
            ("mask", (n, s, s), np.uint8),
            ("label", (n,), np.int64),
            ("grasps", (off[-1], 5), np.float32),
        ):
            assert g[name].shape == shape and g[name].dtype == dtype, name
        for name in ("rgb", "depth", "mask"):
            assert g[name].chunks == (1,) + g[name].shape[1:]
            assert g[name].compression in (None, "gzip") and (g[name].compression_opts or 0) <= 4
        assert set(np.unique(g["label"][()])) == set(range(len(recipe.categories)))
        assert g["depth"][()].min() > 0


def test_shared_arrays_are_hard_links(h5, recipe):
    for split in store.SPLITS:
        first = h5[f"tasks/T0/{split}"]
        for task in recipe.tasks[1:]:
            group = h5[f"tasks/{task.id}/{split}"]
            for name in ("depth", "mask", "label", "sample_id", "grasps", "grasp_offsets"):
                assert group[name].id == first[name].id, (task.id, split, name)
            assert group["rgb"].id != first["rgb"].id
    rgb = [h5[f"tasks/{t.id}/test/rgb"][0] for t in recipe.tasks]
    assert len({r.tobytes() for r in rgb}) == len(rgb), "every task renders differently"


def test_original_task_matches_the_source(h5, tiny_sample, recipe):
    """The task without operations is the source scene resized once; grasps scaled by S/1024."""
    original = next(t.id for t in recipe.tasks if set(t.ops()) == {"seed"})
    group = h5[f"tasks/{original}/val"]
    index = 3
    sample_id = store.read_strings(group["sample_id"])[index]
    scene = next(s for s in scan(tiny_sample) if s.sample_id == sample_id)
    data = load_scene(scene)
    prepared = prepare_scene(data.rgb, data.depth, data.mask, recipe.image_size)
    np.testing.assert_array_equal(group["rgb"][index], prepared.rgb)
    np.testing.assert_array_equal(group["depth"][index], prepared.depth)
    np.testing.assert_array_equal(group["mask"][index], prepared.mask)
    off = group["grasp_offsets"][()]
    np.testing.assert_array_equal(
        group["grasps"][off[index] : off[index + 1]],
        scale(data.grasps, recipe.image_size / 1024).astype(np.float32),
    )


def test_same_inputs_same_bytes_any_worker_count(tiny_build, tiny_sample, tmp_path):
    again = build(
        TINY,
        tmp_path / "w2",
        jacquard_root=tiny_sample,
        metadata=tiny_sample / "metadata.csv",
        workers=2,
    )
    assert sha256(again.h5_path) == sha256(tiny_build.h5_path)
    assert sha256(again.manifest_path) == sha256(tiny_build.manifest_path)


def test_manifest_records_everything(tiny_build, tiny_sample, recipe):
    text = tiny_build.manifest_path.read_text()
    data = json.loads(text)
    assert text == dumps(data) and list(data) == sorted(data)
    assert '"sha256": [ "' in text, "per-sample lists are written on one line"
    assert data["recipe"]["sha256"] == recipe.sha256 and data["recipe"]["text"] == recipe.text
    assert set(data["libraries"]) >= {"numpy", "h5py", "hdf5", "opencv"}
    out = tiny_build.h5_path.parent
    assert data["outputs"] == {
        name: file_record(out / name)
        for name in (tiny_build.h5_path.name, "selection.csv", "croissant.json")
    }
    objects = data["objects"]
    assert objects["/"]["attrs"]["width_scale"] == {"type": "<f8", "value": 32.0}
    assert objects["/tasks/T7"]["attrs"]["ops"]["value"] == json.dumps(
        recipe.tasks[7].ops(), sort_keys=True
    )
    with h5py.File(tiny_build.h5_path, "r") as h5:
        datasets = set()
        h5.visit(lambda name: datasets.add(name) if isinstance(h5[name], h5py.Dataset) else None)
    recorded = {p for p, r in data["arrays"].items()} | {
        p for r in data["arrays"].values() for p in r.get("links", [])
    }
    assert (
        datasets <= recorded
        and {p.lstrip("/") for p, r in objects.items() if r["kind"] == "dataset"} == recorded
    )
    files = data["sources"]["files"]
    # rgb, depth, mask of every rendered scene; grasps.txt of every candidate (read to select)
    assert len(files) == 3 * tiny_build.n_scenes + 50
    rel, record = sorted(files.items())[0]
    assert record == file_record(tiny_sample / rel)
    assert data["sources"]["metadata"] == {
        "metadata.csv": file_record(tiny_sample / "metadata.csv")
    }
    selection = data["selection"]
    assert len(selection) == tiny_build.n_scenes
    with h5py.File(tiny_build.h5_path, "r") as h5:
        test_ids = store.read_strings(h5["tasks/T0/test/sample_id"])
        assert [s["sample_id"] for s in selection if s["split"] == "test"] == test_ids
        rgb = h5["tasks/T3/train/rgb"][()]
        record = data["arrays"]["tasks/T3/train/rgb"]
        assert record["sha256"] == hashlib.sha256(rgb.tobytes()).hexdigest()
        assert (
            record["shape"] == list(rgb.shape) and len(record["samples"]["sha256"]) == rgb.shape[0]
        )
        assert data["arrays"]["tasks/T0/train/mask"]["links"] == [
            f"tasks/T{i}/train/mask" for i in range(1, 10)
        ]


def test_committed_tiny_manifest_verifies(tiny_build):
    report = verify(tiny_build.h5_path.parent, manifest=ROOT / "manifests" / "tiny-sample.json")
    assert report.ok, report.mismatches
    assert report.checked_arrays == 3 * (10 + 6) + 1  # + /classes


@pytest.mark.skipif(shutil.which("h5dump") is None, reason="hdf5-tools not installed")
def test_h5dump_reads_the_file(tiny_build):
    header = subprocess.run(
        ["h5dump", "-H", str(tiny_build.h5_path)], capture_output=True, text=True
    )
    assert header.returncode == 0, header.stderr
    assert 'HARDLINK "/tasks/T0/test/mask"' in header.stdout
    data = subprocess.run(
        [
            "h5dump",
            "-d",
            "/tasks/T9/test/rgb",
            "-s",
            "0,10,10,0",
            "-c",
            "1,1,1,3",
            str(tiny_build.h5_path),
        ],
        capture_output=True,
        text=True,
    )
    assert data.returncode == 0, data.stderr
    with h5py.File(tiny_build.h5_path, "r") as h5:
        expected = ", ".join(str(v) for v in h5["tasks/T9/test/rgb"][0, 10, 10])
    assert f"(0,10,10,0): {expected}" in data.stdout


def test_empty_split_keeps_the_layout(tiny_sample, tmp_path):
    recipe = tmp_path / "no-val.yaml"
    text = re.sub(
        r"splits: \{[^}]*\}",
        "splits: {train: 30, val: 0, test: 10, group_by: image, seed: 0}",
        TINY.read_text(),
        count=1,
    )
    recipe.write_text(text)
    result = build(
        recipe,
        tmp_path / "out",
        jacquard_root=tiny_sample,
        metadata=tiny_sample / "metadata.csv",
        workers=1,
    )
    with h5py.File(result.h5_path, "r") as h5:
        val = h5["tasks/T4/val"]
        assert val["rgb"].shape == (0, 64, 64, 3) and val["grasps"].shape == (0, 5)
        assert val["grasp_offsets"][()].tolist() == [0]
        assert h5["tasks/T4/test/rgb"].shape[0] == 10
    assert verify(result.h5_path.parent).ok


def test_input_errors_come_before_an_existing_output(tiny_build, tmp_path, monkeypatch):
    """A wrong --jacquard-root is reported even when the outputs exist (not hidden behind "already exists")."""
    from jacquard_cl_gen.errors import BuildError

    monkeypatch.setenv("JCL_CACHE", str(tmp_path / "cache"))  # were the sample made, then only here
    out = tiny_build.h5_path.parent
    with pytest.raises(BuildError, match="nowhere: root does not exist"):
        build(
            RECIPES / "tiny.yaml",
            out,
            jacquard_root=tmp_path / "nowhere",
            metadata=tmp_path / "nowhere.csv",
            workers=1,
        )
    with pytest.raises(BuildError, match="drop --jacquard-root"):
        build(RECIPES / "tiny.yaml", out, jacquard_root=tmp_path, sample=True, workers=1)
    with pytest.raises(BuildError, match="already exists"):  # free inputs: the output check follows
        build(RECIPES / "tiny.yaml", out, sample=True, workers=1)
    assert not (
        tmp_path / "cache"
    ).exists()  # the sample is not generated for a build that cannot run
