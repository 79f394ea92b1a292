"""The synthetic Jacquard generator, checked through the real reader on the files it writes."""

import csv
import hashlib
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from jacquard_cl_gen.cli import main
from jacquard_cl_gen.errors import BuildError
from jacquard_cl_gen.grasp import rectangles
from jacquard_cl_gen.sample import catalog, generate_sample, write_sample
from jacquard_cl_gen.sample import generate
from jacquard_cl_gen.sample import scene as scene_module
from jacquard_cl_gen.source import (
    PAPER_CATEGORIES,
    load_scene,
    read_grasps,
    read_object_labels,
    resolve_categories,
    scan,
)

SUFFIXES = ("RGB.png", "perfect_depth.tiff", "stereo_depth.tiff", "mask.png", "grasps.txt")
COLUMNS = [
    "fullId",
    "category",
    "wnsynset",
    "wnlemmas",
    "up",
    "front",
    "unit",
    "aligned.dims",
    "isContainerLike",
    "surfaceVolume",
    "solidVolume",
    "supportSurfaceArea",
    "weight",
    "staticFrictionForce",
    "name",
    "tags",
]


def tree_digest(root: Path) -> dict:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def metadata(root: Path) -> list:
    with open(root / "metadata.csv", newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        assert reader.fieldnames == COLUMNS
        return list(reader)


def categories_by_object(root: Path) -> dict:
    """object id -> generator category key, from the synsets of metadata.csv."""
    by_synset = {c.synset: c.key for c in catalog.CATEGORIES}
    return {row["fullId"][4:]: by_synset.get(row["wnsynset"]) for row in metadata(root)}


@pytest.fixture(scope="module")
def scenes(tiny_sample):
    return scan(tiny_sample)


@pytest.fixture(scope="module")
def loaded(scenes):
    """Every scene of the tiny sample decoded by the reader: (scene, SceneData perfect, stereo depth)."""
    out = []
    for scene in scenes:
        data = load_scene(scene, depth="perfect")
        stereo = load_scene(scene, depth="stereo").depth
        out.append((scene, data, stereo))
    return out


def test_layout_and_names(tiny_sample):
    parts = sorted(p.name for p in tiny_sample.iterdir() if p.is_dir())
    assert len(parts) >= 2 and all(re.fullmatch(r"Jacquard_Dataset_\d+", p) for p in parts)
    assert sorted(p.name for p in tiny_sample.iterdir() if p.is_file()) == [
        ".jcl-sample",
        "metadata.csv",
    ]
    ids = []
    for part in parts:
        for folder in (tiny_sample / part).iterdir():
            object_id = folder.name
            ids.append(object_id)
            assert re.fullmatch(r"[0-9a-f]{31,32}", object_id)
            expected = {f"{s}_{object_id}_{suffix}" for s in range(5) for suffix in SUFFIXES}
            assert {p.name for p in folder.iterdir()} == expected
    lengths = {len(i) for i in ids}
    assert lengths == {31, 32}, "some ids must have a dropped leading zero (31 characters)"
    assert len(ids) == len(set(ids)) == 5 * 2 + 2
    # no temporary folder left beside the output
    assert [p.name for p in tiny_sample.parent.iterdir()] == [tiny_sample.name]


def test_metadata_columns_and_labels(tiny_sample, scenes):
    rows = metadata(tiny_sample)
    assert all(row["fullId"].startswith("wss.") for row in rows)
    folder_ids = {s.object_id for s in scenes}
    meta_ids = {row["fullId"][4:] for row in rows}
    assert folder_ids < meta_ids, "metadata must also list models without an image folder"
    for row in rows:
        if row["wnsynset"]:
            assert re.fullmatch(r"n\d+", row["wnsynset"])
        for label in filter(None, row["category"].split(",")):
            assert re.fullmatch(r"_?[A-Z][A-Za-z]*", label), label
    labels = [row["category"] for row in rows]
    assert "" in labels and any(",_" in c or c.startswith("_") for c in labels)
    assert any("Lamp,DeskLamp" in c or "DeskLamp,Lamp" in c for c in labels)


def test_reader_assigns_five_categories_and_leaves_out_distractors(tiny_sample, scenes):
    object_labels = read_object_labels(tiny_sample / "metadata.csv")
    ids = sorted({s.object_id for s in scenes})
    assignment = resolve_categories(PAPER_CATEGORIES, object_labels, ids)
    assert not assignment.ambiguous and not assignment.unlabelled
    per_label = np.bincount(
        [assignment.label[s.object_id] for s in scenes if s.object_id in assignment.label],
        minlength=5,
    )
    assert per_label.tolist() == [10] * 5  # recipes/tiny.yaml picks 8 of each
    kinds = categories_by_object(tiny_sample)
    left_out = {i for i in ids if i not in assignment.label}
    assert {kinds[i] for i in left_out} == {"mug", "bottle"}


def test_images_dtypes_and_tiff_encodings(tiny_sample, loaded):
    compressions = set()
    for scene, data, stereo in loaded:
        assert data.rgb.shape == (1024, 1024, 3) and data.rgb.dtype == np.uint8
        assert data.depth.dtype == np.float32 and stereo.dtype == np.float32
        assert set(np.unique(data.mask).tolist()) == {0, 255}
        assert data.depth.min() > 0.5 and data.depth.max() < 1.0  # metres, no holes
        assert (stereo == 0).any(), "stereo depth has invalid pixels"
        valid = stereo > 0
        assert np.abs(stereo[valid] - data.depth[valid]).mean() < 0.005
        for path in (scene.perfect_depth, scene.stereo_depth):
            with Image.open(path) as image:
                compressions.add(image.info.get("compression"))
    assert compressions == {"raw", "tiff_adobe_deflate"}


def test_every_file_kind_reads_with_independent_readers(tiny_sample, loaded):
    """tifffile (no imagecodecs) and Pillow read every image as the project's reader does."""
    import tifffile

    for scene, data, stereo in loaded:
        for path, expected in ((scene.perfect_depth, data.depth), (scene.stereo_depth, stereo)):
            with tifffile.TiffFile(path) as tiff:
                page = tiff.pages[0]
                assert int(page.compression) in (1, 8) and int(page.predictor) == 1, path
                np.testing.assert_array_equal(page.asarray(), expected, err_msg=str(path))
            with Image.open(path) as image:
                assert image.mode == "F"
                np.testing.assert_array_equal(np.asarray(image), expected)
        with Image.open(scene.rgb) as image:
            assert image.mode == "RGB"
            np.testing.assert_array_equal(np.asarray(image), data.rgb)
        with Image.open(scene.mask) as image:
            assert image.mode == "L"
            np.testing.assert_array_equal(np.asarray(image), data.mask)
        lines = Path(scene.grasps).read_text(encoding="ascii").splitlines()
        rows = np.array([[float(v) for v in line.split(";")] for line in lines])
        np.testing.assert_array_equal(rows, read_grasps(scene.grasps))
    assert len(metadata(tiny_sample)) > 0


def test_mask_matches_rendered_object(loaded):
    for scene, data, _ in loaded:
        table_depth = np.median(data.depth[data.mask == 0])
        assert (data.depth[data.mask == 0] == table_depth).all(), (
            "the table is a plane facing the camera"
        )
        # every object pixel (and only those) is closer than the table
        np.testing.assert_array_equal(
            data.mask == 255, data.depth < table_depth, err_msg=scene.sample_id
        )
        # the colour changes across the mask outline: the mask follows the drawn object
        mask = data.mask == 255
        kernel = np.ones((3, 3), np.uint8)
        inner = mask & ~cv2.erode(mask.astype(np.uint8), kernel).astype(bool)
        rgb = data.rgb.astype(np.int32)
        ys, xs = np.nonzero(inner)
        contrast = []
        for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            ny, nx = np.clip(ys + dy, 0, 1023), np.clip(xs + dx, 0, 1023)
            outside = ~mask[ny, nx]
            contrast.append(
                np.abs(rgb[ys[outside], xs[outside]] - rgb[ny[outside], nx[outside]]).sum(axis=1)
            )
        assert np.median(np.concatenate(contrast)) > 40, scene.sample_id


def _tips(rows):
    u, _ = rectangles.axes(rows)
    half = (rows[:, rectangles.OPENING] / 2)[:, None] * u
    centre = rows[:, [rectangles.X, rectangles.Y]]
    return centre - half, centre + half


def _at(image, points):
    c = np.clip(np.floor(points[:, 0]).astype(int), 0, 1023)
    r = np.clip(np.floor(points[:, 1]).astype(int), 0, 1023)
    return image[r, c]


def test_grasps_lie_on_the_object_and_span_it(tiny_sample, loaded):
    kinds = categories_by_object(tiny_sample)
    for scene, data, _ in loaded:
        rows = data.grasps
        assert 20 <= len(rows) <= 500, scene.sample_id
        assert (rows[:, rectangles.OPENING] > 0).all() and (rows[:, rectangles.JAW] > 0).all()
        assert ((rows[:, rectangles.THETA] >= -90) & (rows[:, rectangles.THETA] < 90)).all()
        centres = rows[:, [rectangles.X, rectangles.Y]]
        assert (_at(data.mask, centres) == 255).all(), scene.sample_id
        # both jaw tips reach lower ground (farther from the camera) than the grasped point
        centre_depth = _at(data.depth, centres)
        for tip in _tips(rows):
            assert (_at(data.depth, tip) >= centre_depth + 0.001).all(), scene.sample_id
            if kinds[scene.object_id] in ("pencil", "soda_can", "bottle"):
                # convex parts: the opening spans the whole part, the jaws close from the table
                assert (_at(data.mask, tip) == 0).all(), scene.sample_id


def test_grasp_lines_repeat_with_jaw_sizes(loaded):
    for _scene, data, _ in loaded:
        rows = data.grasps
        key = rows[:, :4]
        starts = np.ones(len(rows), bool)
        starts[1:] = (key[1:] != key[:-1]).any(axis=1)
        assert (~starts).any(), "some grasps repeat with other jaw sizes"
        first_jaws = rows[starts, rectangles.JAW]
        assert np.unique(first_jaws).size == 1, "the first line of a run has the default jaw"
        repeats = rows[~starts]
        assert (repeats[:, rectangles.JAW] != first_jaws[0]).all()
        # runs are contiguous: a (x, y, theta, opening) never comes back later
        assert len(np.unique(key[starts], axis=0)) == starts.sum()


def test_file_text_format(scenes):
    text = scenes[0].grasps.read_text()
    assert text.endswith("\n") and "\r" not in text
    first = text.splitlines()[0]
    assert re.fullmatch(r"-?\d+\.\d+(;-?\d+\.\d+){4}", first), first
    np.testing.assert_array_equal(
        read_grasps(scenes[0].grasps)[0], [float(v) for v in first.split(";")]
    )


def test_theta_sign_against_pencil_pixels(tiny_sample, loaded):
    """A pencil's grasps cross it: their axis, read with Jacquard's sign, is perpendicular to the pixels."""
    kinds = categories_by_object(tiny_sample)
    checked = 0
    for scene, data, _ in loaded:
        if kinds[scene.object_id] != "pencil":
            continue
        moments = cv2.moments((data.mask == 255).astype(np.uint8), binaryImage=True)
        # axis of the pixels, from +x toward +y (y down)
        alpha = 0.5 * np.arctan2(2 * moments["mu11"], moments["mu20"] - moments["mu02"])
        if abs(np.sin(2 * alpha)) < 0.5:
            continue  # near 0 or 90 degrees the opposite sign would look the same
        direction = np.array([np.cos(alpha), np.sin(alpha)])
        theta = np.deg2rad(data.grasps[:, rectangles.THETA])
        along = np.abs(np.stack([np.cos(theta), np.sin(theta)], 1) @ direction)
        flipped = np.abs(np.stack([np.cos(-theta), np.sin(-theta)], 1) @ direction)
        assert np.median(along) < np.sin(np.deg2rad(15)), scene.sample_id
        assert np.median(flipped) > 0.4, scene.sample_id  # the opposite sign is caught
        checked += 1
    assert checked >= 2


def test_same_seed_same_bytes_whatever_the_workers(tmp_path, monkeypatch):
    # bowl, soda can, pencil, mug: four objects (planned here, rendered in the workers)
    monkeypatch.setattr(catalog, "CATEGORIES", catalog.CATEGORIES[2:6])
    one = write_sample(tmp_path / "one", "tiny", seed=3, workers=1, objects_per_category=1)
    two = generate_sample(tmp_path / "two", "tiny", seed=3, workers=2, objects_per_category=1)
    digest = tree_digest(one.path)
    assert len(digest) == 4 * 25 + 2  # the scenes, metadata.csv, the mark
    assert digest == tree_digest(two)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one", "two"]
    assert one.scenes == 20 and one.objects == 4
    assert one.grasps == sum(len(read_grasps(s.grasps)) for s in scan(one.path))
    assert one.bytes == sum(p.stat().st_size for p in one.path.rglob("*") if p.is_file())
    # another seed gives other objects
    spec = catalog.plan_objects("tiny", 4, objects_per_category=1)[0]
    assert spec.object_id != catalog.plan_objects("tiny", 3, objects_per_category=1)[0].object_id
    assert not np.array_equal(scene_module.render(spec, 0).rgb, load_scene(scan(one.path)[0]).rgb)


def test_refuses_non_empty_folder_unless_forced(tmp_path, monkeypatch):
    monkeypatch.setattr(catalog, "CATEGORIES", catalog.CATEGORIES[4:5])  # one pencil: quick
    monkeypatch.setitem(
        catalog.SCALES, "tiny", catalog.Scale(benchmark=1, distractor=0, parts=2, extra_rows=2)
    )
    target = tmp_path / "out"
    target.mkdir()
    (target / "keep.txt").write_text("mine")
    with pytest.raises(BuildError, match="not empty"):
        write_sample(target, "tiny", workers=1)
    runner = CliRunner()
    result = runner.invoke(main, ["sample", str(target), "--scale", "tiny", "--workers", "1"])
    assert result.exit_code == 2
    assert result.output.startswith("jcl-gen: error: ") and result.output.count("\n") == 1
    assert "--force" in result.output and (target / "keep.txt").exists()
    # --force replaces an earlier sample only, never a folder of other files (issue 25)
    result = runner.invoke(
        main, ["sample", str(target), "--scale", "tiny", "--workers", "1", "--force"]
    )
    assert result.exit_code == 2 and "--force only replaces an earlier sample" in result.output
    assert (target / "keep.txt").exists()
    (target / "keep.txt").unlink()
    # a user's own release looks the same, but has no generator's mark: never removed (issue 32)
    (target / "metadata.csv").write_text("a user's release\n")
    (target / "Jacquard_Dataset_7").mkdir()
    result = runner.invoke(
        main, ["sample", str(target), "--scale", "tiny", "--workers", "1", "--force"]
    )
    assert result.exit_code == 2 and "no .jcl-sample mark" in result.output, result.output
    assert (target / "metadata.csv").read_text() == "a user's release\n"
    (target / ".jcl-sample").write_text(generate.MARK_TEXT)  # as an earlier sample holds it
    result = runner.invoke(
        main, ["sample", str(target), "--scale", "tiny", "--workers", "1", "--force"]
    )
    assert result.exit_code == 0, result.output
    assert "wrote 5 scenes of 1 objects" in result.output
    assert not (target / "Jacquard_Dataset_7").exists()
    assert len(scan(target)) == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    rows = metadata(target)
    assert len(rows) == 3 and sum(row["wnsynset"] == "n03908204" for row in rows) == 1
