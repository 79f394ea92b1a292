"""Decoding maps to grasps: round trips, the ±90° wrap, peaks and the config."""
import dataclasses

import numpy as np
import pytest

from jacquard_cl_gen.grasp import DEFAULT_DECODE, DecodeConfig, decode_grasps, draw_maps
from jacquard_cl_gen.grasp.decode import decode_batch, gaussian, gaussian_at


def angle_error(a, b):
    return abs((a - b + 90.0) % 180.0 - 90.0)


@pytest.mark.parametrize("theta", [-89.5, -75, -60, -30, -10, 0, 15, 45, 60, 80, 89.9])
@pytest.mark.parametrize("centre", [(100.3, 120.8), (70.5, 150.5), (150.9, 60.1)])
def test_single_drawn_rectangle_decodes_to_itself(theta, centre):
    grasp = [centre[0], centre[1], theta, 48.0, 16.0]
    rows = decode_grasps(*draw_maps([grasp], 224), k=1)
    assert rows.shape == (1, 5) and rows.dtype == np.float64
    x, y, got_theta, opening, jaw = rows[0]
    assert abs(x - centre[0]) <= 1.0 and abs(y - centre[1]) <= 1.0
    assert (x - 0.5) % 1 == 0 and (y - 0.5) % 1 == 0          # the peak pixel's centre
    assert angle_error(got_theta, theta) <= 1.0
    assert opening == pytest.approx(48.0, rel=0.03)
    assert jaw == pytest.approx(opening * DEFAULT_DECODE.jaw_ratio)


def test_round_trip_at_another_map_size():
    grasp = [30.2, 33.7, -35.0, 21.0, 7.0]
    rows = decode_grasps(*draw_maps([grasp], 64), k=1)
    assert np.abs(rows[0, :2] - grasp[:2]).max() <= 1.0
    assert angle_error(rows[0, 2], grasp[2]) <= 2.0
    assert rows[0, 3] == pytest.approx(21.0, rel=0.05)


def test_angle_wrap_smooths_cos_sin_not_the_angle():
    # a region whose pixels alternate between +88° and -88°: the same grasp direction (near vertical)
    size = 64
    rows, cols = np.mgrid[0:size, 0:size]
    quality = (np.hypot(cols - 32, rows - 32) < 12).astype(np.float32)
    phi = np.where((rows + cols) % 2 == 0, np.deg2rad(88.0), np.deg2rad(-88.0))
    cos, sin = np.cos(2 * phi), np.sin(2 * phi)
    width = np.full((size, size), 0.5, np.float32)
    theta = decode_grasps(quality, cos, sin, width, k=1)[0, 2]
    assert angle_error(theta, 90.0) <= 3.0
    # smoothing the decoded angle instead (the public code) would point the grasp the other way
    blurred_phi = gaussian(phi, DEFAULT_DECODE.angle_sigma * size / 224, 4.0)[32, 32]
    assert angle_error(-np.rad2deg(blurred_phi), 90.0) > 60.0


def bumps(size, peaks):
    rows, cols = np.mgrid[0:size, 0:size]
    quality = np.zeros((size, size))
    for r, c, height in peaks:
        quality = np.maximum(quality, height * np.exp(-((rows - r) ** 2 + (cols - c) ** 2) / (2 * 4.0 ** 2)))
    return quality


def test_peaks_strongest_first_threshold_and_min_distance():
    size = 224
    quality = bumps(size, [(40, 40, 0.6), (150, 60, 0.9), (150, 68, 0.85), (100, 180, 0.4), (200, 200, 0.15)])
    rest = (np.ones((size, size)), np.zeros((size, size)), np.full((size, size), 0.25))
    rows = decode_grasps(quality, *rest, k=10)
    # (smoothing lowers each bump by 4² / (4² + 2²) = 0.8)
    # the 0.85 bump lies 8 px from the 0.9 one (< d = 10): one peak; 0.15 is below the threshold
    np.testing.assert_array_equal(rows[:, :2], [[60.5, 150.5], [40.5, 40.5], [180.5, 100.5]])
    assert rows[:, 3] == pytest.approx(0.25 * 112)
    np.testing.assert_array_equal(decode_grasps(quality, *rest, k=2), rows[:2])
    assert decode_grasps(np.full((size, size), 0.19), *rest, k=10).shape == (0, 5)
    assert len(decode_grasps(quality, *rest, k=10, config=DecodeConfig(threshold=0.45))) == 2
    assert len(decode_grasps(quality, *rest, k=10, config=DecodeConfig(min_distance=2))) == 4


def test_plateau_gives_one_peak_at_its_centre():
    maps = draw_maps([[110.0, 100.0, 0.0, 120.0, 60.0]], 224)      # compact 40 x 60: a flat top
    rows = decode_grasps(*maps, k=10)
    assert len(rows) == 1
    assert abs(rows[0, 0] - 110.0) <= 1.0 and abs(rows[0, 1] - 100.0) <= 1.0


def test_width_scale_and_jaw_ratio_are_used():
    maps = draw_maps([[112, 112, 0, 48, 16]], 224, width_scale=150.0)
    config = DecodeConfig(width_scale=150.0, jaw_ratio=0.25)
    rows = decode_grasps(*maps, k=1, config=config)
    assert rows[0, 3] == pytest.approx(48.0, rel=0.03)
    assert rows[0, 4] == pytest.approx(rows[0, 3] * 0.25)
    # decoding with another W than the one trained with scales every opening (GR-ConvNet's 150 vs 112)
    wrong = decode_grasps(*maps, k=1, config=DecodeConfig(width_scale=112.0))
    assert wrong[0, 3] == pytest.approx(rows[0, 3] * 112 / 150)


def test_negative_width_predictions_decode_to_failing_zero_openings():
    from jacquard_cl_gen.grasp import grasp_success
    gt = np.array([[112, 112, 0, 48, 16]], dtype=np.float64)
    quality, cos, sin, width = draw_maps(gt, 224)
    rows = decode_grasps(quality, cos, sin, -width, k=1)
    assert rows[0, 3] == 0.0 and rows[0, 4] == 0.0
    # the mirror-image rectangle would have matched the ground truth exactly
    assert not grasp_success(rows, gt)[0]
    assert grasp_success(decode_grasps(quality, cos, sin, width, k=1), gt)[0]


def test_config_fields_scaling_and_validation():
    assert DEFAULT_DECODE.to_dict() == {
        "quality_sigma": 2.0, "angle_sigma": 2.0, "width_sigma": 1.0, "truncate": 4.0, "min_distance": 10,
        "threshold": 0.2, "jaw_ratio": 0.5, "width_scale": None, "reference_size": 224}
    with pytest.raises(dataclasses.FrozenInstanceError):
        DEFAULT_DECODE.threshold = 0.5
    assert [DEFAULT_DECODE.min_distance_at(s) for s in (224, 64, 1024, 10)] == [10, 3, 46, 1]
    assert DEFAULT_DECODE.sigma_at(2.0, 112) == 1.0
    assert DEFAULT_DECODE.width_scale_at(64) == 32.0
    assert DEFAULT_DECODE.with_width_scale(150).width_scale_at(64) == 150.0
    with pytest.raises(ValueError):
        DecodeConfig(min_distance=2.5)
    with pytest.raises(ValueError):
        decode_grasps(np.zeros((8, 8)), np.zeros((8, 8)), np.zeros((8, 8)), np.zeros((8, 9)))


def test_batch_and_determinism():
    grasps = [[[20, 30, 10, 20, 7]], [[40, 20, -50, 18, 6]]]
    maps = [draw_maps(g, 64) for g in grasps]
    batch = [np.stack([m[i] for m in maps]) for i in range(4)]
    decoded = decode_batch(*batch, k=3)
    assert len(decoded) == 2
    for rows, single in zip(decoded, maps):
        np.testing.assert_array_equal(rows, decode_grasps(*single, k=3))
        assert rows.tobytes() == decode_grasps(*single, k=3).tobytes()


def test_smoothing_at_peaks_equals_smoothing_the_whole_map():
    image = np.random.default_rng(4).random((40, 40))
    rows, cols = np.array([0, 5, 39, 20, 39]), np.array([0, 39, 39, 17, 0])   # corners: edge replication
    for sigma in (0.0, 0.6, 2.0):
        np.testing.assert_allclose(gaussian_at(image, sigma, 4.0, rows, cols),
                                   gaussian(image, sigma, 4.0)[rows, cols], rtol=0, atol=1e-12)
    # the kernel: radius int(4 sigma + 0.5), normalised, edge replicated (a constant map stays constant)
    assert gaussian(np.full((9, 9), 0.7), 2.0, 4.0) == pytest.approx(np.full((9, 9), 0.7))
