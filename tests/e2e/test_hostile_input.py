"""Hostile and careless input through the real CLI, in subprocesses with memory and time limits.

One test per class of input (issue 12: bounded recipes, values that do not survive float32,
special files, damaged builds, preview outputs, misleading messages). Each case must end in
one line ``jcl-gen: error: ...`` naming what and where, exit 2, within the limits, with
nothing half-written.
"""

import json
import os
import re
import shutil
import stat
import struct
import subprocess

import cv2
import h5py
import numpy as np
import pytest

from jacquard_cl_gen.errors import RecipeError
from jacquard_cl_gen.source import scan

from tests.conftest import RECIPES, ROOT
from tests.support.limited_cli import assert_one_line, corrupt_first_chunk, run_jcl

TINY = RECIPES / "tiny.yaml"
MEMORY = 3 << 30  # address space of each subprocess: a runaway allocation fails fast
TIMEOUT = 120  # seconds; a hang (a FIFO opened for reading) fails the test


def jcl(*args, file_size=None):
    """Run ``jcl-gen -q ARGS`` limited in memory, time (and file size); return the process."""
    return run_jcl(args, memory=MEMORY, timeout=TIMEOUT, file_size=file_size, cwd=ROOT)


def build_args(root, out, recipe=TINY):
    return [
        "build",
        recipe,
        "--jacquard-root",
        root,
        "--metadata",
        root / "metadata.csv",
        "--out",
        out,
        "--workers",
        "1",
    ]


def strict_json(path):
    """Parse JSON as strict parsers do: bare NaN / Infinity are errors."""

    def refuse(name):
        raise ValueError(f"{path}: non-standard JSON constant {name}")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


@pytest.fixture(scope="module")
def scene_id(tiny_build):
    selection = strict_json(tiny_build.manifest_path)["selection"]
    ids = sorted(s["sample_id"] for s in selection)
    return ids[len(ids) // 2]


@pytest.fixture
def root_copy(tiny_sample, tmp_path, scene_id):
    """The tiny sample hard-linked into a private root, and one selected scene of it to break.

    Files are replaced (unlink, then write), never written through, so the shared sample stays.
    """
    root = tmp_path / "jacquard"
    shutil.copytree(tiny_sample, root, copy_function=os.link)
    scene = next(s for s in scan(root) if s.sample_id == scene_id)
    return root, scene


def replace(path, data=None):
    path.unlink()
    if data is not None:
        path.write_bytes(data)
    return path


def fifo(path):
    os.mkfifo(path)


_DEVICES = {"/dev/zero": (1, 5), "/dev/urandom": (1, 9)}


def device(target):
    """A private character device node with the numbers of ``target`` (never the machine's own)."""

    def make(path):
        try:
            os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(*_DEVICES[target]))
        except PermissionError:
            pytest.skip("cannot create device nodes here")

    return make


def sparse(size):
    """A file of ``size`` bytes that takes no disk space."""

    def make(path):
        with open(path, "wb") as handle:
            handle.truncate(size)

    return make


def assert_nothing_written(out):
    assert not out.exists() or not any(out.iterdir()), sorted(out.iterdir())


# -- recipes: bounded work, plain YAML only, storable strings -------------------------------------


def _laughs(levels):
    text = 'lol0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'
    for i in range(1, levels + 1):
        text += f"lol{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]\n"
    return text


def _set_version(text, value):
    edited = re.sub(r"^version: .*$", f"version: {value}", text, count=1, flags=re.M)
    assert edited != text
    return edited


RECIPE_CASES = {
    # name: (edit of tiny.yaml, expected fragments of the error line)
    "billion-laughs-8": (lambda t: t + _laughs(8), ["expands to more than 100000 values"]),
    "recursive-alias": (lambda t: t + "extra: &r [1, *r]\n", ["extra[1]", "recursive YAML alias"]),
    "recursive-merge": (
        lambda t: t + "extra: &m {a: 1, b: {<<: *m}}\n",
        ["extra.b", "recursive YAML"],
    ),
    "python-tag": (
        lambda t: t.replace(
            "name: jacquard-cl-tiny", 'name: !!python/object/apply:os.system ["echo pwned"]'
        ),
        [":4: name: YAML tag '!!python/object/apply:os.system' is not allowed"],
    ),
    "custom-tag": (
        lambda t: _set_version(t, "!secret 2.0.0"),
        [":5: version: YAML tag '!secret' is not allowed"],
    ),
    "nul": (
        lambda t: t.replace("original Jacquard rendering", '"orig\\0inal"'),
        ["tasks[5].description: string holds a NUL character"],
    ),
    "surrogate": (
        lambda t: t.replace("original Jacquard rendering", '"orig\\ud800inal"'),
        ["tasks[5].description: string holds a lone surrogate \\ud800"],
    ),
    "nul-key": (lambda t: t + '"ke\\0y": 1\n', ["key holds a NUL character"]),
    "deep-nesting": (
        lambda t: t + "extra: " + "[" * 5000 + "]" * 5000 + "\n",
        ["malformed YAML: nested more than 64 levels deep"],
    ),
    "huge-int": (
        lambda t: t.replace("image_size: 64", "image_size: 1" + "0" * 5000),
        ["image_size: cannot read '1000", "as int"],
    ),
    "bad-date": (
        lambda t: _set_version(t, "2001-02-30"),
        [":5: version: cannot read '2001-02-30' as timestamp"],
    ),
}


@pytest.mark.parametrize("case", sorted(RECIPE_CASES))
def test_recipes_are_bounded_plain_yaml(case, tiny_sample, tmp_path):
    edit, needles = RECIPE_CASES[case]
    recipe = tmp_path / f"{case}.yaml"
    recipe.write_text(edit(TINY.read_text()), encoding="utf-8")
    out = tmp_path / "out"
    proc = jcl(*build_args(tiny_sample, out, recipe))
    assert_one_line(proc, f"{recipe}:", *needles)
    assert "pwned" not in proc.stdout + proc.stderr
    assert_nothing_written(out)


def test_recipe_aliases_within_the_bound_still_work(tmp_path):
    from jacquard_cl_gen.recipe import parse_recipe

    text = TINY.read_text() + _laughs(3)  # 9**4 = 6561 values: allowed (then an unknown key)
    with pytest.raises(RecipeError, match="unknown key 'lol0'"):
        parse_recipe(text)


# -- source values that do not survive float32 storage ---------------------------------------------


@pytest.mark.parametrize(
    "line, needle",
    [
        (
            "500;500;0;1e308;20",
            "opening 1e+308 pixels is more than twice the 1024-pixel image side",
        ),
        ("500;500;1e300;50;20", "theta must be within +-360 degrees, got 1e+300"),
        ("500;500;0;50;1e-300", "jaw 1e-300 pixels is too small to store"),
        ("500;500;0;3.5e38;20", "opening 3.5e+38 pixels is more than twice"),
    ],
)
def test_grasp_values_are_checked_for_storage(root_copy, tmp_path, line, needle):
    root, scene = root_copy
    lines = scene.grasps.read_text().splitlines()
    replace(scene.grasps, ("\n".join(lines) + "\n" + line + "\n").encode())
    out = tmp_path / "out"
    assert_one_line(jcl(*build_args(root, out)), f"{scene.grasps}:{len(lines) + 1}:", needle)
    assert_nothing_written(out)


def test_non_finite_perfect_depth_is_an_error(root_copy, tmp_path):
    root, scene = root_copy
    depth = cv2.imread(str(scene.perfect_depth), cv2.IMREAD_UNCHANGED)
    depth[5, 7], depth[9, 3], depth[700, 2] = np.nan, np.inf, -np.inf
    replace(scene.perfect_depth)
    cv2.imwrite(str(scene.perfect_depth), depth)
    out = tmp_path / "out"
    assert_one_line(
        jcl(*build_args(root, out)),
        scene.perfect_depth,
        "3 NaN/inf pixel(s), first at x=7, y=5",
        "perfect depth has no holes",
    )
    assert_nothing_written(out)


def test_non_finite_stereo_depth_is_stored_as_invalid_zero(root_copy, tmp_path):
    root, scene = root_copy
    depth = cv2.imread(str(scene.stereo_depth), cv2.IMREAD_UNCHANGED)
    depth[:512, :512] = np.nan  # a whole output-size block, whatever S is
    depth[600:, 600:] = np.inf
    replace(scene.stereo_depth)
    cv2.imwrite(str(scene.stereo_depth), depth)
    recipe = tmp_path / "stereo.yaml"
    recipe.write_text(TINY.read_text().replace("depth: perfect", "depth: stereo"))
    out = tmp_path / "out"
    proc = jcl(*build_args(root, out, recipe))
    assert proc.returncode == 0, proc.stderr[-2000:]
    manifest = strict_json(out / "manifest.json")  # strict JSON: no bare NaN / Infinity
    h5 = next(out.glob("*.h5"))
    with h5py.File(h5, "r") as handle:
        for split in ("train", "val", "test"):
            group = handle[f"tasks/T5/{split}"]
            ids = [s.decode() for s in group["sample_id"][()]]
            if scene.sample_id in ids:
                stored = group["depth"][ids.index(scene.sample_id)]
                break
    assert np.isfinite(stored).all()
    s = stored.shape[0]
    assert (stored[: s // 2 - 1, : s // 2 - 1] == 0).all() and (
        stored[-(s // 3) :, -(s // 3) :] == 0
    ).all()
    assert manifest["recipe"]


def test_every_json_we_write_is_strict(tiny_build):
    for path in tiny_build.h5_path.parent.glob("*.json"):
        strict_json(path)


# -- special files and sizes -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "kind, make, needle",
    [
        ("rgb", fifo, "RGB image is a FIFO (named pipe), not a regular file"),
        ("grasps", fifo, "grasps file is a FIFO (named pipe), not a regular file"),
        ("grasps", device("/dev/zero"), "grasps file is a character device, not a regular file"),
        ("mask", device("/dev/urandom"), "mask is a character device"),
        (
            "grasps",
            sparse(17 << 20),
            "grasps file is 17.0 MiB, over the 16.0 MiB limit for a grasps file",
        ),
        ("perfect_depth", sparse(65 << 20), "depth image is 65.0 MiB, over the 64.0 MiB limit"),
    ],
)
def test_only_regular_files_within_limits_are_read(root_copy, tmp_path, kind, make, needle):
    root, scene = root_copy
    path = replace(getattr(scene, kind))
    make(path)
    out = tmp_path / "out"
    assert_one_line(jcl(*build_args(root, out)), path, needle)
    assert_nothing_written(out)


def _declare_size(data: bytes, side: int) -> bytes:
    """A PNG or TIFF whose header declares ``side`` x ``side`` pixels (the rest unchanged)."""
    data = bytearray(data)
    if data[:4] == b"\x89PNG":
        data[16:24] = side.to_bytes(4, "big") * 2  # IHDR width, height (the CRC no longer matches)
        return bytes(data)
    order = "little" if data[:2] == b"II" else "big"
    first = int.from_bytes(data[4:8], order)
    for entry in range(
        first + 2, first + 2 + 12 * int.from_bytes(data[first : first + 2], order), 12
    ):
        tag, kind = (
            int.from_bytes(data[entry : entry + 2], order),
            int.from_bytes(data[entry + 2 : entry + 4], order),
        )
        if tag in (256, 257):  # ImageWidth, ImageLength
            width = 2 if kind == 3 else 4
            data[entry + 8 : entry + 8 + width] = side.to_bytes(width, order)
    return bytes(data)


@pytest.mark.parametrize("kind", ["rgb", "perfect_depth"])
def test_image_declaring_a_huge_size_is_refused_before_decoding(root_copy, tmp_path, kind):
    root, scene = root_copy
    path = getattr(scene, kind)
    replace(path, _declare_size(path.read_bytes(), 60000))  # 3.6 G pixels if decoded
    out = tmp_path / "out"
    assert_one_line(jcl(*build_args(root, out)), path, "image is 60000x60000, expected 1024x1024")


@pytest.mark.parametrize("what", ["folder", "fifo", "device", "missing"])
def test_background_image_says_what_the_path_is(tiny_sample, tmp_path, what):
    image = tmp_path / "cloth.png"
    if what == "folder":
        image.mkdir()
    elif what == "fifo":
        os.mkfifo(image)
    elif what == "device":
        device("/dev/zero")(image)
    text = TINY.read_text().replace(
        "background: {family: plain, color: [46, 44, 54], vignette: 0.45}",
        "background: {image: cloth.png}",
    )
    recipe = tmp_path / "bg.yaml"
    recipe.write_text(text)
    expected = {
        "folder": "background image is a folder, not a regular file",
        "fifo": "background image is a FIFO (named pipe), not a regular file",
        "device": "background image is a character device, not a regular file",
        "missing": "background image not found",
    }[what]
    out = tmp_path / "out"
    assert_one_line(
        jcl(*build_args(tiny_sample, out, recipe)), "tasks[8].background.image:", image, expected
    )


def test_recipe_and_metadata_must_be_regular_files(tiny_sample, tmp_path):
    fifo = tmp_path / "recipe.yaml"
    os.mkfifo(fifo)
    out = tmp_path / "out"
    assert_one_line(jcl(*build_args(tiny_sample, out, fifo)), fifo, "recipe is a FIFO (named pipe)")
    metadata = tmp_path / "metadata.csv"
    os.mkfifo(metadata)
    args = build_args(tiny_sample, out)
    args[args.index("--metadata") + 1] = metadata
    assert_one_line(jcl(*args), metadata, "metadata is a FIFO (named pipe)")


# -- misleading messages about the metadata ----------------------------------------------------------


def test_metadata_without_objects_names_the_file(tiny_sample, tmp_path):
    header = tmp_path / "header.csv"
    header.write_text((tiny_sample / "metadata.csv").read_text().splitlines()[0] + "\n")
    plain = tmp_path / "plain.csv"
    plain.write_text("object_id,category\n")
    other = tmp_path / "other.csv"
    other.write_text("object_id,category\nabc0123,Airplane\n")
    out = tmp_path / "out"
    for path, needle in (
        (header, "metadata has a header but no rows"),
        (plain, "metadata has a header but no rows"),
        (other, "the metadata lists none of them"),
    ):
        args = build_args(tiny_sample, out)
        args[args.index("--metadata") + 1] = path
        assert_one_line(jcl(*args), f"{path}:", needle)
    assert_nothing_written(out)


# -- damaged builds read by info and preview --------------------------------------------------------


def _damage_missing_task(handle):
    del handle["tasks/T3"]


def _damage_missing_dataset(handle):
    del handle["tasks/T7/test/rgb"]


def _damage_missing_labels(handle):
    del handle["tasks/T0/test/label"]


def _damage_task_ids(handle):
    handle["tasks"].attrs["task_ids"] = "not json ["


def _damage_shape(handle):
    del handle["tasks/T2/val/depth"]
    handle["tasks/T2/val/depth"] = np.zeros(3, np.float32)


def _damage_image_size(handle):
    handle.attrs["image_size"] = "abc"


DAMAGES = {
    "missing-task": (_damage_missing_task, "/tasks/T3 missing"),
    "wrong-shape": (_damage_shape, "/tasks/T2/val/depth has shape (3,), expected (n, 64, 64)"),
    "image-size": (_damage_image_size, "root attribute 'image_size' is 'abc'"),
    "missing-dataset": (_damage_missing_dataset, "/tasks/T7/test/rgb missing"),
    "missing-labels": (_damage_missing_labels, "/tasks/T0/test/label missing"),
    "bad-task-ids": (_damage_task_ids, "attribute 'task_ids' is not a JSON list"),
}


@pytest.mark.parametrize("damage", sorted(DAMAGES))
def test_damaged_build_is_one_line_in_info_and_preview(tiny_build, tmp_path, damage):
    change, needle = DAMAGES[damage]
    build = tmp_path / "build"
    shutil.copytree(tiny_build.h5_path.parent, build)
    h5 = build / tiny_build.h5_path.name
    with h5py.File(h5, "a") as handle:
        change(handle)
    assert_one_line(jcl("info", build), h5, needle, "jcl-gen verify")
    sheet = tmp_path / "sheet.png"
    assert_one_line(jcl("preview", build, "-o", sheet), h5, needle)
    assert not list(tmp_path.glob("*sheet*"))


def test_corrupt_chunk_is_one_line_in_preview_and_load(tiny_build, tmp_path):
    build = tmp_path / "build"
    shutil.copytree(tiny_build.h5_path.parent, build)
    h5 = build / tiny_build.h5_path.name
    corrupt_first_chunk(h5, "tasks/T0/test/rgb")
    sheet = tmp_path / "sheet.png"
    assert_one_line(
        jcl("preview", build, "-o", sheet),
        h5,
        "cannot read /tasks/T0/test/rgb at 0",
        "corrupt chunk?",
    )
    assert not list(tmp_path.glob("*sheet*"))
    from jacquard_cl_gen.data import LoadError, load

    with load(build, "T0", "test") as split, pytest.raises(LoadError, match=r"rgb\[0\].*damaged"):
        split[0]


# -- preview: bounded size, full disk, the format the suffix says -----------------------------------


def test_preview_tile_is_bounded(tiny_build, tmp_path):
    sheet = tmp_path / "sheet.png"
    assert_one_line(
        jcl("preview", tiny_build.h5_path, "-o", sheet, "--tile", 100000),
        "--tile 100000",
        "M-pixel limit",
    )
    assert_one_line(
        jcl("preview", tiny_build.h5_path, "-o", sheet, "--tile", 4000, "--scenes", 8),
        "--tile 4000 with 8 scenes",
    )
    assert not list(tmp_path.iterdir())


def test_preview_on_a_full_disk_leaves_nothing(tiny_build, tmp_path):
    sheet = tmp_path / "sheet.png"
    proc = jcl("preview", tiny_build.h5_path, "-o", sheet, file_size=4096)
    assert_one_line(proc, sheet, "cannot write the sheet (File too large)")
    assert not list(tmp_path.iterdir())
    sheet.write_bytes(b"an older sheet")  # an existing sheet survives a failed write
    jcl("preview", tiny_build.h5_path, "-o", sheet, file_size=4096)
    assert sheet.read_bytes() == b"an older sheet" and [p.name for p in tmp_path.iterdir()] == [
        "sheet.png"
    ]


@pytest.mark.parametrize(
    "name, magic",
    [
        ("sheet.jpg", b"\xff\xd8\xff"),
        ("sheet.JPEG", b"\xff\xd8\xff"),
        ("sheet.png", b"\x89PNG"),
        ("sheet.bmp", b"BM"),
    ],
)
def test_preview_writes_the_format_its_suffix_says(tiny_build, tmp_path, name, magic):
    proc = jcl("preview", tiny_build.h5_path, "-o", tmp_path / name, "--scenes", 2)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / name).read_bytes().startswith(magic)
    assert cv2.imread(str(tmp_path / name)) is not None


@pytest.mark.parametrize("name", ["sheet.xyz", "sheet"])
def test_preview_refuses_unknown_suffixes(tiny_build, tmp_path, name):
    assert_one_line(
        jcl("preview", tiny_build.h5_path, "-o", tmp_path / name), "unknown image suffix"
    )
    assert not list(tmp_path.iterdir())


# -- loader indices and the verify hint ----------------------------------------------------------------


def test_negative_indices_follow_python_and_errors_give_the_index(tiny_build):
    from jacquard_cl_gen.data import load

    with load(tiny_build.h5_path, "T0", "test") as split:
        n = len(split)
        assert split[-1].sample_id == split.sample_ids[n - 1]
        assert split[-n].sample_id == split.sample_ids[0]
        assert split[np.int64(-2)].sample_id == split.sample_ids[n - 2]
        with pytest.raises(IndexError, match=rf"sample -{n + 1} out of range .*\({n} samples"):
            split[-(n + 1)]
        with pytest.raises(IndexError, match=rf"sample {n} out of range"):
            split[n]
        with pytest.raises(TypeError):
            split[1.5]


def test_null_hash_in_the_manifest_is_named_as_such(tiny_build, tmp_path):
    build = tmp_path / "build"
    shutil.copytree(tiny_build.h5_path.parent, build)
    manifest = strict_json(build / "manifest.json")
    key = next(k for k in sorted(manifest["arrays"]) if k.endswith("/rgb"))
    manifest["arrays"][key]["sha256"] = None
    (build / "manifest.json").write_text(json.dumps(manifest))
    proc = jcl("verify", build)
    assert proc.returncode != 0
    line = next(ln for ln in (proc.stdout + proc.stderr).splitlines() if key in ln)
    assert "records no valid sha256" in line and "grasp_offsets" not in line


def test_sample_on_a_full_disk_leaves_nothing(tmp_path):
    out = tmp_path / "sample"
    proc = jcl("sample", out, "--scale", "tiny", "--workers", 1, file_size=64 << 10)
    assert_one_line(proc, f"{out}: cannot write the sample", "File too large")
    assert not list(tmp_path.iterdir())


def test_undecodable_names_and_deep_json_in_the_sources(tiny_sample, tmp_path):
    from jacquard_cl_gen.errors import JacquardWarning, SourceError
    from jacquard_cl_gen.source import read_object_labels

    root = tmp_path / "jacquard"
    shutil.copytree(tiny_sample / "Jacquard_Dataset_0", root / "part", copy_function=os.link)
    good = sorted(p for p in (root / "part").iterdir() if p.is_dir())[0]
    bad = os.path.join(os.fsencode(root / "part"), b"\xff" + os.fsencode(good.name)[1:])
    os.mkdir(bad)
    for path in good.glob("0_*"):
        name = os.fsencode(path.name).replace(os.fsencode(good.name), os.path.basename(bad))
        os.link(path, os.path.join(bad, name))
    with pytest.warns(
        JacquardWarning, match=r"ignored 5 file\(s\) whose path is not valid UTF-8.*\\xff"
    ):
        scenes = scan(root)
    assert (
        all(s.sample_id.encode("utf-8") for s in scenes) and len({s.object_id for s in scenes}) >= 1
    )
    core = tmp_path / "core"
    core.mkdir()
    (core / "taxonomy.json").write_text("[" * 100000 + "]" * 100000)
    (core / "all.csv").write_text(
        "id,synsetId,subSynsetId,modelId,split\n1,02691156,02691156,abc,train\n"
    )
    with pytest.raises(SourceError, match="taxonomy.json: JSON nested too deep"):
        read_object_labels(core)


@pytest.fixture
def full_disk(tmp_path):
    """A 64 kB tmpfs (a real ENOSPC, not RLIMIT_FSIZE's EFBIG); skipped where mounting is not allowed."""
    mount = tmp_path / "full"
    mount.mkdir()
    if (
        not shutil.which("mount")
        or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)], capture_output=True
        ).returncode
        != 0
    ):
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], capture_output=True)


def test_full_tmpfs_preview_and_sample_leave_nothing(tiny_build, full_disk):
    assert_one_line(
        jcl("preview", tiny_build.h5_path, "-o", full_disk / "sheet.png"),
        "cannot write the sheet (No space left on device)",
    )
    assert_one_line(
        jcl("sample", full_disk / "sample", "--scale", "tiny", "--workers", 1),
        "cannot write the sample",
        "No space left on device",
    )
    assert not list(full_disk.iterdir())


# -- image headers: the real format, every header variant, bounded sizes (issue 25, class 6) --------


def _bigtiff(width, height) -> bytes:
    """A BigTIFF header declaring ``width`` x ``height`` (LONG8 values), padded to 4 kB."""
    entries = [(256, 16, 1, width), (257, 16, 1, height)]
    ifd = struct.pack("<Q", len(entries)) + b"".join(struct.pack("<HHQQ", *e) for e in entries)
    return (b"II+\x00" + struct.pack("<HHQ", 8, 0, 16) + ifd + struct.pack("<Q", 0)).ljust(
        4096, b"\x00"
    )


def _tiff_with_repeated_size_tags(width, height) -> bytes:
    """A classic TIFF whose width and length tags appear twice: 1024 first, then ``width``/``height``."""
    entries = [(256, 3, 1, 1024), (257, 3, 1, 1024), (256, 4, 1, width), (257, 4, 1, height)]
    ifd = struct.pack("<H", len(entries)) + b"".join(struct.pack("<HHII", *e) for e in entries)
    return (b"II*\x00" + struct.pack("<I", 8) + ifd + struct.pack("<I", 0)).ljust(4096, b"\x00")


def _jpeg(side) -> bytes:
    ok, data = cv2.imencode(".jpg", np.zeros((16, 16, 3), np.uint8))
    data = bytearray(data.tobytes())
    at = 2
    while data[at + 1] not in (0xC0, 0xC2):  # to the frame header, then its height and width
        at += 2 + int.from_bytes(data[at + 2 : at + 4], "big")
    data[at + 5 : at + 9] = side.to_bytes(2, "big") * 2
    return bytes(data)


@pytest.mark.parametrize(
    "kind, make, needle",
    [
        (
            "perfect_depth",
            lambda: _bigtiff(29696, 29696),
            "image is 29696x29696, expected 1024x1024",
        ),
        (
            "perfect_depth",
            lambda: _tiff_with_repeated_size_tags(29696, 29696),
            "image is 29696x29696",
        ),
        (
            "rgb",
            lambda: _jpeg(20000),
            "RGB image is a JPEG file (by its first bytes), expected PNG",
        ),
        (
            "mask",
            lambda: b"GIF89a" + bytes(64),
            "mask is a GIF file (by its first bytes), expected PNG",
        ),
        ("rgb", lambda: b"\x89PNG\r\n\x1a\n" + bytes(4), "header gives no image size"),
    ],
)
def test_image_headers_are_read_in_every_variant_before_decoding(
    root_copy, tmp_path, kind, make, needle
):
    root, scene = root_copy
    path = replace(getattr(scene, kind), make())
    out = tmp_path / "out"
    proc = run_jcl(build_args(root, out), memory=1 << 30, timeout=60, cwd=ROOT)
    assert_one_line(proc, path, needle)
    assert_nothing_written(out)


def _background_recipe(tmp_path, image_bytes, fit="cover"):
    (tmp_path / "cloth.png").write_bytes(image_bytes)
    text = TINY.read_text().replace(
        "background: {family: plain, color: [46, 44, 54], vignette: 0.45}",
        f"background: {{image: cloth.png, fit: {fit}}}",
    )
    recipe = tmp_path / "bg.yaml"
    recipe.write_text(text)
    return recipe


@pytest.mark.parametrize(
    "make, needle",
    [
        (
            lambda: _declare_size(
                cv2.imencode(".png", np.zeros((8, 8, 3), np.uint8))[1].tobytes(), 30000
            ),
            "declares 30000x30000 pixels, over the limit",
        ),
        (
            lambda: cv2.imencode(".png", np.zeros((20000, 1, 3), np.uint8))[1].tobytes(),
            "is 1x20000 pixels, longer than 16:1",
        ),
        (lambda: _bigtiff(40000, 40000), "declares 40000x40000 pixels"),
        (lambda: _jpeg(30000), "declares 30000x30000 pixels"),
        (lambda: b"GIF89a" + bytes(64), "background image is a GIF file"),
    ],
)
def test_background_image_header_is_bounded_before_decoding(tiny_sample, tmp_path, make, needle):
    recipe = _background_recipe(tmp_path, make())
    out = tmp_path / "out"
    proc = run_jcl(build_args(tiny_sample, out, recipe), memory=1 << 30, timeout=60, cwd=ROOT)
    assert_one_line(proc, "tasks[8].background.image:", needle)
    assert not out.exists()


# -- one clean line instead of tracebacks and library noise (issue 25, class 8) ----------------------


def test_click_usage_errors_are_one_line():
    for args, needle in (
        (["score"], "Missing argument"),
        (["build", "--no-such-option"], "No such option"),
        (["nonsense"], "No such command"),
        (["preview", "x", "--scenes", "0"], "--scenes"),
    ):
        assert_one_line(jcl(*args), needle, "--help")


def test_a_corrupt_png_is_our_line_only_no_decoder_noise(root_copy, tmp_path):
    root, scene = root_copy
    data = bytearray(scene.rgb.read_bytes())
    data[len(data) // 2 : len(data) // 2 + 64] = bytes(64)  # inside IDAT: libpng's CRC / zlib error
    replace(scene.rgb, bytes(data))
    out = tmp_path / "out"
    line = assert_one_line(jcl(*build_args(root, out)), scene.rgb, "cannot decode RGB image")
    assert "libpng" not in line and "[ERROR" not in line


@pytest.mark.parametrize(
    "what, needle",
    [
        ("loop", "it is a symbolic link loop"),
        ("folder", "RGB image is a folder, not a regular file"),
        ("dangling", "it is a symbolic link to a missing file"),
    ],
)
def test_rgb_png_that_is_a_link_loop_or_a_folder_says_so(root_copy, tmp_path, what, needle):
    root, scene = root_copy
    path = replace(scene.rgb)
    if what == "loop":
        path.symlink_to(path.name)
    elif what == "folder":
        path.mkdir()
    else:
        path.symlink_to(tmp_path / "gone.png")
    out = tmp_path / "out"
    line = assert_one_line(jcl(*build_args(root, out)), path, needle)
    assert "no RGB.png" not in line


def test_scene_names_with_a_newline_are_one_clean_warning_line(root_copy, tmp_path):
    root, scene = root_copy
    odd = root / "odd\nname"
    odd.mkdir()
    for source in scene.files().values():
        suffix = source.name.split("_", 2)[2]
        shutil.copyfile(source, odd / f"0_odd\nname_{suffix}")
    out = tmp_path / "out"
    proc = jcl(*build_args(root, out))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("jcl-gen: warning: "), proc.stderr
    assert "control character" in lines[0] and "odd\\nname" in lines[0]
    assert ".py:" not in proc.stderr


def test_report_on_deeply_nested_json_is_one_line(tmp_path):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 200000 + "]" * 200000)
    assert_one_line(jcl("report", deep, "-o", tmp_path / "report"), deep, "nested too deeply")
    assert not (tmp_path / "report").exists()
