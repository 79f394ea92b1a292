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
    return np.column_stack([rng.uniform(-0.2 * size, 1.2 * size, n), rng.uniform(-0.2 * size, 1.2 * size, n),
                            rng.uniform(-180, 180, n), rng.uniform(3, 0.9 * size, n), rng.uniform(2, 0.4 * size, n)])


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
    first, second = [64, 64, 0, 30, 10], [64, 64, 45, 60, 10]       # W = 64
    maps = draw_maps([first, second], 128)
    # second: phi = -45°, 2 phi = -90°
    assert maps.cos[64, 64] == pytest.approx(0.0, abs=1e-6) and maps.sin[64, 64] == pytest.approx(-1.0)
    assert maps.width[64, 64] == pytest.approx(60 / 64)
    swapped = draw_maps([second, first], 128)
    assert swapped.cos[64, 64] == pytest.approx(1.0) and swapped.sin[64, 64] == pytest.approx(0.0, abs=1e-6)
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
    assert np.all(maps.cos[outside] == 1) and np.all(maps.sin[outside] == 0) and np.all(maps.width[outside] == 0)
    assert maps.width[32, 32] == pytest.approx(30 / 32)                       # W = S / 2 by default
    assert draw_maps([[32, 32, 30, 30, 12]], 64, width_scale=60).width[32, 32] == pytest.approx(0.5)
    assert draw_maps([[32, 32, 30, 90, 12]], 64).width[32, 32] == 1.0         # clipped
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
