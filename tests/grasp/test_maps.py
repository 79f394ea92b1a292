"""Training maps against an independent slow oracle: point-in-polygon on every pixel centre."""

import numpy as np
import pytest
from matplotlib.path import Path as PolygonPath

from jacquard_cl_gen.grasp import GraspMaps, draw_maps
from jacquard_cl_gen.grasp.rectangles import compact, corners, phi


def oracle_maps(grasps, size, width_scale):
    """Slow reference: one matplotlib point-in-polygon test per pixel centre and rectangle."""
    quality = np.zeros((size, size), np.float32)
    cos, sin, width = np.ones_like(quality), np.zeros_like(quality), np.zeros_like(quality)
    rows, cols = np.mgrid[0:size, 0:size]
    centres = np.column_stack([cols.ravel() + 0.5, rows.ravel() + 0.5])
    for grasp, polygon in zip(grasps, corners(compact(grasps))):
        inside = PolygonPath(polygon).contains_points(centres).reshape(size, size)
        angle = 2 * phi(grasp[None])[0]
        quality[inside] = 1
        cos[inside], sin[inside] = np.cos(angle), np.sin(angle)
        width[inside] = np.clip(grasp[3] / width_scale, 0, 1)
    return quality, cos, sin, width


def random_grasps(rng, n, size):
    # centres may lie outside the image, so some rectangles are cut by its border
    return np.column_stack(
        [
            rng.uniform(-0.2 * size, 1.2 * size, n),
            rng.uniform(-0.2 * size, 1.2 * size, n),
            rng.uniform(-180, 180, n),
            rng.uniform(3, 0.9 * size, n),
            rng.uniform(2, 0.4 * size, n),
        ]
    )


@pytest.mark.parametrize("seed, size, count", [(0, 48, 30), (1, 64, 60), (2, 37, 15), (3, 96, 120)])
def test_maps_match_point_in_polygon_oracle(seed, size, count):
    rng = np.random.default_rng(seed)
    grasps = random_grasps(rng, count, size)
    maps = draw_maps(grasps, size)
    expected = oracle_maps(grasps, size, size / 2)
    assert isinstance(maps, GraspMaps)
    for got, want, name in zip(maps, expected, GraspMaps._fields):
        assert got.shape == (size, size) and got.dtype == np.float32, name
        np.testing.assert_allclose(got, want, atol=1e-6, err_msg=name)
    # the overlaps really exercised "last wins": some pixel is covered by several rectangles
    assert maps.quality.sum() < sum(oracle_maps(g[None], size, size / 2)[0].sum() for g in grasps)


def test_last_rectangle_wins_on_overlap():
    first, second = [64, 64, 0, 30, 10], [64, 64, 45, 60, 10]  # W = 64
    maps = draw_maps([first, second], 128)
    # second: phi = -45°, 2 phi = -90°
    assert maps.cos[64, 64] == pytest.approx(0.0, abs=1e-6) and maps.sin[64, 64] == pytest.approx(
        -1.0
    )
    assert maps.width[64, 64] == pytest.approx(60 / 64)
    swapped = draw_maps([second, first], 128)
    assert swapped.cos[64, 64] == pytest.approx(1.0) and swapped.sin[64, 64] == pytest.approx(
        0.0, abs=1e-6
    )
    assert swapped.width[64, 64] == pytest.approx(30 / 64)


def test_axis_aligned_region_counts_pixel_centres():
    # compact region x in [8, 12], y in [7, 13]: centres 8.5..11.5 by 7.5..12.5 -> 4 x 6 pixels
    maps = draw_maps([[10, 10, 0, 12, 6]], 24)
    assert maps.quality.sum() == 24
    assert np.argwhere(maps.quality).min(axis=0).tolist() == [7, 8]
    # a boundary through pixel centres is inside: x in [9.5, 11.5] -> 3 columns, y in [9.5, 11.5] -> 3 rows
    assert draw_maps([[10.5, 10.5, 0, 6, 2]], 24).quality.sum() == 9


def test_outside_values_width_scale_and_clipping():
    maps = draw_maps([[32, 32, 30, 30, 12]], 64)
    outside = maps.quality == 0
    assert outside.any() and (~outside).any()
    assert (
        np.all(maps.cos[outside] == 1)
        and np.all(maps.sin[outside] == 0)
        and np.all(maps.width[outside] == 0)
    )
    assert maps.width[32, 32] == pytest.approx(30 / 32)  # W = S / 2 by default
    assert draw_maps([[32, 32, 30, 30, 12]], 64, width_scale=60).width[32, 32] == pytest.approx(0.5)
    assert draw_maps([[32, 32, 30, 90, 12]], 64).width[32, 32] == 1.0  # clipped
    phi_expected = np.deg2rad(-30)
    assert maps.cos[32, 32] == pytest.approx(np.cos(2 * phi_expected), abs=1e-6)
    assert maps.sin[32, 32] == pytest.approx(np.sin(2 * phi_expected), abs=1e-6)


def test_empty_and_fully_outside_rectangles():
    empty = draw_maps(np.zeros((0, 5)), 16)
    assert empty.quality.sum() == 0 and np.all(empty.cos == 1)
    assert draw_maps([[-50, -50, 0, 10, 10], [100, 5, 0, 10, 10]], 16).quality.sum() == 0
    with pytest.raises(ValueError):
        draw_maps([[np.nan, 5, 0, 10, 10]], 16)


def test_deterministic():
    grasps = random_grasps(np.random.default_rng(7), 50, 64)
    a, b = draw_maps(grasps, 64), draw_maps(grasps.copy(), 64)
    assert all(x.tobytes() == y.tobytes() for x, y in zip(a, b))


def pixel_test_maps(grasps, size, width_scale):
    """Reference for exact equality: the half-plane tests on every pixel centre, one rectangle at a time."""
    from jacquard_cl_gen.grasp.rectangles import axes

    regions = compact(grasps)
    u, v = axes(regions)
    rows, cols = np.mgrid[0:size, 0:size]
    maps = [
        np.zeros((size, size), np.float32),
        np.ones((size, size), np.float32),
        np.zeros((size, size), np.float32),
        np.zeros((size, size), np.float32),
    ]
    for grasp, region, a, b in zip(grasps, regions, u, v):
        dy, dx0 = rows + 0.5 - region[1], 0.5 - region[0]
        along = np.abs(cols * a[0] + (dx0 * a[0] + dy * a[1]))
        across = np.abs(cols * b[0] + (dx0 * b[0] + dy * b[1]))
        inside = (along <= abs(region[3]) / 2) & (across <= abs(region[4]) / 2)
        angle = 2 * phi(grasp[None])[0]
        values = (1.0, np.cos(angle), np.sin(angle), np.clip(grasp[3] / width_scale, 0, 1))
        for target, value in zip(maps, values):
            target[inside] = np.float32(value)
    return maps


@pytest.mark.parametrize("seed", range(40))
def test_maps_equal_pixel_by_pixel_tests(seed):
    # random, axis-aligned (0, ±90, 180: cos 90° != 0 in float64) and 45° rectangles, centres on the
    # pixel grid or half-way (edges through pixel centres), heavy overlaps, cut by the border
    rng = np.random.default_rng(100 + seed)
    size = int(rng.integers(16, 80))
    count = int(rng.integers(1, 150))
    grasps = random_grasps(rng, count, size)
    exact = rng.random(count) < 0.5
    grasps[exact, 2] = rng.choice([0.0, 90.0, -90.0, 180.0, 45.0, -135.0], exact.sum())
    grasps[exact, :2] = np.round(grasps[exact, :2] * 2) / 2
    grasps[exact, 3:] = rng.integers(0, 20, (exact.sum(), 2)) * 1.5
    grasps[rng.random(count) < 0.1, 3:] *= -1
    maps = draw_maps(grasps, size)
    for got, want, name in zip(maps, pixel_test_maps(grasps, size, size / 2), GraspMaps._fields):
        assert got.dtype == np.float32 and got.tobytes() == want.tobytes(), name
    if seed < 10:  # against the independent oracle where no edge passes through a pixel centre
        random = ~exact
        for got, want in zip(
            draw_maps(grasps[random], size), oracle_maps(grasps[random], size, size / 2)
        ):
            np.testing.assert_allclose(got, want, atol=1e-6)


def test_huge_rectangles_in_batches(monkeypatch):
    from jacquard_cl_gen.grasp import raster as module

    grasps = random_grasps(np.random.default_rng(5), 40, 64)
    grasps[::3, 3:] *= 20  # far larger than the image
    whole = draw_maps(grasps, 64)
    monkeypatch.setattr(module, "BATCH_PIXELS", 500)
    batched = draw_maps(grasps, 64)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(whole, batched))
    assert all(a.tobytes() == b.tobytes() for a, b in zip(whole, pixel_test_maps(grasps, 64, 32)))


@pytest.mark.parametrize("limit", [1024, 8])
def test_planes_outside_the_regions_with_and_without_kept_constant_planes(monkeypatch, limit):
    # sizes up to the limit copy kept constant planes, larger ones fill: the same maps either way
    from jacquard_cl_gen.grasp import maps as module

    monkeypatch.setattr(module, "CONSTANT_PLANES_UP_TO", limit)
    monkeypatch.setattr(module, "_CONSTANT_PLANES", {})
    rng = np.random.default_rng(8)
    for size in (8, 40, 40, 23):
        grasps = random_grasps(rng, 12, size)
        out = np.full((4, size, size), np.nan, np.float32)
        drawn = draw_maps(grasps, size, out=out)
        assert all(
            a.tobytes() == b.tobytes()
            for a, b in zip(drawn, pixel_test_maps(grasps, size, size / 2))
        )
    empty = draw_maps(np.zeros((0, 5)), 40, out=np.full((4, 40, 40), np.nan, np.float32))
    assert (
        [float(plane.min()) for plane in empty]
        == [float(plane.max()) for plane in empty]
        == [0.0, 1.0, 0.0, 0.0]
    )
    kept = module._CONSTANT_PLANES.get((40, (0.0, 1.0, 0.0, 0.0)))
    assert (kept is not None) == (limit >= 40) and (kept is None or not kept.flags.writeable)


def test_drawing_into_out_gives_the_same_planes():
    rng = np.random.default_rng(3)
    rows = np.column_stack(
        [
            rng.uniform(0, 64, 30),
            rng.uniform(0, 64, 30),
            rng.uniform(-90, 90, 30),
            rng.uniform(4, 30, 30),
            rng.uniform(2, 10, 30),
        ]
    )
    out = np.full((4, 64, 64), np.nan, np.float32)
    drawn = draw_maps(rows, 64, out=out)
    for plane, expected, mine in zip(out, draw_maps(rows, 64), drawn):
        assert np.array_equal(plane, expected) and np.shares_memory(plane, mine)
    with pytest.raises(ValueError, match=r"\(4, 64, 64\) float32"):
        draw_maps(rows, 64, out=np.empty((4, 64, 64), np.float64))


def jaw_runs(rng, count, size):
    """Grasps listed once per jaw size, as in Jacquard: runs of rows equal but for the jaw."""
    base = random_grasps(rng, count, size)
    exact = rng.random(count) < 0.4
    base[exact, 2] = rng.choice(
        [0.0, -0.0, 90.0, -90.0, 45.0], exact.sum()
    )  # -0.0: another angle bit
    base[exact, :2] = np.round(base[exact, :2] * 2) / 2
    rows = np.repeat(base, rng.integers(1, 6, count), axis=0)
    rows[:, 4] = rng.choice([1.5, 3.0, 4.5, -3.0, 6.0, 0.0], len(rows)) * size / 24
    return rows


@pytest.mark.parametrize("seed", range(12))
def test_rows_painted_over_by_a_wider_jaw_change_nothing(seed):
    from jacquard_cl_gen.grasp import maps as module

    rng = np.random.default_rng(300 + seed)
    size = int(rng.integers(16, 72))
    rows = jaw_runs(rng, int(rng.integers(1, 40)), size)
    hidden = module._overdrawn(rows, np.array([len(rows)]))
    if seed == 0:
        assert hidden is not None and 0 < hidden.sum() < len(rows)  # the shortcut is taken
    for got, want, name in zip(
        draw_maps(rows, size), pixel_test_maps(rows, size, size / 2), GraspMaps._fields
    ):
        assert got.tobytes() == want.tobytes(), name


def test_overdrawn_rows_are_those_a_later_wider_jaw_covers():
    from jacquard_cl_gen.grasp import maps as module

    rows = np.array(
        [
            [10, 10, 5, 8, 3],
            [10, 10, 5, 8, 6],
            [10, 10, 5, 8, 2],  # 3 under 6; 2 last
            [10, 10, -0.0, 8, 1],
            [10, 10, 0.0, 8, 9],  # another bit: kept
            [4, 4, 0, 8, 5],
            [4, 4, 0, 8, -5],  # |jaw| equal: covered
            [4, 4, 0, 8, 7],
        ],
        dtype=np.float64,
    )
    hidden = module._overdrawn(rows, np.array([5, 3]))
    assert hidden.tolist() == [True, False, False, False, False, True, True, False]
    # never across two images: the same rows as two images keep the first image's last row
    assert module._overdrawn(rows[[1, 1]], np.array([1, 1])) is None


@pytest.mark.parametrize("seed", range(6))
def test_batch_equals_images_drawn_one_by_one(seed):
    from jacquard_cl_gen.grasp import draw_map_batch

    rng = np.random.default_rng(500 + seed)
    size = int(rng.integers(12, 70))
    grasps = [jaw_runs(rng, int(rng.integers(1, 30)), size) for _ in range(int(rng.integers(1, 7)))]
    grasps.insert(
        int(rng.integers(0, len(grasps) + 1)), np.zeros((0, 5))
    )  # an image without grasps
    grasps.append(np.array([[-50.0, -50.0, 0.0, 10.0, 10.0]]))  # nothing inside the image
    scales = rng.uniform(4, 40, len(grasps)).tolist()
    for width_scale in (None, 9.5, scales):
        out = np.full((len(grasps), 4, size, size), np.nan, np.float32)
        batch = draw_map_batch(grasps, size, width_scale, out=out)
        assert batch is out
        for index, rows in enumerate(grasps):
            scale = width_scale[index] if isinstance(width_scale, list) else width_scale
            assert batch[index].tobytes() == np.stack(draw_maps(rows, size, scale)).tobytes()
    assert draw_map_batch([], size).shape == (0, 4, size, size)
    with pytest.raises(ValueError, match="one per image"):
        draw_map_batch(grasps, size, [1.0, 2.0])
    with pytest.raises(ValueError, match=r"\(2, 4, 8, 8\) float32"):
        draw_map_batch(grasps[:2], 8, out=np.empty((2, 4, 8, 8), np.float64))
