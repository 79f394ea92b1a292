"""Grasp rectangle geometry: transforms checked against the pixels they describe."""

import numpy as np
import pytest

from jacquard_cl_gen.grasp import rectangles as R
from jacquard_cl_gen.grasp.transforms import rot90_image, zoom_image


def random_rows(n, size=224, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [
            rng.uniform(0, size, n),
            rng.uniform(0, size, n),
            rng.uniform(-180, 180, n),
            rng.uniform(5, 60, n),
            rng.uniform(3, 30, n),
        ]
    )


def blob_centroid(image):
    """Intensity-weighted centroid in continuous pixel coordinates (centres at c + 1/2)."""
    rows, cols = np.indices(image.shape)
    weight = image.astype(np.float64)
    return ((cols + 0.5) * weight).sum() / weight.sum(), (
        (rows + 0.5) * weight
    ).sum() / weight.sum()


def gaussian_blob(size, x, y, sigma=2.0):
    rows, cols = np.indices((size, size))
    return np.exp(-((cols + 0.5 - x) ** 2 + (rows + 0.5 - y) ** 2) / (2 * sigma**2)).astype(
        np.float32
    )


def test_corners_of_axis_aligned_grasp():
    # theta 0: the opening runs along +x, the jaw along y
    c = R.corners([[100, 50, 0, 40, 10]])[0]
    assert np.allclose(np.sort(c[:, 0]), [80, 80, 120, 120])
    assert np.allclose(np.sort(c[:, 1]), [45, 45, 55, 55])


def test_positive_theta_turns_clockwise_as_displayed():
    # +90 degrees turns the axis from +x to +y (down on screen): the opening is now vertical
    c = R.corners([[100, 50, 90, 40, 10]])[0]
    assert np.ptp(c[:, 1]) == pytest.approx(40)
    assert np.ptp(c[:, 0]) == pytest.approx(10)
    assert R.phi([[0, 0, 30, 1, 1]])[0] == pytest.approx(-np.pi / 6)


def test_phi_wraps_half_turns():
    angles = R.phi([[0, 0, t, 1, 1] for t in (-90, 90, 270, 180, 0)])
    assert np.all(angles >= -np.pi / 2) and np.all(angles < np.pi / 2)
    assert angles[0] == pytest.approx(angles[1]) == pytest.approx(angles[2])
    assert angles[3] == pytest.approx(angles[4])


def test_four_quarter_turns_are_identity():
    rows = random_rows(200)
    turned = rows
    for _ in range(4):
        turned = R.rot90(turned, 1, 224)
    assert np.allclose(R.corners(turned), R.corners(rows))
    assert np.allclose(R.rot90(rows, 4, 224)[:, :2], rows[:, :2])


def test_rotation_preserves_area_and_zoom_scales_it():
    rows = random_rows(50)
    assert np.allclose(R.area(R.rot90(rows, 3, 224)), R.area(rows))
    assert np.allclose(R.area(R.zoom(rows, 0.8, 224)), R.area(rows) / 0.64)


def test_zoom_then_inverse_zoom_is_identity():
    rows = random_rows(100)
    back = R.zoom(R.zoom(rows, 0.6, 224), 1 / 0.6, 224)
    assert np.allclose(back, rows)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_rot90_moves_rectangles_as_np_rot90_moves_pixels(k):
    size = 64
    x, y = 20.3, 41.7
    moved = rot90_image(gaussian_blob(size, x, y), k)
    expected = R.rot90([[x, y, 0, 10, 5]], k, size)[0]
    assert blob_centroid(moved) == pytest.approx((expected[0], expected[1]), abs=1e-6)
    # the rectangle's corners follow the same pixels
    for corner in R.corners([[x, y, 25, 10, 5]])[0]:
        img = rot90_image(gaussian_blob(size, *corner), k)
        new_corners = R.corners(R.rot90([[x, y, 25, 10, 5]], k, size))[0]
        assert np.min(np.linalg.norm(new_corners - blob_centroid(img), axis=1)) < 1e-6


@pytest.mark.parametrize("factor", [0.6, 0.75, 0.9])
def test_zoom_moves_rectangles_as_zoom_image_moves_pixels(factor):
    size = 96
    x, y = 40.2, 58.9
    zoomed = zoom_image(gaussian_blob(size, x, y, sigma=3.0), factor)
    expected = R.zoom([[x, y, 0, 10, 5]], factor, size)[0]
    assert blob_centroid(zoomed) == pytest.approx((expected[0], expected[1]), abs=0.05)


def test_scale_to_benchmark_resolution():
    rows = np.array([[575.0, 521.69834, 90.0, 131.095, 26.3213]])
    scaled = R.scale(rows, 224 / 1024)
    assert np.allclose(
        scaled[0], [575 * 0.21875, 521.69834 * 0.21875, 90.0, 131.095 * 0.21875, 26.3213 * 0.21875]
    )


def test_as_rows_rejects_bad_shapes():
    with pytest.raises(ValueError):
        R.as_rows(np.zeros((3, 4)))
    assert R.as_rows([]).shape == (0, 5)


def test_rot90_and_zoom_are_the_plain_formulas_bit_for_bit():
    # each coordinate goes through the same float64 operations as written out here, in this order
    rng = np.random.default_rng(21)
    for _ in range(200):
        rows = rng.normal(100, 80, (int(rng.integers(0, 40)), 5)) * rng.choice(
            [1.0, 1e-30, 1e20], (1, 5)
        )
        size, k, factor = (
            float(rng.choice([224, 223.5, 7])),
            int(rng.integers(-5, 9)),
            float(rng.uniform(0.05, 1)),
        )
        turned = rows.copy()
        for _ in range(k % 4):
            turned[:, 0], turned[:, 1], turned[:, 2] = (
                turned[:, 1],
                size - turned[:, 0],
                turned[:, 2] - 90.0,
            )
        turned[:, 2] = (turned[:, 2] + 180.0) % 360.0 - 180.0
        assert R.rot90(rows, k, size).tobytes() == turned.tobytes()
        zoomed = rows.copy()
        zoomed[:, [0, 1]] = (rows[:, [0, 1]] - size / 2.0) / factor + size / 2.0
        zoomed[:, [3, 4]] = rows[:, [3, 4]] / factor
        assert R.zoom(rows, factor, size).tobytes() == zoomed.tobytes()


def test_rot90_zoom_is_rot90_then_zoom_bit_for_bit():
    # the dataset's rows take one call for both steps: it must be the two functions in turn
    rng = np.random.default_rng(22)
    for trial in range(600):
        rows = rng.normal(100, 80, (int(rng.integers(0, 40)), 5)) * rng.choice(
            [1.0, 1e-30, 1e20], (1, 5)
        )
        if trial % 3 == 0:
            rows = rows.astype(np.float32)
        size = float(rng.choice([224, 223.5, 7])) if trial % 2 else int(rng.choice([224, 97]))
        k, factor = int(rng.integers(-5, 9)), 1.0 if trial % 5 == 0 else float(rng.uniform(0.05, 1))
        expected = R.as_rows(rows)
        if k % 4:
            expected = R.rot90(expected, k, size)
        if factor != 1.0:
            expected = R.zoom(expected, factor, size)
        got = R.rot90_zoom(rows, k, factor, size)
        assert got.dtype == np.float64 and got.flags.c_contiguous and got.shape == expected.shape
        assert got.tobytes() == expected.tobytes()
    assert R.rot90_zoom(np.zeros((0, 5)), 1, 0.5, 10).shape == (0, 5)
