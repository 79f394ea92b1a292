"""Numpy loading of a real build (recipes/tiny.yaml), the shared per-sample pipeline, HDF5 tools, docs."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest
import yaml

from jacquard_cl_gen import data, items
from jacquard_cl_gen.errors import JclError
from jacquard_cl_gen.grasp import rectangles

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs" / "loading.md"
# split sizes as recipes/tiny.yaml asks for them (totals over the categories)
COUNTS = {
    split: int(yaml.safe_load((ROOT / "recipes" / "tiny.yaml").read_text())["splits"][split])
    for split in ("train", "val", "test")
}


@pytest.fixture(scope="module")
def h5(tiny_build) -> Path:
    return Path(tiny_build.h5_path)


def _parse_grasps(path: Path) -> np.ndarray:
    rows = [
        [float(v) for v in line.split(";")]
        for line in path.read_text().splitlines()
        if line.strip()
    ]
    return np.asarray(rows, dtype=np.float64).reshape(-1, 5)


def test_tasks_orders_classes(h5):
    task_ids = data.tasks(h5)
    assert task_ids == [f"T{i}" for i in range(10)]
    all_orders = data.orders(h5)
    assert all_orders and all(sorted(o) == sorted(task_ids) for o in all_orders)
    names = data.classes(h5)
    with h5py.File(h5, "r") as f:
        assert names == [s for s in f["classes"].asstr()[()]]
    assert data.tasks(h5.parent) == task_ids  # the build folder works as well as the file


def test_counts_dtypes_shapes(h5):
    for split, count in COUNTS.items():
        with data.load(h5, "T3", split) as s:
            size = s.image_size
            assert len(s) == count
            assert s.rgb.shape == (count, size, size, 3) and s.rgb.dtype == np.uint8
            assert s.depth.shape == (count, size, size) and s.depth.dtype == np.float32
            assert s.mask.shape == (count, size, size) and s.mask.dtype == np.uint8
            assert s.labels.dtype == np.int64 and s.labels.shape == (count,)
            assert set(s.labels.tolist()) <= set(range(len(s.classes)))
            sample = s[-1]
            assert sample.image.shape == (size, size, 3) and sample.image.dtype == np.uint8
            assert sample.depth.dtype == np.float32 and sample.mask.dtype == np.uint8
            assert sample.grasps.dtype == np.float32 and sample.grasps.shape[1] == 5
            assert isinstance(sample.label, int) and sample.sample_id == s.sample_ids[-1]
            np.testing.assert_array_equal(sample.image, s.rgb[count - 1])
            assert s.width_scale == pytest.approx(size / 2)
            with pytest.raises(IndexError):
                s[count]


def test_sample_ids_sorted_and_same_split_in_every_task(h5):
    ids = {}
    for task in data.tasks(h5):
        with data.load(h5, task, "test") as s:
            assert s.sample_ids == sorted(s.sample_ids) and len(set(s.sample_ids)) == len(s)
            assert all(re.fullmatch(r"[0-9a-f]+/\d+", sid) for sid in s.sample_ids)
            ids[task] = (s.sample_ids, s.labels.tolist())
    assert len({repr(v) for v in ids.values()}) == 1
    with data.load(h5, "T0", "train") as train, data.load(h5, "T0", "test") as test:
        assert not set(train.sample_ids) & set(test.sample_ids)


def test_grasps_match_the_source_files(h5, tiny_sample):
    """Rows read through the offsets = the scene's grasps.txt scaled from 1024 px, row for row."""
    with data.load(h5, "T5", "val") as s:
        every = s.all_grasps()
        assert len(every) == len(s)
        for n, sample_id in enumerate(s.sample_ids):
            object_id, scene = sample_id.split("/")
            found = list(Path(tiny_sample).rglob(f"{object_id}/{scene}_{object_id}_grasps.txt"))
            assert len(found) == 1, sample_id
            expected = rectangles.scale(_parse_grasps(found[0]), s.image_size / 1024)
            got = s.grasps(n)
            assert got.shape == expected.shape
            np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-4)
            np.testing.assert_array_equal(every[n], got)
        assert s.grasp_offsets[0] == 0 and np.all(np.diff(s.grasp_offsets) > 0)


def test_unknown_task_split_and_file_errors(h5, tmp_path):
    with pytest.raises(JclError, match=r"unknown task 'T42'; valid tasks: T0, T1, .*T9$"):
        data.load(h5, "T42", "train")
    with pytest.raises(JclError, match=r"unknown split 'training'; valid splits: train, val, test"):
        data.load(h5, "T0", "training")
    with pytest.raises(JclError, match="no such build file"):
        data.load(tmp_path / "missing.h5", "T0", "train")
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f.attrs["format"] = "something-else"
    with pytest.raises(JclError, match="expected 'jacquard-cl'"):
        data.tasks(tmp_path / "other.h5")
    (tmp_path / "second.h5").write_bytes(b"")
    with pytest.raises(JclError, match="2 .h5 files"):
        data.tasks(tmp_path)


def test_augmentation_parameters_are_deterministic_and_in_range():
    draws = [data.augmentation(0, epoch, "T0/train/abc/1") for epoch in range(200)]
    assert draws[:5] == [data.augmentation(0, e, "T0/train/abc/1") for e in range(5)]
    ks = [k for k, _ in draws]
    zooms = np.array([z for _, z in draws])
    assert set(ks) == {0, 1, 2, 3}
    assert zooms.min() >= 0.6 and zooms.max() <= 1.0 and zooms.max() - zooms.min() > 0.3
    assert data.augmentation(1, 0, "T0/train/abc/1") != data.augmentation(0, 0, "T0/train/abc/1")
    assert data.augmentation(0, 0, "x", rotations=(2,), zoom_range=(1.0, 1.0)) == (2, 1.0)
    with pytest.raises(ValueError):
        data.augmentation(0, 0, "x", zoom_range=(0.5, 1.2))


def test_rotation_moves_pixels_as_np_rot90_and_four_turns_are_identity(h5):
    with data.load(h5, "T1", "train") as s:
        original = s[2]
    turned = data.transform_sample(original, rotation=3)
    np.testing.assert_array_equal(turned.image, np.rot90(original.image, 3))
    np.testing.assert_array_equal(turned.depth, np.rot90(original.depth, 3))
    np.testing.assert_array_equal(turned.mask, np.rot90(original.mask, 3))
    back = original._replace(grasps=original.grasps.astype(np.float64))  # exact chaining
    for _ in range(4):
        back = data.transform_sample(back, rotation=1)
    back = back._replace(grasps=back.grasps.astype(np.float32))
    for name in ("image", "depth", "mask"):
        np.testing.assert_array_equal(getattr(back, name), getattr(original, name))
    np.testing.assert_array_equal(back.grasps[:, [0, 1, 3, 4]], original.grasps[:, [0, 1, 3, 4]])
    turn = (back.grasps[:, 2] - original.grasps[:, 2]) % 360.0
    assert np.all(np.minimum(turn, 360.0 - turn) < 1e-4)


def test_transform_sample_is_each_step_in_turn(h5):
    # resize, quarter turns, zoom: every array as the step functions alone give it, the rows as
    # rectangles.scale / rot90 / zoom give them (with and without the module's scratch buffers)
    from jacquard_cl_gen.grasp import transforms

    with data.load(h5, "T3", "train") as s:
        original = s[1]
    scratch = items.Scratch()
    for size, k, zoom in (
        (None, 1, 0.7),
        (None, 2, 1.0),
        (None, 0, 0.85),
        (s.image_size // 2, 3, 0.6),
        (s.image_size // 2, 0, 1.0),
    ):
        out = s.image_size if size is None else size
        expected, rows = {}, rectangles.as_rows(original.grasps)
        for name in ("image", "depth", "mask"):
            a = getattr(original, name)
            if out != s.image_size:
                a = cv2.resize(a, (out, out), interpolation=cv2.INTER_AREA)
            a = transforms.rot90_image(a, k)
            expected[name] = transforms.zoom_image(a, zoom) if zoom != 1.0 else a
        if out != s.image_size:
            rows = rectangles.scale(rows, out / s.image_size)
        if k % 4:
            rows = rectangles.rot90(rows, k, out)
        if zoom != 1.0:
            rows = rectangles.zoom(rows, zoom, out)
        moved = data.transform_sample(original, size=size, rotation=k, zoom=zoom)
        arrays, moved_rows = items._move(
            {n: getattr(original, n) for n in expected}, original.grasps, size, k, zoom, scratch
        )
        for name, want in expected.items():
            assert (
                getattr(moved, name).tobytes() == want.tobytes()
                and arrays[name].tobytes() == want.tobytes()
            )
        assert moved.grasps.tobytes() == moved_rows.tobytes() == rows.astype(np.float32).tobytes()


def test_resize_scales_grasps_and_images(h5):
    with data.load(h5, "T0", "val") as s:
        original = s[0]
    half = data.transform_sample(original, size=s.image_size // 2)
    assert half.image.shape == (s.image_size // 2,) * 2 + (3,) and half.depth.dtype == np.float32
    np.testing.assert_allclose(half.grasps, rectangles.scale(original.grasps, 0.5), rtol=1e-6)
    # area resize: a 2x2 block average
    block = original.depth.reshape(s.image_size // 2, 2, s.image_size // 2, 2).mean(axis=(1, 3))
    np.testing.assert_allclose(half.depth, block, rtol=1e-5)


def test_network_input_normalisation(h5):
    with data.load(h5, "T7", "test") as s:
        sample = s[1]
    x = data.network_input(sample.image, sample.depth)
    assert x.shape == (4, s.image_size, s.image_size) and x.dtype == np.float32
    depth = np.clip(sample.depth - sample.depth.mean(), -1, 1)
    np.testing.assert_allclose(x[0], depth, atol=1e-6)
    rgb = sample.image.astype(np.float64) / 255
    np.testing.assert_allclose(np.moveaxis(x[1:], 0, -1), rgb - rgb.mean(), atol=1e-6)
    assert abs(float(x[1:].mean())) < 1e-5
    assert data.network_input(sample.image, sample.depth, depth_only=True).shape == (
        1,
        s.image_size,
        s.image_size,
    )
    far = data.network_input(
        sample.image,
        np.where(np.arange(s.image_size) < 3, 100.0, 0.0)[None].repeat(s.image_size, 0),
    )
    assert far[0].max() == 1.0 and far[0].min() >= -1.0
    # written into a given array (one image of a batch): the same bytes; a wrong one is refused
    batch = np.full((2, 4, s.image_size, s.image_size), np.nan, np.float32)
    assert np.shares_memory(data.network_input(sample.image, sample.depth, out=batch[1]), batch[1])
    assert batch[1].tobytes() == x.tobytes() and np.isnan(batch[0]).all()
    with pytest.raises(ValueError, match="C-contiguous"):
        data.network_input(sample.image, sample.depth, out=batch[:, 0])


def reference_network_input(image, depth):
    """The input as the loaders compute it, numpy only: float64 means, two float32 roundings."""
    depth = np.asarray(depth, np.float32)
    out = np.empty((4,) + depth.shape, np.float32)
    np.clip(depth - np.float32(depth.mean(dtype=np.float64)), -1.0, 1.0, out=out[0])
    mean = np.float32(image.mean(dtype=np.float64) / 255.0)
    for channel in range(3):
        out[channel + 1] = (
            np.divide(image[..., channel], np.float32(255.0), dtype=np.float32) - mean
        )
    return out


def test_network_input_is_the_reference_bit_for_bit():
    rng = np.random.default_rng(11)
    for trial in range(40):
        size = int(rng.integers(1, 90))
        image = rng.integers(0, 256, (size, size, 3), dtype=np.uint8)
        depth = rng.uniform(0.2, 1.8, (size, size)).astype(np.float32)
        if trial % 4 == 1:
            depth[rng.random(depth.shape) < 0.3] = 0.0  # stereo holes: numpy's mean
        got = data.network_input(image, depth)
        assert got.tobytes() == reference_network_input(image, depth).tobytes()


def test_depth_mean_is_numpys_bit_for_bit():
    # the fast exact sum is taken only where every partial sum is exact; other arrays go to numpy
    rng = np.random.default_rng(12)
    cases = [
        rng.uniform(0.3, 2.0, (224, 224)),
        rng.uniform(-1, 1, (64, 64)),
        rng.uniform(0.5, 1.0, (50, 50)) * np.where(rng.random((50, 50)) < 0.5, 1, 1e-9),
        np.full((224, 224), 3e38),
        np.full((16, 16), 1e-40),
        rng.lognormal(0, 4, (300, 300)),
        np.where(np.eye(32) > 0, np.nan, 1.0),
        np.where(np.eye(32) > 0, np.inf, 1.0),
        rng.uniform(0.3, 2.0, (224, 224))[::2, ::3],
    ]
    for depth in cases:
        depth = depth.astype(np.float32)
        want, got = depth.mean(dtype=np.float64), items._mean(depth)
        assert np.float64(got).tobytes() == np.float64(want).tobytes() or (
            np.isnan(got) and np.isnan(want)
        )
    for _ in range(200):
        depth = (
            rng.uniform(0.1, 3.0, (int(rng.integers(1, 120)),) * 2) ** rng.integers(1, 4)
        ).astype(np.float32)
        assert items._mean(depth) == float(depth.mean(dtype=np.float64))


def test_import_does_not_pull_in_torch():
    code = (
        "import sys, jacquard_cl_gen, jacquard_cl_gen.data; jacquard_cl_gen.load; "
        "assert 'torch' not in sys.modules, 'torch imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("tool", ["h5ls", "h5dump"])
def test_hdf5_command_line_tools_read_the_build(h5, tool):
    if shutil.which(tool) is None:
        pytest.skip(f"{tool} not installed (apt install hdf5-tools)")
    if tool == "h5ls":
        out = subprocess.run(
            ["h5ls", "-r", str(h5)], check=True, capture_output=True, text=True
        ).stdout
        assert "/tasks/T9/test/grasp_offsets" in out and "/classes" in out
        return
    header = subprocess.run(
        ["h5dump", "-H", str(h5)], check=True, capture_output=True, text=True
    ).stdout
    assert 'ATTRIBUTE "width_scale"' in header and 'DATASET "rgb"' in header
    with data.load(h5, "T0", "test") as s:
        expected = s.labels.tolist()
    out = subprocess.run(
        ["h5dump", "-d", "/tasks/T0/test/label", "-y", "-w", "0", str(h5)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    body = out[out.index("DATA {") + len("DATA {") : out.rindex("}", 0, out.rindex("}"))]
    assert [int(v) for v in re.findall(r"-?\d+", body)] == expected


def _tested_snippets():
    text = DOCS.read_text()
    return re.findall(r"<!-- tested -->\s*```python\n(.*?)```", text, flags=re.S)


def test_docs_numpy_snippets_run(h5):
    snippets = _tested_snippets()
    assert snippets, "docs/loading.md has no <!-- tested --> python block"
    for code in snippets:
        if "import torch" in code:
            continue  # run by tests/test_torch_data.py
        assert 'build = "out/jacquard-cl.h5"' in code
        exec(
            compile(
                code.replace('build = "out/jacquard-cl.h5"', f"build = {str(h5)!r}"),
                str(DOCS),
                "exec",
            ),
            {},
        )


def test_read_without_mask_and_non_uint8_images(h5):
    with data.load(h5, "T2", "val") as s:
        full, light = s[0], s.read(0, mask=False)
    assert light.mask is None and np.array_equal(light.image, full.image)
    moved = data.transform_sample(light, rotation=1, zoom=0.8)
    assert moved.mask is None
    np.testing.assert_array_equal(
        moved.image, data.transform_sample(full, rotation=1, zoom=0.8).image
    )
    np.testing.assert_allclose(
        data.network_input(full.image.astype(np.float32), full.depth),
        data.network_input(full.image, full.depth),
        atol=1e-6,
    )
