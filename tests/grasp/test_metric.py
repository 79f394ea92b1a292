"""The exact rectangle metric against an independent oracle (shapely), and the accuracies."""

import numpy as np
import pytest

shapely = pytest.importorskip("shapely")

from jacquard_cl_gen.grasp import (
    class_accuracy,
    draw_maps,
    grasp_iou,
    grasp_success,  # noqa: E402
    one_grasp_accuracy,
    ten_grasp_accuracy,
)
from jacquard_cl_gen.grasp.decode import DEFAULT_DECODE, decode_batch  # noqa: E402
from jacquard_cl_gen.grasp.metric import (
    MAX_EXTENT_PX,
    angle_difference_deg,
    different_grasps,  # noqa: E402
    grasp_separation,
    image_successes,
    score_grasps,
    score_maps,
    ten_grasp_any_accuracy,
    valid_rectangles,
)
from jacquard_cl_gen.grasp.polygon import intersection_area  # noqa: E402
from jacquard_cl_gen.grasp.rectangles import corners  # noqa: E402


def shapely_iou(a, b):
    """IoU of every pair by shapely: (K, M)."""
    pa, pb = shapely.polygons(corners(a)), shapely.polygons(corners(b))
    inter = shapely.area(shapely.intersection(pa[:, None], pb[None, :]))
    union = shapely.area(pa)[:, None] + shapely.area(pb)[None, :] - inter
    return inter / union


def random_rows(rng, n, centre=(0, 60), size=(1, 40)):
    return np.column_stack(
        [
            rng.uniform(*centre, n),
            rng.uniform(*centre, n),
            rng.uniform(-180, 180, n),
            rng.uniform(*size, n),
            rng.uniform(*size, n),
        ]
    )


def test_iou_matches_shapely_on_thousands_of_random_pairs():
    rng = np.random.default_rng(0)
    pred, gt = random_rows(rng, 60), random_rows(rng, 80)  # 4800 pairs
    iou, reference = grasp_iou(pred, gt), shapely_iou(pred, gt)
    assert iou.shape == (60, 80) and iou.dtype == np.float64
    assert 0.2 < np.mean(reference > 0) < 0.9  # plenty of overlapping and disjoint pairs
    np.testing.assert_allclose(iou, reference, rtol=0, atol=1e-9)


def test_iou_matches_shapely_for_near_identical_and_nested_pairs():
    rng = np.random.default_rng(1)
    gt = random_rows(rng, 300)
    shifted = gt + rng.normal(0, [1.0, 1.0, 5.0, 2.0, 2.0], gt.shape)
    shifted[:, 3:] = np.abs(shifted[:, 3:]) + 0.1
    got = np.array([grasp_iou(a, b)[0, 0] for a, b in zip(shifted, gt)])
    pa, pb = shapely.polygons(corners(shifted)), shapely.polygons(corners(gt))
    inter = shapely.area(shapely.intersection(pa, pb))
    np.testing.assert_allclose(
        got, inter / (shapely.area(pa) + shapely.area(pb) - inter), atol=1e-9
    )
    assert got.min() > 0


@pytest.mark.parametrize(
    "pred, gt, expected",
    [
        ([10, 10, 17, 20, 8], [10, 10, 17, 20, 8], 1.0),  # identical
        ([10, 10, 17, 20, 8], [10, 10, 197, 20, 8], 1.0),  # half turn: same rectangle
        ([10, 10, 0, 20, 8], [100, 100, 0, 20, 8], 0.0),  # disjoint
        ([10, 10, 30, 4, 2], [10, 10, 30, 40, 20], 8 / 800),  # one inside the other
        ([0, 0, 0, 20, 4], [0, 0, 90, 20, 4], 16 / (80 + 80 - 16)),  # crossed at 90°
        ([0, 0, 0, 2, 2], [2, 0, 0, 2, 2], 0.0),  # touching edges
        ([0, 0, 0, 4, 2], [2, 0, 0, 4, 2], 4 / 12),  # collinear edges, half overlap
        ([0, 0, 0, 4, 2], [0, 1, 0, 4, 4], 8 / 16),  # collinear edge, nested
        (
            [500.0, 300.0, 12.0, 1e-3, 2e-3],
            [500.0, 300.0, 12.0, 1e-3, 2e-3],
            1.0,
        ),  # tiny, far from origin
        ([0, 0, 45, 1e5, 1e5], [0, 0, 45, 1e5, 5e4], 0.5),  # huge
    ],
)
def test_iou_degenerate_cases(pred, gt, expected):
    iou = grasp_iou(pred, gt)[0, 0]
    assert iou == pytest.approx(expected, abs=1e-9)
    assert iou == pytest.approx(
        shapely_iou(np.array([pred], float), np.array([gt], float))[0, 0], abs=1e-9
    )


def test_zero_area_rectangles_and_empty_inputs():
    assert grasp_iou([0, 0, 0, 0, 5], [0, 0, 0, 4, 5])[0, 0] == 0.0
    assert grasp_iou(np.zeros((0, 5)), [[0, 0, 0, 4, 5]]).shape == (0, 1)
    assert grasp_iou([[0, 0, 0, 4, 5]], np.zeros((0, 5))).shape == (1, 0)
    assert grasp_success([[0, 0, 0, 4, 5]], np.zeros((0, 5))).tolist() == [False]


def test_intersection_area_of_general_convex_polygons():
    square = np.array([[[0, 0], [2, 0], [2, 2], [0, 2]]], float)
    diamond = np.array([[[1, -1], [3, 1], [1, 3], [-1, 1]]], float)  # clockwise winding
    area = intersection_area(square, diamond)[0]
    assert area == pytest.approx(
        shapely.Polygon(square[0]).intersection(shapely.Polygon(diamond[0])).area
    )


@pytest.mark.parametrize(
    "theta_pred, theta_gt, diff",
    [
        (89.0, -89.0, 2.0),
        (-90.0, 90.0, 0.0),
        (10.0, 190.0, 0.0),
        (0.0, 30.0, 30.0),
        (170.0, -170.0, 20.0),
        (45.0, -45.0, 90.0),
        (-60.0, 50.0, 70.0),
    ],
)
def test_angle_difference_is_modulo_180(theta_pred, theta_gt, diff):
    got = angle_difference_deg([[0, 0, theta_pred, 1, 1]], [[0, 0, theta_gt, 1, 1]])[0, 0]
    assert got == pytest.approx(diff, abs=1e-9)


def test_success_needs_angle_within_30_inclusive():
    gt = [[50, 50, 0, 40, 20]]
    assert grasp_success([[50, 50, 30, 40, 20]], gt)[0]  # exactly 30° passes (IoU is large)
    assert not grasp_success([[50, 50, 30.5, 40, 20]], gt)[0]
    assert grasp_success([[50, 50, 179, 40, 20]], gt)[0]  # 1° modulo 180°
    assert grasp_success([[50, 50, -89, 40, 20]], [[50, 50, 89, 40, 20]])[0]  # ±90° wrap


def test_success_needs_iou_strictly_above_quarter():
    gt = [[0, 0, 0, 4, 4]]
    exactly_quarter = [[0, 0, 0, 4, 1]]  # inside: IoU = 4 / 16 = 0.25 exactly
    assert grasp_iou(exactly_quarter, gt)[0, 0] == 0.25
    assert not grasp_success(exactly_quarter, gt)[0]
    assert grasp_success([[0, 0, 0, 4, 1.01]], gt)[0]


def test_success_against_any_ground_truth():
    gt = [[10, 10, 0, 20, 10], [100, 100, 60, 20, 10]]
    pred = [[100, 100, 70, 20, 10], [10, 10, 45, 20, 10], [200, 200, 0, 20, 10]]
    assert grasp_success(pred, gt).tolist() == [True, False, False]


def test_one_and_ten_grasp_accuracy():
    gt = [np.array([[10, 10, 0, 20, 10]]), np.array([[30, 30, 0, 20, 10]])]
    good, bad = [10, 10, 0, 20, 10], [90, 90, 0, 20, 10]
    # image 0: the first grasp is bad, the second good; image 1: no grasp at all
    predictions = [np.array([bad, good]), np.zeros((0, 5))]
    assert one_grasp_accuracy(predictions, gt) == 0.0
    assert one_grasp_accuracy([np.array([good, bad]), np.zeros((0, 5))], gt) == 0.5
    assert ten_grasp_accuracy(predictions, gt) == pytest.approx(1 / 20)
    # predicting only the good grasp cannot beat predicting it among ten
    assert ten_grasp_accuracy([np.array([good]), np.zeros((0, 5))], gt) == pytest.approx(1 / 20)
    # ten copies of one good grasp are one grasp (issue 25: they scored 100 %)
    assert (
        ten_grasp_accuracy([np.array([good] * 12), np.array([[30, 30, 0, 20, 10]] * 10)], gt) == 0.1
    )
    with pytest.raises(ValueError):
        one_grasp_accuracy(predictions, gt[:1])


def test_class_accuracy_from_logits_and_labels():
    labels = np.array([0, 1, 2, 1])
    logits = np.array([[3, 1, 0], [0, 2, 1], [1, 0, 0], [0, 5, 1]], float)
    assert class_accuracy(logits, labels) == 0.75
    assert class_accuracy(np.array([0, 1, 2, 2]), labels) == 0.75


def test_score_maps_round_trip_and_constant_maps():
    rng = np.random.default_rng(3)
    size, truths, maps = 64, [], []
    for _ in range(6):
        rows = np.column_stack(
            [
                rng.uniform(16, 48, 3),
                rng.uniform(16, 48, 3),
                rng.uniform(-90, 90, 3),
                rng.uniform(14, 24, 3),
                rng.uniform(5, 8, 3),
            ]
        )
        truths.append(rows)
        maps.append(draw_maps(rows, size))
    batch = [
        np.stack([getattr(m, name) for m in maps]) for name in ("quality", "cos", "sin", "width")
    ]
    assert score_maps(*batch, truths)["one_grasp"] == 1.0
    flat = [
        np.zeros_like(batch[0]),
        np.ones_like(batch[0]),
        np.zeros_like(batch[0]),
        np.zeros_like(batch[0]),
    ]
    scores = score_maps(*flat, truths)
    assert (scores["one_grasp"], scores["ten_grasp"], scores["ten_grasp_any"]) == (0.0, 0.0, 0.0)
    assert scores["decode"]["preset"] == "canonical" and scores["decode"]["width_scale"] is None
    grconvnet = score_maps(*batch, truths, decode="grconvnet", width_scale=32.0)
    assert (
        grconvnet["decode"]["preset"] == "grconvnet" and grconvnet["decode"]["width_scale"] == 32.0
    )
    with pytest.raises(ValueError, match="unknown decode preset"):
        score_maps(*batch, truths, decode="nope")


def test_batched_successes_equal_per_image_successes():
    rng = np.random.default_rng(5)
    gts = [random_rows(rng, int(rng.integers(0, 40)), size=(3, 20)) for _ in range(25)]
    preds = [random_rows(rng, int(rng.integers(0, 12)), size=(3, 20)) for _ in range(25)]
    batched = image_successes(preds, gts, k=10)
    for pred, gt, got in zip(preds, gts, batched):
        ref_iou = shapely_iou(pred, gt) if len(pred) and len(gt) else np.zeros((len(pred), len(gt)))
        want = np.any((angle_difference_deg(pred, gt) <= 30) & (ref_iou > 0.25), axis=1)[:10]
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(grasp_success(pred, gt)[:10], want)
    assert sum(int(s.sum()) for s in batched) > 5


def test_both_readings_of_ten_grasp_accuracy():
    gt = [np.array([[30, 30, 0, 20, 10]], float)] * 2
    good, bad = [30, 30, 0, 20, 10], [90, 90, 0, 20, 10]
    predictions = [np.array([bad, good] + [bad] * 8), np.array([bad] * 3)]
    # the paper's (the benchmark's): 1 hit of 10 x 2 attempted grasps; GR-ConvNet's: 1 of 2 images has a hit
    assert ten_grasp_accuracy(predictions, gt) == pytest.approx(1 / 20)
    assert ten_grasp_any_accuracy(predictions, gt) == 0.5
    assert score_grasps(predictions, gt) == {
        "one_grasp": 0.0,
        "ten_grasp": 1 / 20,
        "ten_grasp_any": 0.5,
    }
    # only the first k count for both
    assert ten_grasp_any_accuracy([np.array([bad] * 10 + [good])] * 2, gt) == 0.0


def test_rectangles_without_positive_size_or_beyond_the_extent_fail_without_warnings():
    import warnings

    gt = np.array([[30, 30, 10, 20, 10]], float)
    rows = np.array(
        [
            [30, 30, 10, 20, 10],
            [30, 30, 10, -20, 10],
            [30, 30, 10, 20, -10],
            [30, 30, 10, -20, -10],
            [30, 30, 10, 0, 10],
            [30, 30, 10, 1e200, 10],
            [30, 30, 10, 20, 1e200],
            [1e200, 30, 10, 20, 10],
            [30, 30, 10, MAX_EXTENT_PX * 1.01, 10],
            [30, 30, 10, 1e200, 1e200],
        ]
    )
    np.testing.assert_array_equal(valid_rectangles(rows), [True] + [False] * 9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        iou = grasp_iou(rows, gt)
        success = grasp_success(rows, gt)
        assert (
            np.all(np.isfinite(iou)) and np.all(iou[1:] == 0.0) and iou[0, 0] == pytest.approx(1.0)
        )
        np.testing.assert_array_equal(success, [True] + [False] * 9)
        # the mirror images of a negative row are valid, the same rectangle: a hit
        assert grasp_success(np.abs(rows[1:4]), gt).all()
    # just inside the extent the rule changes nothing: a needle that long cannot overlap enough
    assert grasp_iou([[30, 30, 10, MAX_EXTENT_PX, 10]], gt)[0, 0] < 1e-3


# --- 10-GA counts ten *different* grasps (issue 25) -------------------------------------------------


def dense_truth(rng, n, size=224):
    """Jacquard-like ground truth: ``n`` grasp positions, each annotated with 3 jaw sizes."""
    centres = np.column_stack([rng.uniform(30, size - 30, n), rng.uniform(30, size - 30, n)])
    theta, opening = rng.uniform(-90, 90, n), rng.uniform(20, 50, n)
    return np.concatenate(
        [np.column_stack([centres, theta, opening, np.full(n, jaw)]) for jaw in (8, 12, 16)]
    )


def reference_different(rows, separation):
    """The rule one row at a time, as the decoder thins peaks: near an accepted centre -> dropped."""
    kept = []
    for x, y in np.asarray(rows, float).reshape(-1, 5)[:, :2]:
        if not any(max(abs(x - kx), abs(y - ky)) < separation for kx, ky in kept):
            kept.append((x, y))
            yield True
        else:
            yield False


def test_repeated_rows_of_a_correct_rectangle_are_one_grasp():
    rng = np.random.default_rng(11)
    gts = [dense_truth(rng, 12) for _ in range(4)]
    repeated = [np.repeat(gt[:1], 10, axis=0) for gt in gts]
    assert image_successes(repeated, gts, k=10)[0].all()  # every copy is a hit by itself
    scores = score_grasps(repeated, gts, image_size=224)
    assert scores == {"one_grasp": 1.0, "ten_grasp": 0.1, "ten_grasp_any": 1.0}
    assert ten_grasp_accuracy(repeated, gts) == 0.1 and ten_grasp_any_accuracy(repeated, gts) == 1.0
    # the same rectangle annotated with several jaw sizes (as Jacquard does) is still one position
    jaws = [gt[[0, 12, 24] * 3 + [0]] for gt in gts]
    assert ten_grasp_accuracy(jaws, gts) == 0.1


def test_near_identical_rows_are_repeats_and_the_boundary_is_exact():
    separation = grasp_separation(224)
    assert separation == 10.0 == DEFAULT_DECODE.min_distance_at(224) / 2
    base = np.array([100.0, 100.0, 0.0, 40.0, 20.0])
    shifts = [
        (0, 0),
        (separation - 1e-9, 0),
        (0, -(separation - 1e-9)),
        (9.9, 9.9),
        (separation, 0),
        (-separation, separation),
        (3, 60),
    ]
    rows = np.array([base + [dx, dy, 0, 0, 0] for dx, dy in shifts])
    got = different_grasps([rows], image_size=224)[0]
    # Chebyshev: (9.9, 9.9) is near; exactly the separation away is different; the last two are far
    # from the first but (-10, 10) is exactly 10 from (10, 0) too and (3, 60) far from both
    assert got.tolist() == [True, False, False, False, True, True, True]
    assert got.tolist() == list(reference_different(rows, separation))
    gt = [base[None]]
    # near-identical copies around a hit score like one grasp, honest far rows do not help either
    assert ten_grasp_accuracy([rows[:4]], gt) == 0.1


def test_repeats_are_judged_against_kept_rows_only_as_the_decoder_does():
    # B is 6 px from A (dropped); C is 12 from A and 6 from B: C is kept, since B was never a grasp
    rows = np.array([[50, 50, 0, 30, 10], [56, 50, 0, 30, 10], [62, 50, 0, 30, 10]], float)
    assert different_grasps([rows])[0].tolist() == [True, False, True]


def test_vectorised_rule_equals_the_row_by_row_rule_on_random_clusters():
    rng = np.random.default_rng(12)
    for size in (64, 224, 448):
        separation = grasp_separation(size)
        preds = []
        for _ in range(40):
            k = int(rng.integers(0, 14))
            centre = rng.uniform(0, size, 2)
            xy = centre + rng.normal(0, 1.2 * separation, (k, 2))  # clusters: many near pairs
            xy[rng.random(k) < 0.1] = np.nan  # a few rows with no centre
            preds.append(np.column_stack([xy, rng.uniform(-90, 90, (k, 1)), np.full((k, 2), 10.0)]))
        got = different_grasps(preds, image_size=size, k=10)
        for pred, flags in zip(preds, got):
            want = list(reference_different(pred[:10], separation))
            assert flags.tolist() == want
        assert 0.2 < np.mean(np.concatenate(got)) < 0.9  # both kinds of row present


def test_rows_without_a_finite_centre_block_nothing():
    rows = np.array(
        [
            [np.nan, 50, 0, 30, 10],
            [50, 50, 0, 30, 10],
            [np.inf, np.inf, 0, 30, 10],
            [50, 50, 0, 30, 10],
        ]
    )
    assert different_grasps([rows])[0].tolist() == [True, True, True, False]


def test_genuinely_different_rows_score_exactly_as_before():
    rng = np.random.default_rng(13)
    gts = [dense_truth(rng, 40) for _ in range(30)]
    preds = []
    for gt in gts:
        # ten rows on a 12-px grid around the image: Chebyshev >= 12 > 10 apart, some hits, some misses
        grid = np.stack(np.meshgrid(np.arange(5) * 12 + 60, np.arange(2) * 12 + 60), -1).reshape(
            -1, 2
        )
        rows = gt[rng.choice(len(gt), 10)].copy()
        rows[:, :2] = np.where(
            rng.random((10, 1)) < 0.5, rows[:, :2], grid + rng.uniform(0, 1, (10, 2))
        )
        preds.append(rows[np.argsort(rows[:, 0])])
    plain = image_successes(preds, gts, k=10)
    distinct = different_grasps(preds, 224, k=10)
    before = sum(int(s.sum()) for s, d in zip(plain, distinct) if d.all()) / (
        10 * sum(d.all() for d in distinct)
    )
    kept = [p for p, d in zip(preds, distinct) if d.all()]
    kept_gts = [g for g, d in zip(gts, distinct) if d.all()]
    assert len(kept) >= 10
    assert ten_grasp_accuracy(kept, kept_gts) == before
    assert ten_grasp_accuracy(kept, kept_gts) == sum(
        int(s.sum()) for s in image_successes(kept, kept_gts, k=10)
    ) / (10 * len(kept))
    assert 0 < before < 1


def test_decoded_peaks_are_always_different_so_the_maps_path_is_unchanged():
    rng = np.random.default_rng(14)
    for size in (64, 224):
        gts = [dense_truth(rng, 15, size) for _ in range(6)]
        maps = [draw_maps(gt, size) for gt in gts]
        batch = [
            np.stack([getattr(m, name) for m in maps])
            for name in ("quality", "cos", "sin", "width")
        ]
        noisy = [batch[0] + rng.uniform(0, 0.5, batch[0].shape).astype(np.float32)] + batch[1:]
        for config in (
            DEFAULT_DECODE,
            DEFAULT_DECODE.__class__(
                angle_smoothing="angle", exclude_border=True, plateau="skimage"
            ),
        ):
            for quality in (batch[0], noisy[0]):
                decoded = decode_batch(quality, *batch[1:], k=10, config=config)
                assert all(d.all() for d in different_grasps(decoded, size, k=10))
                plain = image_successes(decoded, gts, k=10)
                scores = score_maps(quality, *batch[1:], gts, config)
                assert scores["ten_grasp"] == sum(int(s.sum()) for s in plain) / (10 * len(gts))
                assert scores["ten_grasp_any"] == sum(bool(s.any()) for s in plain) / len(gts)
        # noisy maps give ten peaks an image; each is a different grasp whatever it hits
        assert all(len(d) == 10 for d in decode_batch(noisy[0], *batch[1:], k=10))


def test_a_decoder_closer_than_the_separation_is_held_to_it_on_the_maps_path():
    rng = np.random.default_rng(15)
    size = 224
    gts = [dense_truth(rng, 30, size) for _ in range(4)]
    maps = [draw_maps(gt, size) for gt in gts]
    batch = [
        np.stack([getattr(m, name) for m in maps]) for name in ("quality", "cos", "sin", "width")
    ]
    batch[0] = batch[0] + rng.uniform(0, 0.3, batch[0].shape).astype(np.float32)
    close = DEFAULT_DECODE.__class__(min_distance=4)  # peaks 4 px apart: repeats by the rule
    decoded = decode_batch(*batch, k=10, config=close)
    flags = [
        s & d
        for s, d in zip(image_successes(decoded, gts, k=10), different_grasps(decoded, size, k=10))
    ]
    assert not all(d.all() for d in different_grasps(decoded, size, k=10))
    assert score_maps(*batch, gts, close)["ten_grasp"] == sum(int(f.sum()) for f in flags) / 40


def test_grasps_decoded_at_any_network_size_and_scaled_to_the_build_stay_different():
    # jcl-gen predict decodes at the network size S and scales rows by B / S: the decoder's rounded d
    # at S lands at least half the build's d apart, for every image size and network size accepted
    for build in range(8, 1025):
        for size in range(4, 1025, 4):
            closest = DEFAULT_DECODE.min_distance_at(size) * (build / size)
            assert closest >= grasp_separation(build), (build, size)
    # and on real decoded rows: noisy maps at 32 and 128 px, scaled to 64 and 224 px builds
    rng = np.random.default_rng(16)
    for size, build in ((32, 64), (128, 224), (48, 64)):
        quality = rng.uniform(0, 1, (5, size, size)).astype(np.float32)
        ones, zeros = np.ones_like(quality), np.zeros_like(quality)
        rows = decode_batch(quality, ones, zeros, ones * 0.2, k=10)
        scaled = [r * [build / size, build / size, 1, build / size, build / size] for r in rows]
        assert all(d.all() for d in different_grasps(scaled, build, k=10))


def test_separation_follows_the_image_size():
    assert [grasp_separation(s) for s in (8, 64, 224, 448)] == [0.5, 3.0, 10.0, 20.0]
    rows = np.array([[100, 100, 0, 40, 20], [115, 100, 0, 40, 20]], float)
    assert different_grasps([rows], image_size=224)[0].tolist() == [True, True]
    assert different_grasps([rows], image_size=448)[0].tolist() == [True, False]
    assert different_grasps([], image_size=224) == [] and different_grasps([np.zeros((0, 5))])[
        0
    ].shape == (0,)
