"""croissant.json and selection.csv: valid Croissant (checked by mlcroissant, offline), the same
content as the HDF5 file and the manifest, and covered by verify."""

import csv
import hashlib
import json
import shutil
import socket
import subprocess
import sys

import h5py
import pytest

from jacquard_cl_gen.builder import croissant, manifest, store
from jacquard_cl_gen.builder.verify import verify

mlc = pytest.importorskip("mlcroissant")


@pytest.fixture()
def offline(monkeypatch):
    """Any attempt to open a network connection fails the test (mlcroissant must work offline)."""

    def refuse(*args, **kwargs):
        raise AssertionError("network access attempted")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)
    monkeypatch.setattr(socket, "getaddrinfo", refuse)


@pytest.fixture(scope="module")
def out(tiny_build):
    return tiny_build.h5_path.parent


@pytest.fixture(scope="module")
def data(out):
    return json.loads((out / manifest.MANIFEST_NAME).read_text())


def _text(value):
    """mlcroissant yields CSV text as bytes and inline text as str."""
    return value.decode() if isinstance(value, bytes) else value


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_mlcroissant_validates_and_loads_offline(out, data, offline):
    dataset = mlc.Dataset(jsonld=str(out / croissant.CROISSANT_NAME))
    issues = dataset.metadata.ctx.issues
    assert not issues.errors, issues.report()
    # the only remark: no datePublished (a build carries no timestamps, by design)
    assert all("datePublished" in w for w in issues.warnings), issues.report()
    samples = list(dataset.records("samples"))
    by_split = {
        split: [
            _text(r["samples/sample_id"]) for r in samples if _text(r["samples/split"]) == split
        ]
        for split in store.SPLITS
    }
    with h5py.File(tiny_build_h5(out, data), "r") as h5:
        for split in store.SPLITS:
            ids = store.read_strings(h5[f"tasks/T0/{split}/{store.SAMPLE_ID}"])
            labels = h5[f"tasks/T0/{split}/{store.LABEL}"][()].tolist()
            assert by_split[split] == ids
            assert [
                r["samples/label"] for r in samples if _text(r["samples/split"]) == split
            ] == labels
        classes = store.read_strings(h5["classes"])
        assert [_text(r["classes/name"]) for r in dataset.records("classes")] == classes
        tasks = list(dataset.records("tasks"))
        assert [_text(t["tasks/id"]) for t in tasks] == json.loads(h5["tasks"].attrs["task_ids"])
        for t in tasks:
            attrs = h5[f"tasks/{_text(t['tasks/id'])}"].attrs
            assert _text(t["tasks/description"]) == attrs["description"]
            assert json.loads(t["tasks/ops"]) == json.loads(attrs["ops"])
    splits = {_text(r["splits/name"]): r["splits/scenes"] for r in dataset.records("splits")}
    assert splits == data["build"]["splits"] == {s: len(v) for s, v in by_split.items()}


def tiny_build_h5(out, data):
    return out / next(n for n in data["outputs"] if n.endswith(".h5"))


def test_file_objects_and_array_fields_describe_the_files(out, data):
    meta = json.loads((out / croissant.CROISSANT_NAME).read_text())
    assert meta["conformsTo"] == croissant.CONFORMS_TO and meta["@type"] == "sc:Dataset"
    assert (meta["name"], meta["version"]) == (data["recipe"]["name"], data["recipe"]["version"])
    files = {f["contentUrl"]: f for f in meta["distribution"]}
    h5_path = tiny_build_h5(out, data)
    assert set(files) == {h5_path.name, croissant.SELECTION_NAME}
    for name, entry in files.items():
        assert entry["sha256"] == _sha(out / name) == data["outputs"][name]["sha256"]
    fields = {
        f["name"]: f for rs in meta["recordSet"] if rs["@id"] == "arrays" for f in rs["field"]
    }
    assert set(fields) == {
        store.RGB,
        store.DEPTH,
        store.MASK,
        store.LABEL,
        store.SAMPLE_ID,
        store.GRASPS,
    }
    with h5py.File(h5_path, "r") as h5:
        for name, field in fields.items():
            dataset = h5[f"tasks/T3/val/{name}"]
            assert field["source"]["extract"]["column"] == f"/tasks/<task_id>/<split>/{name}"
            assert f"dtype {dataset.dtype.str}" in field["description"], name
            if dataset.ndim > 1:
                shape = [int(s) for s in field["arrayShape"].split(",")]
                expected = [-1, 5] if name == store.GRASPS else list(dataset.shape[1:])
                assert field["isArray"] is True and shape == expected
    assert "metres" in fields[store.DEPTH]["description"]


def test_selection_csv_columns_and_rows(out, data):
    rows = list(csv.DictReader((out / croissant.SELECTION_NAME).open(newline="", encoding="utf-8")))
    assert list(rows[0]) == list(croissant.SELECTION_COLUMNS)
    assert len(rows) == len(data["selection"]) == data["build"]["n_scenes"]
    for row, record in zip(rows, data["selection"]):
        assert row["sample_id"] == record["sample_id"] == f"{row['object_id']}/{row['scene']}"
        assert (row["category"], int(row["label"]), row["split"]) == (
            record["class"],
            record["label"],
            record["split"],
        )
    assert b"\r" not in (out / croissant.SELECTION_NAME).read_bytes()


def test_derived_files_are_the_manifests(out, data):
    """Both files are a pure function of the manifest: made again, they are the same bytes."""
    h5_name = tiny_build_h5(out, data).name
    again = dict(data, outputs={h5_name: data["outputs"][h5_name]})
    files = croissant.add_derived(again, h5_name)
    assert again["outputs"] == data["outputs"]
    for name, content in files.items():
        assert (out / name).read_bytes() == content


@pytest.mark.parametrize("damage", ["edit-csv", "edit-croissant", "delete-croissant"])
def test_verify_catches_damaged_derived_files(out, tmp_path, damage):
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    if damage == "edit-csv":
        path = copy / croissant.SELECTION_NAME
        path.write_text(path.read_text().replace(",train\n", ",test\n", 1))
    elif damage == "edit-croissant":
        path = copy / croissant.CROISSANT_NAME
        path.write_text(path.read_text().replace('"version": "', '"version": "9', 1))
    else:
        path = copy / croissant.CROISSANT_NAME
        path.unlink()
    report = verify(copy)
    assert not report.ok
    assert [m for m in report.mismatches if path.name in m], report.mismatches
    assert verify(out).ok


def test_describe_ops_in_words():
    assert croissant.describe_ops({"seed": 5}) == "none (the source rendering, resized)"
    text = croissant.describe_ops({"blur": {"sigma": 2.0, "depth": False}, "seed": 9})
    assert text == "blur: depth False, sigma 2.0 px"
    light = croissant.describe_ops({"light": {"gain": 0.6, "temperature": 3200.0, "shadow": None}})
    assert light == "light: gain 0.6, temperature 3200.0 K"
    wood = croissant.describe_ops({"background": {"family": "wood", "dark": [122, 76, 40]}})
    assert wood == "background wood: dark RGB (122, 76, 40)"


def test_mlcroissant_command_line_validates(out):
    """The check a hub runs: ``mlcroissant validate`` (with network access refused in the child)."""
    guard = (
        "import socket, runpy, sys\n"
        "def refuse(*a, **k): raise OSError('network access attempted')\n"
        "socket.socket.connect = refuse; socket.create_connection = refuse\n"
        "sys.argv = ['mlcroissant', 'validate', '--jsonld', sys.argv[1]]\n"
        "from mlcroissant.scripts.cli import main\n"
        "sys.exit(main())\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", guard, str(out / croissant.CROISSANT_NAME)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "Done" in done.stderr + done.stdout or "valid" in (done.stderr + done.stdout).lower()
