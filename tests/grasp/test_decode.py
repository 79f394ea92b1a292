"""Decoding maps to grasps: round trips, the ±90° wrap, peaks and the config."""

import dataclasses

import numpy as np
import pytest

from jacquard_cl_gen.grasp import (
    DEFAULT_DECODE,
    PRESETS,
    DecodeConfig,
    decode_grasps,
    decode_preset,
    draw_maps,
)
from jacquard_cl_gen.grasp.decode import decode_batch, find_peaks, gaussian, gaussian_at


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
    assert (x - 0.5) % 1 == 0 and (y - 0.5) % 1 == 0  # the peak pixel's centre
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
        quality = np.maximum(
            quality, height * np.exp(-((rows - r) ** 2 + (cols - c) ** 2) / (2 * 4.0**2))
        )
    return quality


def test_peaks_strongest_first_threshold_and_min_distance():
    size = 224
    quality = bumps(
        size, [(40, 40, 0.6), (150, 60, 0.9), (150, 68, 0.85), (100, 180, 0.4), (200, 200, 0.15)]
    )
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
    maps = draw_maps([[110.0, 100.0, 0.0, 120.0, 60.0]], 224)  # compact 40 x 60: a flat top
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
        "preset": "canonical",
        "quality_sigma": 2.0,
        "angle_sigma": 2.0,
        "width_sigma": 1.0,
        "truncate": 4.0,
        "min_distance": 20,
        "threshold": 0.2,
        "jaw_ratio": 0.5,
        "width_scale": None,
        "reference_size": 224,
        "angle_smoothing": "vectors",
        "exclude_border": False,
        "plateau": "centre",
    }
    with pytest.raises(dataclasses.FrozenInstanceError):
        DEFAULT_DECODE.threshold = 0.5
    assert [DEFAULT_DECODE.min_distance_at(s) for s in (224, 64, 1024, 10)] == [20, 6, 91, 1]
    assert DEFAULT_DECODE.sigma_at(2.0, 112) == 1.0
    assert DEFAULT_DECODE.width_scale_at(64) == 32.0
    assert DEFAULT_DECODE.with_width_scale(150).width_scale_at(64) == 150.0
    with pytest.raises(ValueError):
        DecodeConfig(min_distance=2.5)
    for bad in ({"angle_smoothing": "both"}, {"plateau": "first"}, {"exclude_border": 1}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            DecodeConfig(**bad)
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
    rows, cols = (
        np.array([0, 5, 39, 20, 39]),
        np.array([0, 39, 39, 17, 0]),
    )  # corners: edge replication
    for sigma in (0.0, 0.6, 2.0):
        np.testing.assert_allclose(
            gaussian_at(image, sigma, 4.0, rows, cols),
            gaussian(image, sigma, 4.0)[rows, cols],
            rtol=0,
            atol=1e-12,
        )
    # the kernel: radius int(4 sigma + 0.5), normalised, edge replicated (a constant map stays constant)
    assert gaussian(np.full((9, 9), 0.7), 2.0, 4.0) == pytest.approx(np.full((9, 9), 0.7))


def test_threshold_is_strict_and_a_map_without_peak_gives_no_grasp():
    spike = np.zeros((40, 40))
    spike[20, 20] = 0.2
    assert find_peaks(spike, 5, 0.2, 10).shape == (0, 2)  # exactly the threshold: no peak
    spike[20, 20] = np.nextafter(0.2, 1.0)
    np.testing.assert_array_equal(find_peaks(spike, 5, 0.2, 10), [[20, 20]])
    rest = (np.ones((224, 224)), np.zeros((224, 224)), np.full((224, 224), 0.25))
    for name in PRESETS:
        # every pixel is its window's maximum: no peak (skimage), so no grasp and the image fails
        assert decode_grasps(np.full((224, 224), 0.5), *rest, k=10, config=PRESETS[name]).shape == (
            0,
            5,
        )


def test_presets_differ_only_in_the_documented_fields():
    canonical, grconvnet = decode_preset("canonical"), decode_preset("grconvnet")
    assert (
        canonical is DEFAULT_DECODE
        and canonical.preset == "canonical"
        and grconvnet.preset == "grconvnet"
    )
    differ = {k for k, v in canonical.to_dict().items() if grconvnet.to_dict()[k] != v}
    assert differ == {"preset", "angle_smoothing", "exclude_border", "plateau"}
    assert grconvnet.width_scale is None and grconvnet.with_width_scale(150).preset == "grconvnet"
    assert DecodeConfig(min_distance=10).preset == "custom"
    assert DecodeConfig.from_dict(
        grconvnet.with_width_scale(150).to_dict()
    ) == grconvnet.with_width_scale(150)
    with pytest.raises(ValueError, match="choose from canonical, grconvnet"):
        decode_preset("ggcnn")
    from jacquard_cl_gen.commands.score import DECODE_PRESETS

    assert DECODE_PRESETS == tuple(PRESETS)


def test_grconvnet_preset_smooths_the_angle_and_excludes_the_border():
    size = 64
    rows, cols = np.mgrid[0:size, 0:size]
    quality = (np.hypot(cols - 32, rows - 32) < 12).astype(np.float32)
    phi = np.where((rows + cols) % 2 == 0, np.deg2rad(88.0), np.deg2rad(-88.0))
    maps = (quality, np.cos(2 * phi), np.sin(2 * phi), np.full((size, size), 0.5))
    grconvnet = decode_preset("grconvnet")
    assert angle_error(decode_grasps(*maps, k=1)[0, 2], 90.0) <= 3.0
    assert (
        angle_error(decode_grasps(*maps, k=1, config=grconvnet)[0, 2], 90.0) > 60.0
    )  # the wrap blur
    border = bumps(224, [(5, 100, 0.9), (120, 120, 0.5)])
    rest = (np.ones((224, 224)), np.zeros((224, 224)), np.full((224, 224), 0.25))
    np.testing.assert_array_equal(
        decode_grasps(border, *rest, k=10)[:, :2], [[100.5, 5.5], [120.5, 120.5]]
    )
    np.testing.assert_array_equal(
        decode_grasps(border, *rest, k=10, config=grconvnet)[:, :2], [[120.5, 120.5]]
    )


def test_skimage_plateau_rule_takes_the_first_pixel_and_thins_by_spacing():
    maps = draw_maps([[110.0, 100.0, 0.0, 120.0, 60.0]], 224)  # compact 40 x 60: a flat top
    raw = maps.quality.astype(np.float64)
    np.testing.assert_array_equal(
        find_peaks(raw, 20, 0.2, 10), [[99, 109]]
    )  # one per plateau, at its centre
    first = find_peaks(raw, 20, 0.2, 10, exclude_border=True, plateau="skimage")
    rows, cols = np.nonzero(raw > 0)
    assert tuple(first[0]) == (rows[0], cols[0])  # the plateau's first pixel, row-major
    assert len(first) > 1  # and pixels >= d away from kept ones
    assert (
        np.abs(first[:, None] - first[None]).max(axis=2) + np.eye(len(first), dtype=int) * 99 >= 20
    ).all()


def skimage_test_maps():
    """(name, map, min_distance, k, threshold): random and drawn maps, with ties and plateaus."""
    rng = np.random.default_rng(11)
    cases = []
    for trial in range(160):
        size = int(rng.choice([17, 32, 64, 101, 224]))
        kind = trial % 6
        if kind == 0:
            image = rng.random((size, size))
        elif kind == 1:
            image = np.round(rng.random((size, size)) * 3) / 3  # many exact ties
        elif kind == 2:
            image = gaussian(rng.random((size, size)), 2.0 * size / 224, 4.0)
        elif kind == 3:
            image = rng.random((size, size)).astype(np.float32).astype(np.float64) * 0.5
        else:
            count = int(rng.integers(1, 9))
            rows = np.column_stack(
                [
                    rng.uniform(0, size, count),
                    rng.uniform(0, size, count),
                    rng.uniform(-90, 90, count),
                    rng.uniform(4, size / 2, count),
                    rng.uniform(3, size / 4, count),
                ]
            )
            image = draw_maps(rows, size).quality.astype(np.float64)  # plateaus of exactly 1.0
            if kind == 5:
                image = gaussian(image, 2.0 * size / 224, 4.0)
        cases.append(
            (
                f"{trial}-kind{kind}-{size}px",
                image,
                int(rng.integers(1, 25)),
                int(rng.choice([1, 3, 10, 40])),
                float(rng.choice([0.0, 0.2, 0.5])),
            )
        )
    cases.append(("constant", np.full((50, 50), 0.7), 5, 10, 0.2))
    cases.append(("below-threshold", np.full((50, 50), 0.1) + np.eye(50) * 0.05, 3, 10, 0.2))
    return cases


def test_grconvnet_peaks_equal_skimage_peak_local_max_on_every_test_map():
    peak_local_max = pytest.importorskip("skimage.feature").peak_local_max
    found = 0
    for name, image, distance, k, threshold in skimage_test_maps():
        ours = find_peaks(image, distance, threshold, k, exclude_border=True, plateau="skimage")
        reference = peak_local_max(
            image, min_distance=distance, threshold_abs=threshold, num_peaks=k
        )
        np.testing.assert_array_equal(ours, reference, err_msg=name)  # same pixels, same order
        found += len(ours)
    assert found > 300


def test_grconvnet_decoding_peaks_are_skimage_peaks_of_the_smoothed_map():
    peak_local_max = pytest.importorskip("skimage.feature").peak_local_max
    rng = np.random.default_rng(12)
    config = decode_preset("grconvnet").with_width_scale(150.0)
    for trial in range(12):
        count = int(rng.integers(1, 12))
        rows = np.column_stack(
            [
                rng.uniform(10, 214, count),
                rng.uniform(10, 214, count),
                rng.uniform(-90, 90, count),
                rng.uniform(20, 90, count),
                rng.uniform(8, 30, count),
            ]
        )
        quality, cos, sin, width = draw_maps(rows, 224)
        quality = quality + 0.3 * rng.random((224, 224)).astype(np.float32) * (trial % 2)
        decoded = decode_grasps(quality, cos, sin, width, k=10, config=config)
        smoothed = gaussian(quality, 2.0, 4.0)
        peaks = peak_local_max(smoothed, min_distance=20, threshold_abs=0.2, num_peaks=10)
        np.testing.assert_array_equal(decoded[:, [1, 0]] - 0.5, peaks)
        np.testing.assert_allclose(
            decoded[:, 3], gaussian(width, 1.0, 4.0)[peaks[:, 0], peaks[:, 1]] * 150
        )
        phi = gaussian(np.arctan2(sin, cos) / 2, 2.0, 4.0)[peaks[:, 0], peaks[:, 1]]
        np.testing.assert_allclose(decoded[:, 2], -np.rad2deg(phi), atol=1e-4)  # float32 atan2 here
