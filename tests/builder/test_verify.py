"""``jcl-gen verify``: a clean build passes; each kind of damage is found and explained."""

import json
import os
import shutil

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from jacquard_cl_gen.builder import croissant, store
from jacquard_cl_gen.builder.manifest import file_record
from jacquard_cl_gen.builder.verify import verify
from jacquard_cl_gen import __version__
from jacquard_cl_gen.cli import main


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture
def copy(tiny_build, tmp_path):
    """A private copy of the tiny build folder (tests damage it)."""
    out = tmp_path / "build"
    shutil.copytree(tiny_build.h5_path.parent, out)
    return out / tiny_build.h5_path.name


def test_clean_build_verifies_with_sources(tiny_build, tiny_sample):
    result = run("verify", tiny_build.h5_path.parent, "--sources", tiny_sample)
    assert result.exit_code == 0, result.output
    assert result.output.startswith("OK:") and "source files" in result.output


def test_changed_element_names_array_sample_and_size(copy):
    with h5py.File(copy, "r+") as h5:
        ids = store.read_strings(h5["tasks/T0/val/sample_id"])
        depth = h5["tasks/T0/val/depth"]
        sample = depth[2]
        sample[5, 7] += 0.25
        depth[2] = sample
    result = run("verify", copy.parent)
    assert result.exit_code == 1
    line = next(x for x in result.output.splitlines() if "tasks/T0/val/depth" in x)
    assert f"1 of {len(ids)} samples differ ({ids[2]})" in line
    bound = float(line.rsplit(">= ", 1)[1].split()[0])
    assert 0.25 / (64 * 64) * 0.99 <= bound <= 0.25 * 1.001  # a lower bound of the true 0.25
    assert "same arrays" not in result.output


def test_flipped_byte_in_a_chunk_is_found(copy, tiny_build):
    with h5py.File(copy, "r") as h5:
        ds = h5["tasks/T4/test/rgb"]
        info = ds.id.get_chunk_info_by_coord((5, 0, 0, 0))
        sample_id = store.read_strings(h5["tasks/T4/test/sample_id"])[5]
    with open(copy, "r+b") as handle:
        handle.seek(info.byte_offset + info.size // 2)
        byte = handle.read(1)[0]
        handle.seek(info.byte_offset + info.size // 2)
        handle.write(bytes([byte ^ 0xFF]))
    report = verify(copy.parent)
    assert not report.ok
    assert any(
        m.startswith("tasks/T4/test/rgb: 1 of") and sample_id in m for m in report.mismatches
    )
    # the same size is not printed as if it differed
    assert f"{copy.name}: file sha256 differs (same size)" in report.mismatches
    assert not any("same arrays" in n for n in report.notes)


def test_rewritten_file_with_equal_arrays_only_notes(copy, tmp_path):
    """Another writer (different chunking, no hard links): array hashes decide, file hash is a note."""
    other = tmp_path / "other"
    other.mkdir()
    data = json.loads((copy.parent / "manifest.json").read_text())
    shutil.copy(copy.parent / "manifest.json", other / "manifest.json")
    with h5py.File(copy, "r") as src, h5py.File(other / copy.name, "w") as dst:
        for key, value in src.attrs.items():
            dst.attrs[key] = value
        for name in src:
            src.copy(src[name], dst, name=name)
    # the files made from the manifest name the .h5 by its sha256: as a build with that writer makes them
    for name, content in croissant.add_derived(
        dict(data, outputs={copy.name: file_record(other / copy.name)}), copy.name
    ).items():
        (other / name).write_bytes(content)
    report = verify(other)
    assert report.ok, report.mismatches
    note = next(n for n in report.notes if "same arrays, file bytes differ (HDF5/deflate)" in n)
    assert "bytes, manifest" in note, "sizes differ here, so both are printed"
    result = run("verify", other)
    assert result.exit_code == 0 and "note:" in result.output


def test_missing_array_and_damaged_source(copy, tiny_sample, tmp_path):
    with h5py.File(copy, "r+") as h5:
        del h5["tasks/T7/train/rgb"]
    sources = tmp_path / "sources"
    shutil.copytree(tiny_sample, sources)
    rel = sorted(json.loads((copy.parent / "manifest.json").read_text())["sources"]["files"])[1]
    (sources / rel).write_bytes((sources / rel).read_bytes()[:-1] + b"\0")
    names = sorted(json.loads((copy.parent / "manifest.json").read_text())["sources"]["files"])
    (sources / names[2]).unlink()
    os.mkfifo(sources / names[2])  # never opened: a FIFO would block a reader
    (sources / names[3]).unlink()
    result = run("verify", copy, "--sources", sources)
    assert result.exit_code == 1
    assert "/tasks/T7/train/rgb: missing from the build (dataset in the manifest)" in result.output
    assert f"source {rel}: sha256/size differ" in result.output
    assert (
        f"source {names[2]}: a FIFO (named pipe) under {sources}, not a regular file"
        in result.output
    )
    assert f"source {names[3]}: missing under {sources}" in result.output


def test_reference_manifest_from_another_build(copy, tmp_path):
    reference = json.loads((copy.parent / "manifest.json").read_text())
    digests = reference["arrays"]["tasks/T0/test/mask"]["samples"]["sha256"]
    digests[1] = "0" * len(digests[1])
    reference["arrays"]["tasks/T0/test/mask"]["sha256"] = "0" * 64
    path = tmp_path / "reference.json"
    path.write_text(json.dumps(reference))
    result = run("verify", copy.parent, "--manifest", path)
    assert result.exit_code == 1
    assert "tasks/T0/test/mask: 1 of 8 samples differ" in result.output


def test_unusable_inputs_are_one_line_errors(tmp_path, copy):
    result = run("verify", tmp_path / "nowhere")
    assert result.exit_code == 2 and "no such build folder" in result.output
    (copy.parent / "manifest.json").write_text("{not json")
    result = run("verify", copy.parent)
    assert result.exit_code == 2
    assert result.output.count("\n") == 1 and "not a JSON manifest" in result.output


def _set(path, key, change):
    def apply(h5):
        h5[path].attrs[key] = change(h5[path].attrs[key])

    return apply


# What a loader or the scorer reads, changed after the build; each must fail verify (issue 12, item 1).
DAMAGE = {
    "width_scale": (
        _set("/", "width_scale", lambda v: v * 2),
        "/: attribute width_scale is 64.0 (float64), manifest 32.0 (float64)",
    ),
    "recipe": (
        _set("/", "recipe", lambda v: v.replace("seed: 3", "seed: 4", 1)),
        "/: attribute recipe differs at line",
    ),
    "classes attribute": (
        _set("/", "classes", lambda v: json.dumps(list(reversed(json.loads(v))))),
        "/: attribute classes is",
    ),
    "orders": (
        _set("/", "orders", lambda v: json.dumps(json.loads(v)[:1])),
        "/: attribute orders differs",
    ),
    "format_version": (
        _set("/", "format_version", lambda v: v + 1),
        f"/: attribute format_version is {store.FORMAT_VERSION + 1} (int64), "
        f"manifest {store.FORMAT_VERSION} (int64)",
    ),
    "image_size type": (
        _set("/", "image_size", float),
        "/: attribute image_size is 64.0 (float64), manifest 64 (int64)",
    ),
    "task ops": (
        _set("/tasks/T7", "ops", lambda v: v.replace('"gain": 1.25', '"gain": 1.5')),
        "/tasks/T7: attribute ops differs from character",
    ),
    "task description": (
        _set("/tasks/T2", "description", lambda v: v + "!"),
        "/tasks/T2: attribute description is",
    ),
    "task_ids": (
        _set("/tasks", "task_ids", lambda v: json.dumps(json.loads(v)[::-1])),
        "/tasks: attribute task_ids",
    ),
    "attribute removed": (
        lambda h5: h5.attrs.__delitem__("width_scale"),
        "/: attribute width_scale missing from the build (manifest: 32.0 (float64))",
    ),
    "extra attribute": (
        lambda h5: h5["tasks/T0/test/rgb"].attrs.__setitem__("scale", 2.0),
        "/tasks/T0/test/rgb: attribute scale in the build but not in the manifest",
    ),
    "extra dataset": (
        lambda h5: h5.create_dataset("tasks/T0/train/weights", data=np.ones(24)),
        "/tasks/T0/train/weights: in the build but not in the manifest (dataset)",
    ),
    "extra task": (
        lambda h5: h5.copy(h5["tasks/T0"], "tasks/T10"),
        "/tasks/T10: in the build but not in the manifest (group, with 24 objects under it)",
    ),
    "classes dataset": (
        lambda h5: h5["classes"].__setitem__(0, b"bowl"),
        "classes: content differs from the manifest's",
    ),
}


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_every_attribute_and_object_is_compared(copy, case):
    change, expected = DAMAGE[case]
    with h5py.File(copy, "r+") as h5:
        change(h5)
    result = run("verify", copy.parent)
    assert result.exit_code == 1, result.output
    assert f"MISMATCH {expected}" in result.output
    assert "same arrays" not in result.output


def test_soft_link_is_refused_before_anything_is_read(copy):
    """A link is a storage trick (docs/benchmark.md, "What a valid build may contain"): one line, exit 2."""
    with h5py.File(copy, "r+") as h5:
        h5["tasks/T1/test/extra"] = h5py.SoftLink("/tasks/T0/test/rgb")
    result = run("verify", copy.parent)
    assert result.exit_code == 2 and result.output.count("\n") == 1, result.output
    assert (
        "/tasks/T1/test/extra is a soft link to /tasks/T0/test/rgb; a build holds hard links only"
        in result.output
    )


def test_tool_version_is_provenance_a_note(copy):
    with h5py.File(copy, "r+") as h5:
        h5.attrs["tool_version"] = __version__ + "x"
    report = verify(copy.parent)
    assert any(
        f'attribute tool_version is "{__version__}x", manifest "{__version__}"' in n
        for n in report.notes
    )
    # the arrays and attributes match; croissant.json names the old file's sha256, so that mismatch is real
    assert report.mismatches == [m for m in report.mismatches if croissant.CROISSANT_NAME in m]


def test_equal_statistics_say_a_small_difference(copy):
    with h5py.File(copy, "r+") as h5:
        rgb = h5["tasks/T3/val/rgb"]
        sample = rgb[1]
        sample[[0, 1], 0, 0] = sample[[1, 0], 0, 0]  # swap two pixels: min, max and mean unchanged
        if sample.tobytes() == rgb[1].tobytes():
            sample[[0, 40], 3, 1] = sample[[40, 0], 3, 1]
        assert sample.tobytes() != rgb[1].tobytes()
        rgb[1] = sample
    result = run("verify", copy.parent)
    line = next(x for x in result.output.splitlines() if "tasks/T3/val/rgb" in x)
    assert line.endswith("values equal in min/max/mean: a small difference"), line
    assert ">= 0" not in line


def test_published_manifest_names_tasks_and_compares_versions(copy, tmp_path):
    reference = json.loads((copy.parent / "manifest.json").read_text())
    for task in ("T3", "T8"):
        record = reference["arrays"][f"tasks/{task}/train/rgb"]
        record["sha256"] = "0" * 64
        record["samples"]["sha256"][0] = "0" * 12
    path = tmp_path / "published.json"
    path.write_text(json.dumps(reference))
    result = run("verify", copy.parent, "--manifest", path)
    assert result.exit_code == 1
    assert "diagnosis: tasks that differ: T3, T8 (rgb)" in result.output
    assert (
        f"the same jacquard-cl-gen {__version__} made both" in result.output
        and "report it" in result.output
    )
    assert "diagnosis: library versions are the same in both" in result.output
    reference["tool"]["version"], reference["libraries"]["numpy"] = "0.0.9", "1.26.4"
    path.write_text(json.dumps(reference))
    result = run("verify", copy.parent, "--manifest", path)
    own = json.loads((copy.parent / "manifest.json").read_text())["libraries"]["numpy"]
    assert (
        "(this build) vs 0.0.9 (reference)" in result.output
        and "rebuild with jacquard-cl-gen 0.0.9" in result.output
    )
    assert f"numpy {own} (this build) vs 1.26.4 (reference)" in result.output


def test_own_manifest_gives_no_diagnosis(copy):
    with h5py.File(copy, "r+") as h5:
        h5.attrs["width_scale"] = 1.0
    assert "diagnosis" not in run("verify", copy.parent).output


@pytest.mark.parametrize("version", [1, 3])
def test_other_manifest_versions_are_refused_in_one_line(copy, version):
    path = copy.parent / "manifest.json"
    data = json.loads(path.read_text())
    data["manifest_version"] = version
    if version == 1:
        del data["objects"]
    path.write_text(json.dumps(data))
    result = run("verify", copy.parent)
    assert result.exit_code == 2 and result.output.count("\n") == 1, result.output
    assert f"manifest_version {version}" in result.output
    if version == 1:
        assert (
            f"written by jacquard-cl-gen {__version__}" in result.output
            and "reads version 2" in result.output
        )
