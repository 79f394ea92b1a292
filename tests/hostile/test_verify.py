"""``jcl-gen verify`` on tricked builds and hand-edited manifests, in a subprocess under limits.

Each trick is followed by a manifest resealed with the tool's own functions (``damage.reseal``),
so that before the layout rules ``verify`` said OK. Now: storage tricks are one line, exit 2;
a manifest that agrees with a damaged layout is a MISMATCH, exit 1; a manifest naming files
outside the folders, or of the wrong shape, is one line, exit 2; nothing is read unbounded.
"""

import json
import os
import shutil
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest

from tests.support.damage import copy_build, reseal
from jacquard_cl_gen import data
from jacquard_cl_gen.buildfile import LoadError
from tests.support.limited_cli import assert_one_line, open_to_all, run_jcl, unprivileged_prefix
from tests.test_buildfile import DAMAGES, damaged_copy

MEMORY = 1 << 31


def jcl(*args, timeout=120, **popen):
    return run_jcl(args, memory=MEMORY, timeout=timeout, **popen)


#: refused before any array is read: one line, exit 2
STORAGE = ("external-storage", "virtual-dataset", "soft-link", "external-link", "unallocated")


@pytest.mark.parametrize(
    "name",
    sorted(
        STORAGE
        + ("ascii-sample-id", "label-99", "offsets-decreasing", "rgb-float64", "image-size-string")
    ),
)
def test_resealed_trick_does_not_verify(tiny_build, tmp_path, name):
    h5 = damaged_copy(tiny_build, tmp_path, name)
    reseal(h5)
    needle = DAMAGES[name][2]
    proc = jcl("verify", h5.parent, cwd=tmp_path)
    if name in STORAGE:
        assert_one_line(proc, h5, needle)
    else:
        assert proc.returncode == 1, (proc.returncode, proc.stdout, proc.stderr)
        assert "MISMATCH not a valid build: " in proc.stdout and needle in proc.stdout, proc.stdout
        assert "Traceback" not in proc.stderr


def test_resealed_clean_copy_still_verifies(tiny_build, tmp_path):
    """The resealing itself is faithful: without a trick, the copy verifies."""
    h5 = copy_build(tiny_build, tmp_path)
    reseal(h5)
    proc = jcl("verify", h5.parent)
    assert proc.returncode == 0 and proc.stdout.startswith("OK:"), proc.stdout + proc.stderr


def test_outputs_pointing_at_a_pristine_copy_are_refused(tiny_build, tmp_path):
    pristine = copy_build(tiny_build, tmp_path, "pristine")
    h5 = damaged_copy(tiny_build, tmp_path, "label-99")
    manifest = h5.with_name("manifest.json")
    data = json.loads(manifest.read_text())
    record, derived = (
        data["outputs"][h5.name],
        {k: v for k, v in data["outputs"].items() if not k.endswith(".h5")},
    )
    for name in (f"../pristine/{h5.name}", str(pristine)):
        data["outputs"] = {name: record, **derived}
        manifest.write_text(json.dumps(data))
        assert_one_line(
            jcl("verify", h5.parent), "outputs[", "is not a file name of the build folder"
        )
    # a manifest naming another .h5 of the folder is not this build's
    data["outputs"] = {"other.h5": {"bytes": 1, "sha256": "0" * 64}}
    manifest.write_text(json.dumps(data))
    assert_one_line(jcl("verify", h5.parent), f"{h5} is the build file `load` reads")


def _edit(manifest, change):
    data = json.loads(manifest.read_text())
    change(data)
    manifest.write_text(json.dumps(data))


def test_sources_outside_the_root_and_huge_files_are_never_read(tiny_build, tiny_sample, tmp_path):
    h5 = copy_build(tiny_build, tmp_path)
    manifest = h5.with_name("manifest.json")
    original = manifest.read_text()
    _edit(
        manifest,
        lambda d: d["sources"]["files"].update(
            {"../../etc/passwd": {"bytes": 10, "sha256": "0" * 64}}
        ),
    )
    assert_one_line(
        jcl("verify", h5.parent, "--sources", tiny_sample),
        "sources.files['../../etc/passwd']",
        "not a path under the Jacquard root",
    )
    _edit(manifest, lambda d: d["sources"]["files"].pop("../../etc/passwd"))
    _edit(
        manifest,
        lambda d: d["sources"]["metadata"].update(
            {"/etc/passwd": {"bytes": 10, "sha256": "0" * 64}}
        ),
    )
    assert_one_line(
        jcl("verify", h5.parent, "--sources", tiny_sample), "not a path under the Jacquard root"
    )
    # a 200 GB sparse file where the manifest records a small one: one line at once, not a 200 GB read
    manifest.write_text(original)
    sources = tmp_path / "sources"
    sources.mkdir()
    rel = sorted(json.loads(original)["sources"]["files"])[0]
    (sources / rel).parent.mkdir(parents=True)
    with open(sources / rel, "wb") as handle:
        handle.truncate(200 << 30)
    proc = jcl("verify", h5.parent, "--sources", sources, timeout=60)
    assert proc.returncode == 1
    assert (
        f"source {rel}: sha256/size differ from the manifest ({200 << 30} bytes, manifest"
        in proc.stdout
    )
    assert "metadata metadata.csv: missing under" in proc.stdout  # --sources without it fails


def test_missing_metadata_fails_verify_sources(tiny_build, tiny_sample, tmp_path):
    import shutil

    sources = tmp_path / "sources"
    shutil.copytree(tiny_sample, sources)
    (sources / "metadata.csv").unlink()
    proc = jcl("verify", tiny_build.h5_path.parent, "--sources", sources)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert f"MISMATCH metadata metadata.csv: missing under {sources}" in proc.stdout


MANIFEST_EDITS = {
    "arrays-list": (lambda d: d.update(arrays=[]), "arrays: expected an object, got list"),
    "selection-dict": (lambda d: d.update(selection={}), "selection: expected a list, got dict"),
    "selection-missing": (lambda d: d.pop("selection"), "selection: missing"),
    "outputs-record-list": (
        lambda d: d["outputs"].update({k: [1] for k in d["outputs"]}),
        "expected an object {bytes, sha256}, got list",
    ),
    "object-attrs-list": (
        lambda d: d["objects"]["/"].update(attrs=[]),
        "objects['/'].attrs: expected an object",
    ),
    "recipe-list": (lambda d: d.update(recipe=[]), "recipe: expected an object, got list"),
    "sources-files-list": (
        lambda d: d["sources"].update(files=[]),
        "sources.files: expected an object",
    ),
    "shape-strings": (
        lambda d: next(iter(d["arrays"].values())).update(shape="abc"),
        ".shape: expected a list",
    ),
}


@pytest.mark.parametrize("name", sorted(MANIFEST_EDITS))
def test_hand_edited_manifest_is_one_line(tiny_build, tmp_path, name):
    h5 = copy_build(tiny_build, tmp_path)
    change, needle = MANIFEST_EDITS[name]
    _edit(h5.with_name("manifest.json"), change)
    assert_one_line(jcl("verify", h5.parent), "manifest.json", needle)


def test_deeply_nested_manifest_is_one_line(tiny_build, tmp_path):
    h5 = copy_build(tiny_build, tmp_path)
    h5.with_name("manifest.json").write_text(
        '{"arrays": {}, "outputs": {}, "x": ' + "[" * 200000 + "]" * 200000 + "}"
    )
    assert_one_line(jcl("verify", h5.parent), "manifest.json", "nested too deeply")


def test_byte_flipped_metadata_is_one_line_or_a_mismatch(tiny_build, tmp_path):
    """Flip bytes in the file's metadata (object headers, B-trees, heaps: everything outside the
    chunks): verify reports a mismatch or one error line, never a traceback."""
    from click.testing import CliRunner
    from jacquard_cl_gen.cli import main

    h5 = copy_build(tiny_build, tmp_path)
    pristine = h5.read_bytes()
    chunks = set()
    with h5py.File(h5, "r") as handle:

        def collect(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.chunks:
                for i in range(obj.id.get_num_chunks()):
                    info = obj.id.get_chunk_info(i)
                    chunks.update(range(info.byte_offset, info.byte_offset + info.size))

        handle.visititems(collect)
    metadata = [i for i in range(0, len(pristine)) if i not in chunks]
    outcomes = set()
    for offset in metadata[:: max(1, len(metadata) // 24)][:24]:
        damaged = bytearray(pristine)
        damaged[offset] ^= 0xFF
        h5.write_bytes(bytes(damaged))
        result = CliRunner().invoke(main, ["verify", str(h5.parent)])
        assert result.exception is None or isinstance(result.exception, SystemExit), (
            offset,
            result.output,
        )
        assert result.exit_code in (0, 1, 2), (offset, result.output)
        if result.exit_code == 2:
            assert result.output.count("\n") == 1 and "error: " in result.output, (
                offset,
                result.output,
            )
        outcomes.add(result.exit_code)
    assert outcomes & {1, 2}, outcomes


def test_repacked_build_keeps_its_croissant(tiny_build, tmp_path):
    """The .h5 rewritten with equal arrays (a repack), croissant.json left as built: a note, not a
    mismatch blaming a tool version."""
    h5 = copy_build(tiny_build, tmp_path)
    repacked = h5.with_name("repacked.tmp")
    with h5py.File(h5, "r") as src, h5py.File(repacked, "w") as dst:
        for key, value in src.attrs.items():
            dst.attrs[key] = value
        for name in src:
            src.copy(src[name], dst, name=name)
    os.replace(repacked, h5)
    proc = jcl("verify", h5.parent)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "same arrays, file bytes differ" in proc.stdout
    assert "croissant.json: names" in proc.stdout and "rewritten since" in proc.stdout
    # an edited croissant.json still fails, and the line says what is true
    croissant = h5.with_name("croissant.json")
    croissant.write_text(croissant.read_text().replace('"name"', '"nome"', 1))
    proc = jcl("verify", h5.parent)
    assert proc.returncode == 1
    line = next(x for x in proc.stdout.splitlines() if "croissant.json" in x and "MISMATCH" in x)
    assert "it was edited after the build" in line and "another tool version" not in line


# -- values and members a build cannot hold, with a manifest that holds no per-sample statistics --


def _set(path, index, value):
    def change(h5):
        values = h5[path][()]
        values[index] = value
        h5[path][...] = values

    return change


def _add_payload(h5):
    h5["payload"] = np.arange(10)


def _add_task_group(h5):
    h5.copy(h5["tasks/T0"], "tasks/T99")


def _repeat_sample_id(h5):
    _set("tasks/T0/test/sample_id", 1, h5["tasks/T0/test/sample_id"][0])(h5)


def _sample_id_of_train(h5):
    _set("tasks/T0/test/sample_id", 0, h5["tasks/T0/train/sample_id"][0])(h5)


def _tiny_width_scale(h5):
    h5.attrs["width_scale"] = 1e-300


def _all_rows_to_one_sample(h5):
    offsets = h5["tasks/T0/test/grasp_offsets"][()]
    _set("tasks/T0/test/grasp_offsets", slice(1, None), offsets[-1])(h5)


def _graded_mask(h5):
    _set("tasks/T0/test/mask", (0, 0, slice(0, 4)), np.array([1, 77, 128, 254], np.uint8))(h5)


def _repeat_order(h5):
    orders = json.loads(h5.attrs["orders"])
    h5.attrs["orders"] = json.dumps(orders + [orders[0]])


#: name -> (edit, needle of the MISMATCH line; None: a valid build may hold it)
RESEALED = {
    "nan-depth": (_set("tasks/T0/test/depth", (2, 3, 3), np.nan), "test/depth[2] holds NaN"),
    "infinite-grasp": (_set("tasks/T3/val/grasps", (4, 2), -np.inf), "val/grasps[4] holds NaN"),
    "payload-dataset": (_add_payload, "/payload is in the file, which the layout does not have"),
    "extra-task-group": (_add_task_group, "/tasks/T99 is in the file"),
    "extra-attribute": (
        lambda h5: h5["tasks/T0/test/rgb"].attrs.create("note", 1),
        "/tasks/T0/test/rgb has attributes",
    ),
    "repeated-sample-id": (_repeat_sample_id, "is test[0] and test[1]; a scene is in one split"),
    "sample-id-in-two-splits": (_sample_id_of_train, "is train[0] and test[0]"),
    "width-scale-1e-300": (_tiny_width_scale, "'width_scale' is 1e-300; a build stores"),
    "every-row-to-one-sample": (_all_rows_to_one_sample, "gives sample 1 no grasp rows"),
    "graded-mask": (_graded_mask, None),
    "repeated-order": (_repeat_order, None),
}


def _resealed_copy(tiny_build, tmp_path, name):
    h5 = copy_build(tiny_build, tmp_path, name)
    with h5py.File(h5, "a") as handle:
        RESEALED[name][0](handle)
    reseal(h5, statistics=False)
    return h5


@pytest.mark.parametrize("name", sorted(RESEALED))
def test_values_and_members_a_build_cannot_hold_do_not_verify(tiny_build, tmp_path, name):
    """Issue 32, class 4: the manifest agrees (whole-array hashes only), so only the rules of
    ``buildfile`` can tell; what a build can hold still verifies and loads."""
    h5 = _resealed_copy(tiny_build, tmp_path, name)
    needle = RESEALED[name][1]
    proc = jcl("verify", h5.parent)
    assert "Traceback" not in proc.stderr, proc.stderr
    if needle is None:
        assert proc.returncode == 0 and proc.stdout.startswith("OK:"), proc.stdout + proc.stderr
        with data.load(h5.parent, "T0", "test") as split:
            assert len([split[n] for n in range(len(split))]) == len(split)
        return
    assert proc.returncode == 1, (proc.returncode, proc.stdout, proc.stderr)
    (line,) = [x for x in proc.stdout.splitlines() if x.startswith("MISMATCH")]
    assert line.startswith("MISMATCH not a valid build: ") and needle in line, proc.stdout
    # and the loaders refuse the same file in one line (the split that holds the edit)
    task, split = ("T3", "val") if name == "infinite-grasp" else ("T0", "test")
    with pytest.raises(LoadError, match="damaged|layout does not have") as caught:
        with data.load(h5.parent, task, split) as loaded:
            [loaded[n] for n in range(len(loaded))]
    assert "\n" not in str(caught.value)


def test_an_unprivileged_user_gets_the_same_verdict(tiny_build, request):
    prefix = unprivileged_prefix()
    root = Path(tempfile.mkdtemp(prefix="jcl-verify-"))  # not below pytest's root-only folder
    request.addfinalizer(lambda: shutil.rmtree(root, ignore_errors=True))
    for name in ("nan-depth", "payload-dataset", "graded-mask"):
        _resealed_copy(tiny_build, root, name)
    open_to_all(root)
    env = {**os.environ, "HOME": str(root)}
    bad = jcl("verify", root / "nan-depth", prefix=prefix, env=env)
    assert bad.returncode == 1 and "depth[2] holds NaN" in bad.stdout, bad.stdout + bad.stderr
    bad = jcl("verify", root / "payload-dataset", prefix=prefix, env=env)
    assert bad.returncode == 1 and "/payload is in the file" in bad.stdout, bad.stdout
    good = jcl("verify", root / "graded-mask", prefix=prefix, env=env)
    assert good.returncode == 0, good.stdout + good.stderr
