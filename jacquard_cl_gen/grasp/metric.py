"""The rectangle metric (Jiang et al. 2011) with exact IoU, and the grasp accuracies.

A predicted grasp succeeds when some ground-truth rectangle of its image has
an angle difference of at most 30° (modulo 180°) **and** an IoU strictly above
0.25. IoU is exact: the rotated rectangles are intersected as convex polygons
(:mod:`jacquard_cl_gen.grasp.polygon`), vectorised over every (prediction,
ground truth) pair — of one image, or of all images at once in
:func:`image_successes`. A rectangle with an opening or jaw that is not
positive, or any value beyond :data:`MAX_EXTENT_PX`, is a failing grasp
(:func:`valid_rectangles`), whether it was decoded from maps or read from a
predictions file. 10-GA counts ten *different* grasps: a row whose centre is
closer than :func:`grasp_separation` to an earlier different row of its image
repeats it and counts as an attempted, failed grasp (:func:`different_grasps`),
on both paths. Definitions: ``docs/metrics.md``.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from ..errors import ArgumentError
from .polygon import intersection_area
from .rectangles import JAW, OPENING, THETA, X, Y, as_rows, corners
from .separation import SEPARATION_FRACTION, different_grasps, grasp_separation  # noqa: F401 (re-exported)

IOU_THRESHOLD = 0.25
ANGLE_THRESHOLD_DEG = 30.0
TEN_GRASP_K = 10
#: Rectangles with |x|, |y|, opening or jaw above this (pixels) are failing grasps, so areas never
#: overflow. No decision changes for images under 1.7e5 px: a convex set of diameter D inside a
#: strip of width w has area <= w * D, so an opening (or jaw) over 1e6 px gives IoU <= D / 1e6 < 0.25
#: against any ground truth of diameter D < 2.5e5 px; a centre beyond 1e6 px is far from the image.
MAX_EXTENT_PX = 1e6


def valid_rectangles(rows) -> np.ndarray:
    """Which rows are rectangles that can succeed: ``(K,)`` bool.

    A row is valid when its values are finite, ``opening > 0`` and ``jaw > 0``,
    and ``|x|``, ``|y|``, opening and jaw are at most :data:`MAX_EXTENT_PX`.
    Any other row has IoU 0 with everything: a failing grasp. A negative opening
    would otherwise describe the same rectangle as its absolute value and count
    as a hit; the decoder clips negative widths to 0 for the same reason.

    Examples
    --------
    >>> valid_rectangles([[10, 10, 0, 20, 10], [10, 10, 0, -20, 10], [np.nan, 10, 0, 20, 10]])
    array([ True, False, False])
    """
    rows = as_rows(rows)
    with np.errstate(invalid="ignore"):
        extent = np.abs(rows[:, [X, Y, OPENING, JAW]])
        return (
            np.isfinite(rows).all(axis=1)
            & (rows[:, OPENING] > 0)
            & (rows[:, JAW] > 0)
            & (extent <= MAX_EXTENT_PX).all(axis=1)
        )


def grasp_iou(pred, gt) -> np.ndarray:
    """Exact intersection over union of every pair of rotated rectangles.

    Parameters
    ----------
    pred : array_like, (K, 5)
        Predicted grasp rows ``x, y, theta_deg, opening, jaw`` (pixels, Jacquard convention).
    gt : array_like, (M, 5)
        Ground-truth rows of the same image, same units.

    Returns
    -------
    ndarray, (K, M) float64
        IoU in [0, 1]; 0 where either rectangle is not :func:`valid_rectangles`.

    Examples
    --------
    A rectangle against itself, against itself shifted by half its opening, and turned 90°:

    >>> gt = [[50, 50, 0, 40, 20]]
    >>> grasp_iou([[50, 50, 0, 40, 20], [70, 50, 0, 40, 20], [50, 50, 90, 40, 20]], gt).round(4)
    array([[1.    ],
           [0.3333],
           [0.3333]])
    """
    pred, gt = as_rows(pred), as_rows(gt)
    k, m = len(pred), len(gt)
    if k == 0 or m == 0:
        return np.zeros((k, m), dtype=np.float64)
    return _pair_iou(np.repeat(pred, m, axis=0), np.tile(gt, (k, 1))).reshape(k, m)


def angle_difference_deg(pred, gt) -> np.ndarray:
    """Angle difference modulo 180° of every pair, ``(K, M)`` float64 in [0, 90] degrees.

    Examples
    --------
    A grasp and its 180° turn are the same grasp:

    >>> angle_difference_deg([[0, 0, 170, 1, 1], [0, 0, 45, 1, 1]], [[0, 0, -10, 1, 1]])
    array([[ 0.],
           [55.]])
    """
    pred, gt = as_rows(pred), as_rows(gt)
    diff = pred[:, None, THETA] - gt[None, :, THETA]
    return np.abs((diff + 90.0) % 180.0 - 90.0)


def grasp_success(
    pred, gt, iou_threshold: float = IOU_THRESHOLD, angle_threshold_deg: float = ANGLE_THRESHOLD_DEG
) -> np.ndarray:
    """Which predicted grasps of one image succeed under the rectangle metric.

    Parameters
    ----------
    pred : array_like, (K, 5)
        Predicted rows (pixels at the image size, Jacquard convention).
    gt : array_like, (M, 5)
        All ground-truth rows of the image.
    iou_threshold : float
        IoU must be strictly greater than this (0.25).
    angle_threshold_deg : float
        Angle difference modulo 180° must be at most this (30°).

    Returns
    -------
    ndarray, (K,) bool
        True where some ground-truth rectangle matches both criteria.

    Examples
    --------
    IoU 1/3 > 0.25 at 0°, then the same rectangle at 40° (angle fails), then one far away:

    >>> gt = [[50, 50, 0, 40, 20]]
    >>> grasp_success([[70, 50, 0, 40, 20], [50, 50, 40, 40, 20], [150, 50, 0, 40, 20]], gt)
    array([ True, False, False])
    """
    return image_successes(
        [pred], [gt], iou_threshold=iou_threshold, angle_threshold_deg=angle_threshold_deg
    )[0]


def _pair_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of rectangle ``a[i]`` with ``b[i]`` for every i, ``(P,)`` float64."""
    nonzero = valid_rectangles(a) & valid_rectangles(b)
    # invalid rows are replaced by a unit square before any arithmetic: no overflow, no NaN
    a, b = (np.where(nonzero[:, None], r, [0.0, 0.0, 0.0, 1.0, 1.0]) for r in (a, b))
    area_a, area_b = a[:, OPENING] * a[:, JAW], b[:, OPENING] * b[:, JAW]
    # rectangles whose circumscribed circles are apart cannot meet: exactly 0, no clipping needed
    reach = (
        (np.hypot(a[:, OPENING], a[:, JAW]) + np.hypot(b[:, OPENING], b[:, JAW])) / 2 * (1 + 1e-9)
    )
    near = np.hypot(a[:, X] - b[:, X], a[:, Y] - b[:, Y]) <= reach
    clip = nonzero & near
    inter = np.zeros(len(a), dtype=np.float64)
    if clip.any():
        inter[clip] = intersection_area(corners(a[clip]), corners(b[clip]))
    inter = np.minimum(inter, np.minimum(area_a, area_b))
    union = np.where(nonzero, area_a + area_b - inter, 1.0)
    return np.where(nonzero, inter / union, 0.0)


def _ten_grasp_flags(
    predictions: Sequence, ground_truths: Sequence, k: int, image_size: int
) -> list:
    """Per image, which of the first ``k`` rows are different *and* successful grasps."""
    successes = image_successes(predictions, ground_truths, k=k)
    return [s & d for s, d in zip(successes, different_grasps(predictions, image_size, k=k))]


def _check_lengths(predictions: Sequence, ground_truths: Sequence) -> int:
    if len(predictions) != len(ground_truths):
        raise ArgumentError(f"{len(predictions)} prediction sets for {len(ground_truths)} images")
    if len(predictions) == 0:
        raise ArgumentError("no images to score")
    return len(predictions)


def image_successes(
    predictions: Sequence,
    ground_truths: Sequence,
    k: Optional[int] = None,
    iou_threshold: float = IOU_THRESHOLD,
    angle_threshold_deg: float = ANGLE_THRESHOLD_DEG,
) -> list:
    """:func:`grasp_success` for many images, with one batched IoU over all their pairs.

    Parameters
    ----------
    predictions : sequence of array_like, each (K_i, 5)
        Predicted rows per image, strongest first.
    ground_truths : sequence of array_like, each (M_i, 5)
    k : int, optional
        Only the first ``k`` predictions of each image are scored.

    Returns
    -------
    list of ndarray, each (min(K_i, k),) bool
        Success of each row under the rectangle metric alone (a row repeating an
        earlier one succeeds when that one does; :func:`different_grasps` says
        which rows 10-GA counts).

    Examples
    --------
    >>> good, bad = [50, 50, 0, 40, 20], [150, 50, 0, 40, 20]
    >>> image_successes([[good, bad], [bad]], [[good], [good]])
    [array([ True, False]), array([False])]
    """
    _check_lengths(predictions, ground_truths)
    preds = [as_rows(p)[:k] for p in predictions]
    gts = [as_rows(g) for g in ground_truths]
    pairs = []  # (image, prediction index, gt index) of every angle-matching pair
    for image, (pred, gt) in enumerate(zip(preds, gts)):
        if len(pred) and len(gt):
            rows, cols = np.nonzero(angle_difference_deg(pred, gt) <= angle_threshold_deg)
            pairs.append((image, rows, cols))
    results = [np.zeros(len(p), dtype=bool) for p in preds]
    if not pairs:
        return results
    pred_rows = np.concatenate([preds[i][r] for i, r, _ in pairs])
    gt_rows = np.concatenate([gts[i][c] for i, _, c in pairs])
    hit = _pair_iou(pred_rows, gt_rows) > iou_threshold
    start = 0
    for image, rows, _ in pairs:
        stop = start + len(rows)
        results[image][rows[hit[start:stop]]] = True
        start = stop
    return results


def one_grasp_accuracy(predictions: Sequence, ground_truths: Sequence) -> float:
    """1-GA: fraction of images whose first (strongest) predicted grasp succeeds.

    Parameters
    ----------
    predictions : sequence of array_like, each (K_i, 5)
        Predicted rows per image, strongest first; an image with no row counts as a failure.
    ground_truths : sequence of array_like, each (M_i, 5)
        Ground-truth rows per image.

    Returns
    -------
    float
        Successes / number of images, in [0, 1].

    Examples
    --------
    >>> good, bad = [50, 50, 0, 40, 20], [150, 50, 0, 40, 20]
    >>> one_grasp_accuracy([[good, bad], [bad, good], []], [[good]] * 3)
    0.3333333333333333
    """
    n = _check_lengths(predictions, ground_truths)
    return sum(int(s.sum()) for s in image_successes(predictions, ground_truths, k=1)) / n


def ten_grasp_accuracy(
    predictions: Sequence, ground_truths: Sequence, k: int = TEN_GRASP_K, *, image_size: int = 224
) -> float:
    """10-GA: different successful grasps among the first ``k`` per image over ``k`` x number of images.

    A grasp that was not produced (fewer than ``k`` rows) counts as an attempted, failed grasp,
    so predicting fewer peaks can never raise the score; so does a row that repeats an earlier
    one of its image (:func:`different_grasps`), so ten copies of one good rectangle score 1/10.

    Parameters
    ----------
    predictions : sequence of array_like, each (K_i, 5)
        Predicted rows per image, strongest first.
    ground_truths : sequence of array_like, each (M_i, 5)
        Ground-truth rows per image.
    k : int
        Grasps attempted per image (10).
    image_size : int
        ``S`` of the images (the build's ``image_size``), which sets :func:`grasp_separation`.

    Returns
    -------
    float
        In [0, 1].

    Examples
    --------
    Ten copies of one correct rectangle are one grasp; ten rectangles 12 px apart are ten:

    >>> gt = [[x, 50, 0, 40, 20] for x in range(40, 160, 12)]
    >>> ten_grasp_accuracy([[gt[0]] * 10], [gt])
    0.1
    >>> ten_grasp_accuracy([gt], [gt])
    1.0
    """
    n = _check_lengths(predictions, ground_truths)
    flags = _ten_grasp_flags(predictions, ground_truths, k, image_size)
    return sum(int(s.sum()) for s in flags) / (k * n)


def class_accuracy(logits_or_labels, labels) -> float:
    """Ac: fraction of correct class predictions.

    Parameters
    ----------
    logits_or_labels : array_like, (N, C) float or (N,) int
        Class scores (argmax taken; ties go to the lowest class) or predicted labels.
    labels : array_like, (N,) int
        True labels.

    Returns
    -------
    float
        In [0, 1].

    Examples
    --------
    >>> class_accuracy([[0.1, 2.0], [3.0, 0.5], [1.0, 1.0]], [1, 1, 0])
    0.6666666666666666
    """
    scores = np.asarray(logits_or_labels)
    labels = np.asarray(labels).reshape(-1)
    predicted = scores.argmax(axis=1) if scores.ndim == 2 else scores.reshape(-1)
    if len(predicted) != len(labels):
        raise ArgumentError(f"{len(predicted)} class predictions for {len(labels)} labels")
    if len(labels) == 0:
        raise ArgumentError("no labels to score")
    return float(np.mean(predicted.astype(np.int64) == labels.astype(np.int64)))


def ten_grasp_any_accuracy(
    predictions: Sequence, ground_truths: Sequence, k: int = TEN_GRASP_K, *, image_size: int = 224
) -> float:
    """GR-ConvNet's reading of 10-GA: fraction of images where **any** of the first ``k`` grasps succeeds.

    This is what the public code's ``calculate_iou_match(..., no_grasps=10)`` counts. It is not the
    benchmark's 10-GA (:func:`ten_grasp_accuracy`, successes over ``k`` x images, the paper's); it is
    never below it and is at least 1-GA. Only different grasps count (:func:`different_grasps`),
    as for 10-GA: a row near an earlier one of its image is not a second attempt.

    Parameters
    ----------
    predictions, ground_truths, k, image_size
        As :func:`ten_grasp_accuracy`.

    Returns
    -------
    float
        Images with a different successful grasp among their first ``k`` rows / images, in [0, 1].

    Examples
    --------
    The second image's good row sits 4 px from its first, failing row: a repeat, not a grasp.

    >>> good, bad = [50, 50, 0, 40, 20], [150, 50, 0, 40, 20]
    >>> ten_grasp_any_accuracy([[bad, good], [[54, 50, 60, 40, 20], good]], [[good]] * 2)
    0.5
    """
    n = _check_lengths(predictions, ground_truths)
    return (
        sum(bool(s.any()) for s in _ten_grasp_flags(predictions, ground_truths, k, image_size)) / n
    )


def score_grasps(
    predictions: Sequence, ground_truths: Sequence, k: int = TEN_GRASP_K, *, image_size: int = 224
) -> dict:
    """1-GA and both readings of 10-GA of decoded grasps (each image's rows strongest first), one IoU pass.

    Parameters
    ----------
    predictions, ground_truths, k, image_size
        As :func:`ten_grasp_accuracy`.

    Returns
    -------
    dict
        ``{"one_grasp": float, "ten_grasp": float, "ten_grasp_any": float}``: ``ten_grasp`` is
        the paper's (and the benchmark's) different successes / (k x images), ``ten_grasp_any``
        GR-ConvNet's images with any (different) success among k / images.

    Examples
    --------
    >>> gt = [[x, 50, 0, 40, 20] for x in range(40, 160, 12)]
    >>> score_grasps([gt[:5], [gt[0]] * 10], [gt, gt])
    {'one_grasp': 1.0, 'ten_grasp': 0.3, 'ten_grasp_any': 1.0}
    """
    n = _check_lengths(predictions, ground_truths)
    flags = _ten_grasp_flags(predictions, ground_truths, k, image_size)
    return {
        "one_grasp": sum(bool(s[:1].any()) for s in flags) / n,
        "ten_grasp": sum(int(s.sum()) for s in flags) / (k * n),
        "ten_grasp_any": sum(bool(s.any()) for s in flags) / n,
    }


def score_maps(
    quality,
    cos,
    sin,
    width,
    ground_truths: Sequence,
    config=None,
    *,
    decode: Optional[str] = None,
    width_scale: Optional[float] = None,
) -> dict:
    """Decode a batch of predicted maps and score them: what a trainer calls on its test set.

    Parameters
    ----------
    quality, cos, sin, width : array_like, (N, S, S) float
        Predicted maps (numpy, or anything ``np.asarray`` converts, e.g. CPU tensors).
    ground_truths : sequence of array_like, each (M_n, 5)
        Ground-truth rows per image, pixels at size ``S``.
    config : DecodeConfig, optional
        Decoding parameters; :data:`~jacquard_cl_gen.grasp.decode.DEFAULT_DECODE` when None.
        Set its ``width_scale`` to the build's when that is not ``S / 2``.
    decode : str, optional
        A preset name instead of ``config``: ``"canonical"`` or ``"grconvnet"``
        (:data:`~jacquard_cl_gen.grasp.decode.PRESETS`).
    width_scale : float, optional
        ``W`` (pixels at size ``S``) the width maps were trained with; overrides the config's.

    Returns
    -------
    dict
        ``{"one_grasp", "ten_grasp", "ten_grasp_any"}`` floats (see :func:`score_grasps`) and
        ``"decode"``, the config used as :meth:`DecodeConfig.to_dict`. 1-GA uses the strongest
        of the ten decoded grasps, which is exactly the k = 1 decoding. Decoded peaks are
        :func:`different_grasps` under both presets; a custom config whose ``min_distance`` is
        under half the canonical one can yield repeats, and they fail as on the rows path.

    Examples
    --------
    The training maps of one rectangle, decoded: one grasp, so 10-GA is 1/10.

    >>> from jacquard_cl_gen.grasp.maps import draw_maps
    >>> gt = np.array([[32, 32, 0, 24, 12]], dtype=np.float64)
    >>> maps = draw_maps(gt, 64)
    >>> scores = score_maps(*(m[None] for m in maps), [gt])
    >>> scores["one_grasp"], scores["ten_grasp"], scores["decode"]["preset"]
    (1.0, 0.1, 'canonical')
    """
    from .decode import DEFAULT_DECODE, decode_batch, decode_preset

    if decode is not None and config is not None:
        raise ArgumentError("score_maps: give config or decode, not both")
    config = (
        decode_preset(decode)
        if decode is not None
        else (DEFAULT_DECODE if config is None else config)
    )
    if width_scale is not None:
        config = config.with_width_scale(width_scale)
    quality = np.asarray(quality)
    decoded = decode_batch(quality, cos, sin, width, k=TEN_GRASP_K, config=config)
    return {
        **score_grasps(decoded, ground_truths, image_size=quality.shape[-1]),
        "decode": config.to_dict(),
    }
