"""read_grasps / load_scene on real files: parser edge cases and every bad-file case."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from jacquard_cl_gen.errors import SourceError
from jacquard_cl_gen.source import (
    Scene,
    load_scene,
    read_depth,
    read_grasps,
    read_mask,
    read_rgb,
    scan,
    scene_paths,
)

OBJECT_ID = "0c1d2e3f405162738495a6b7c8d9eaf0"
S = 1024


def grasps_file(tmp_path, text, name="grasps.txt"):
    path = tmp_path / name
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


# ---------------------------------------------------------------- grasps.txt


def test_real_lines_are_read_exactly(tmp_path):
    path = grasps_file(
        tmp_path,
        "575.0;521.69834;90.0;131.095;26.3213\n583.90408; 479.20119; -66.2885; 135.0; 26.1855\n",
    )
    rows = read_grasps(path)
    assert rows.dtype == np.float64 and rows.shape == (2, 5)
    np.testing.assert_array_equal(
        rows,
        [
            [575.0, 521.69834, 90.0, 131.095, 26.3213],
            [583.90408, 479.20119, -66.2885, 135.0, 26.1855],
        ],
    )


@pytest.mark.parametrize(
    "text",
    [
        "1;2;3;4;5\r\n6;7;8;9;10\r\n",  # CRLF
        "1;2;3;4;5\n6;7;8;9;10",  # no final newline: the last digit is kept
        "\n1;2;3;4;5\n\n   \n6;7;8;9;10\n\n",  # blank lines
        "  1 ; 2 ;3;\t4; 5  \n 6;7;8;9;10 \r\n",  # spaces and tabs
        "\ufeff1;2;3;4;5\n6;7;8;9;10\n",  # a UTF-8 byte-order mark
        "1.0e0;2;3;4;5\n6;7;8;9;1e1\n",  # exponents
    ],
)
def test_tolerated_formatting(tmp_path, text):
    np.testing.assert_array_equal(
        read_grasps(grasps_file(tmp_path, text)), [[1, 2, 3, 4, 5], [6, 7, 8, 9, 10]]
    )


@pytest.mark.parametrize("text", ["", "\n\n", "  \r\n"])
def test_empty_file_gives_no_rows(tmp_path, text):
    rows = read_grasps(grasps_file(tmp_path, text))
    assert rows.shape == (0, 5) and rows.dtype == np.float64


@pytest.mark.parametrize(
    "text, line, what",
    [
        ("1;2;3;4;5\n1;2;3;4\n", 2, "expected 5 fields .*found 4"),
        ("1;2;3;4;5\n\n1;2;3;4;5;6\n", 3, "expected 5 fields .*found 6"),
        ("1;2;3;4;5;\n", 1, "expected 5 fields .*found 6"),  # trailing separator
        ("1,2,3,4,5\n", 1, "expected 5 fields .*found 1"),
        ("1;2;3;4;5\n1;2;abc;4;5\n", 2, "theta is not a number: 'abc'"),
        ("1;2;3;4;5\n1;;3;4;5\n", 2, "y is not a number: ''"),
        ("1;2;3;4;5\n1;2;3;4;1_0\n", 2, "jaw is not a finite number"),
        ("1;2;3;4;5\n1;2;3;4;\u0661\u0662\n", 2, "jaw is not a finite number"),  # Arabic digits
        ("1;2;3;4;5\n\n\nnan;2;3;4;5\n", 4, "x is not a finite number: 'nan'"),
        ("1;2;3;inf;5\n", 1, "opening is not a finite number: 'inf'"),
        ("1;2;3;-inf;5\n", 1, "opening is not a finite number"),
        ("1;2;3;4;5\n1;2;3;0;5\n", 2, "opening must be > 0 pixels, got 0"),
        ("1;2;3;4;-2.5\n", 1, "jaw must be > 0 pixels, got -2.5"),
        (
            "1;2;3;4;5\r\n5000;2;3;4;5\r\n",
            2,
            r"centre \(5000, 2\) is far outside the 1024x1024 image",
        ),
        ("1;-1500;3;4;5\n", 1, r"centre \(1, -1500\) is far outside"),
    ],
)
def test_rejections_name_file_and_line(tmp_path, text, line, what):
    path = grasps_file(tmp_path, text)
    with pytest.raises(SourceError, match=f"^{path}:{line}: {what}"):
        read_grasps(path)


def test_centre_bound_follows_image_size(tmp_path):
    path = grasps_file(tmp_path, "600;100;0;10;5\n")
    assert read_grasps(path).shape == (1, 5)
    with pytest.raises(SourceError, match=":1: centre .* 224x224"):
        read_grasps(path, image_size=224)
    # A centre slightly off the image (a grasp at the border) is kept.
    assert read_grasps(grasps_file(tmp_path, "-10;1030;0;10;5\n"))[0, 1] == 1030


def test_unreadable_and_binary_files(tmp_path):
    with pytest.raises(SourceError, match="cannot read grasps file"):
        read_grasps(tmp_path / "missing_grasps.txt")
    path = grasps_file(tmp_path, b"1;2;3;4;5\n\xff\xfe\x00\x01\n")
    with pytest.raises(SourceError, match=f"^{path}:2: not a text line"):
        read_grasps(path)


def test_thousands_of_lines_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    rows = np.column_stack(
        [
            rng.uniform(0, S, 5000),
            rng.uniform(0, S, 5000),
            rng.uniform(-90, 90, 5000),
            rng.uniform(1, 200, 5000),
            rng.uniform(1, 60, 5000),
        ]
    )
    text = "\n".join(";".join(repr(float(v)) for v in row) for row in rows)
    np.testing.assert_array_equal(read_grasps(grasps_file(tmp_path, text)), rows)
    # A bad line deep in a big file is still found by number.
    lines = text.split("\n")
    lines[4321] = lines[4321].replace(";", ";;", 1)
    path = grasps_file(tmp_path, "\n".join(lines), "bad.txt")
    with pytest.raises(SourceError, match=":4322: expected 5 fields"):
        read_grasps(path)


# ---------------------------------------------------------------- images


def pattern(size=S):
    """Distinct, smooth channels (fast to encode) so that a channel swap shows."""
    yy, xx = np.mgrid[0:size, 0:size]
    rgb = np.stack([(xx // 4) % 256, (yy // 4) % 256, np.full_like(xx, 200)], axis=-1)
    return rgb.astype(np.uint8)


def write_scene(folder: Path, scene=0, size=S, depth_compression=1):
    """Write a real scene (PNG/TIFF via OpenCV); returns (Scene, rgb, perfect, stereo, mask)."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = scene_paths(folder, OBJECT_ID, scene)
    rgb = pattern(size)
    yy, xx = np.mgrid[0:size, 0:size]
    perfect = (0.5 + xx * 1e-4 + yy * 3e-5).astype(np.float32)
    stereo = perfect.copy()
    stereo[:10] = 0.0
    mask = np.zeros((size, size), np.uint8)
    mask[size // 4 : size // 2, size // 3 : size // 2] = 255
    assert cv2.imwrite(
        str(paths["rgb"]), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 1]
    )
    for kind, image in (("perfect_depth", perfect), ("stereo_depth", stereo)):
        assert cv2.imwrite(
            str(paths[kind]), image, [cv2.IMWRITE_TIFF_COMPRESSION, depth_compression]
        )
    assert cv2.imwrite(str(paths["mask"]), mask, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    k = size / S
    paths["grasps"].write_text(
        f"{512 * k};{300 * k};45;{80 * k};20\n{400.5 * k};{350.25 * k};-30;60;20"
    )
    scene_obj = Scene(sample_id=f"{OBJECT_ID}/{scene}", object_id=OBJECT_ID, scene=scene, **paths)
    return scene_obj, rgb, perfect, stereo, mask


@pytest.fixture(scope="module")
def good_scene(tmp_path_factory):
    return write_scene(tmp_path_factory.mktemp("jacquard") / OBJECT_ID)


def test_load_scene_round_trip_in_rgb_order(good_scene):
    scene, rgb, perfect, stereo, mask = good_scene
    data = load_scene(scene)
    assert data.rgb.dtype == np.uint8 and data.rgb.shape == (S, S, 3)
    np.testing.assert_array_equal(data.rgb, rgb)
    assert data.rgb[0, 0, 2] == 200 and data.rgb[0, 40, 0] == 10  # R = x/4, B = 200
    assert data.depth.dtype == np.float32 and data.depth.shape == (S, S)
    np.testing.assert_array_equal(data.depth, perfect)
    assert data.mask.dtype == np.uint8 and set(np.unique(data.mask)) == {0, 255}
    np.testing.assert_array_equal(data.mask, mask)
    np.testing.assert_array_equal(
        data.grasps, [[512, 300, 45, 80, 20], [400.5, 350.25, -30, 60, 20]]
    )
    np.testing.assert_array_equal(load_scene(scene, depth="stereo").depth, stereo)
    with pytest.raises(ValueError):
        load_scene(scene, depth="both")


def test_scan_then_load(good_scene):
    scene = good_scene[0]
    assert scan(scene.folder.parent) == [scene]


@pytest.mark.parametrize("compression", [1, 5, 8])  # none, LZW, deflate
def test_depth_tiff_compressions(tmp_path, compression):
    depth = np.linspace(0.3, 1.2, 64 * 64, dtype=np.float32).reshape(64, 64)
    path = tmp_path / "d.tiff"
    cv2.imwrite(str(path), depth, [cv2.IMWRITE_TIFF_COMPRESSION, compression])
    np.testing.assert_array_equal(read_depth(path, expected_size=64), depth)


def test_float64_depth_becomes_float32(tmp_path):
    depth = np.linspace(0.3, 1.2, 64 * 64).reshape(64, 64)
    path = tmp_path / "d.tiff"
    cv2.imwrite(str(path), depth)
    read = read_depth(path, expected_size=64)
    assert read.dtype == np.float32
    np.testing.assert_array_equal(read, depth.astype(np.float32))


def test_expected_size_none_accepts_other_sizes(tmp_path):
    scene = write_scene(tmp_path / OBJECT_ID, size=128)[0]
    assert load_scene(scene, expected_size=None).rgb.shape == (128, 128, 3)
    with pytest.raises(SourceError, match="RGB.png: image is 128x128, expected 1024x1024"):
        load_scene(scene)


# ---------------------------------------------------------------- bad files


def small(tmp_path, name, image, params=()):
    path = tmp_path / name
    assert cv2.imwrite(str(path), image, list(params))
    return path


def truncated(tmp_path, path):
    raw = path.read_bytes()
    cut = tmp_path / ("cut_" + path.name)
    cut.write_bytes(raw[: len(raw) // 2])
    return cut


@pytest.mark.parametrize("reader", [read_rgb, read_depth, read_mask])
def test_missing_empty_and_garbage_files(tmp_path, reader):
    with pytest.raises(SourceError, match="nope.png: cannot read"):
        reader(tmp_path / "nope.png")
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(SourceError, match="empty.png: .*file is empty"):
        reader(tmp_path / "empty.png")
    (tmp_path / "junk.png").write_bytes(b"\x89PNG not really an image" * 10)
    # the first bytes say "PNG" but no image follows: refused from the header, before decoding
    with pytest.raises(SourceError, match="junk.png: .* is not a file of a known image format"):
        reader(tmp_path / "junk.png")


def test_truncated_png_and_tiff(tmp_path):
    png = small(tmp_path, "RGB.png", pattern(256), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    with pytest.raises(SourceError, match="cut_RGB.png: cannot decode"):
        read_rgb(truncated(tmp_path, png), expected_size=256)
    for compression in (1, 5):
        tiff = small(
            tmp_path,
            f"depth{compression}.tiff",
            np.ones((256, 256), np.float32),
            [cv2.IMWRITE_TIFF_COMPRESSION, compression],
        )
        with pytest.raises(
            SourceError,
            match=f"cut_depth{compression}.tiff: (cannot decode|depth "
            f"image is a TIFF file whose header gives no image size)",
        ):
            read_depth(truncated(tmp_path, tiff), expected_size=256)


def test_wrong_sizes_name_the_file(tmp_path):
    rgb = small(tmp_path, "0_x_RGB.png", pattern(512))
    with pytest.raises(SourceError, match="0_x_RGB.png: image is 512x512, expected 1024x1024"):
        read_rgb(rgb)
    wide = small(tmp_path, "wide_RGB.png", np.zeros((1024, 512, 3), np.uint8))
    with pytest.raises(SourceError, match="image is 512x1024, expected 1024x1024"):
        read_rgb(wide)
    depth = small(tmp_path, "d.tiff", np.ones((1000, 1024), np.float32))
    with pytest.raises(SourceError, match="d.tiff: image is 1024x1000"):
        read_depth(depth)
    mask = small(tmp_path, "m.png", np.full((64, 64), 255, np.uint8))
    with pytest.raises(SourceError, match="m.png: image is 64x64, expected 1024x1024"):
        read_mask(mask)


def test_rgb_channels_and_bit_depth(tmp_path):
    gray = small(tmp_path, "gray.png", np.zeros((32, 32), np.uint8))
    with pytest.raises(SourceError, match="gray.png: RGB image has 1 channel\\(s\\), expected 3"):
        read_rgb(gray, expected_size=32)
    rgba = small(tmp_path, "rgba.png", np.zeros((32, 32, 4), np.uint8))
    with pytest.raises(SourceError, match="has 4 channel"):
        read_rgb(rgba, expected_size=32)
    deep = small(tmp_path, "deep.png", np.zeros((32, 32, 3), np.uint16))
    with pytest.raises(SourceError, match="deep.png: RGB image is uint16, expected 8-bit"):
        read_rgb(deep, expected_size=32)


def test_integer_and_multichannel_depth_rejected(tmp_path):
    ints = small(tmp_path, "ints.tiff", np.full((32, 32), 700, np.uint16))
    with pytest.raises(
        SourceError,
        match="ints.tiff: depth image is uint16 integers, expected floating-point metres",
    ):
        read_depth(ints, expected_size=32)
    png = small(tmp_path, "depth.png", np.zeros((32, 32), np.uint8))
    with pytest.raises(SourceError, match="depth.png: depth image is a PNG file .*expected TIFF"):
        read_depth(png, expected_size=32)
    three = small(tmp_path, "three.tiff", np.ones((32, 32, 3), np.float32))
    with pytest.raises(SourceError, match="three.tiff: depth image has 3 channels, expected 1"):
        read_depth(three, expected_size=32)


def test_mask_variants(tmp_path):
    mask = np.zeros((32, 32), np.uint8)
    mask[4:9, 5:7] = 200  # > 127 counts as object
    mask[20, 20] = 100  # <= 127 does not
    read = read_mask(small(tmp_path, "m.png", mask), expected_size=32)
    expected = np.where(mask > 127, 255, 0).astype(np.uint8)
    np.testing.assert_array_equal(read, expected)
    three = small(tmp_path, "m3.png", np.repeat(mask[..., None], 3, axis=2))
    np.testing.assert_array_equal(read_mask(three, expected_size=32), expected)
    differ = np.repeat(mask[..., None], 3, axis=2)
    differ[0, 0, 1] = 255
    with pytest.raises(SourceError, match="m3x.png: mask has 3 channels that differ"):
        read_mask(small(tmp_path, "m3x.png", differ), expected_size=32)
    with pytest.raises(SourceError, match="m4.png: mask has 4 channels"):
        read_mask(small(tmp_path, "m4.png", np.zeros((32, 32, 4), np.uint8)), expected_size=32)
    faint = np.full((32, 32), 127, np.uint8)
    with pytest.raises(SourceError, match=r"faint.png: mask is empty \(no pixel > 127\)"):
        read_mask(small(tmp_path, "faint.png", faint), expected_size=32)
    with pytest.raises(SourceError, match="m16.png: mask is uint16"):
        read_mask(small(tmp_path, "m16.png", np.zeros((32, 32), np.uint16)), expected_size=32)


def test_load_scene_names_the_bad_file(tmp_path):
    scene = write_scene(tmp_path / OBJECT_ID, size=64)[0]
    assert load_scene(scene, expected_size=64).mask.any()
    cv2.imwrite(str(scene.stereo_depth), np.ones((64, 32), np.float32))
    assert load_scene(scene, expected_size=64).depth.shape == (64, 64)  # perfect is fine
    with pytest.raises(SourceError, match=f"{scene.stereo_depth}: image is 32x64"):
        load_scene(scene, depth="stereo", expected_size=None)
    cv2.imwrite(str(scene.mask), np.zeros((64, 64), np.uint8))
    with pytest.raises(SourceError, match=f"{scene.mask}: mask is empty"):
        load_scene(scene, expected_size=64)
