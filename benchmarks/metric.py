"""Exact vectorised rectangle metric vs rasterising baselines, and our maps vs the public code's.

Scores ``--images`` images x ``--grasps`` predicted grasps against all their
ground-truth rectangles with :func:`jacquard_cl_gen.grasp.metric.image_successes`
(exact polygon IoU, every angle-matching pair of every image in one vectorised pass, as
``jcl-gen score`` does) and with baselines:

- ``cv2 stand-in`` (always): written here, it does what the public GG-CNN / GR-ConvNet
  code does — for each (prediction, ground truth) pair, skip it when the angles differ by
  more than 30°, else fill both polygons on a pixel canvas and count pixels — with cv2;
- ``public code`` (with ``--reference``, a checkout of skumra/robotic-grasping, see
  ``benchmarks/reference.py``): its own ``GraspRectangle.iou`` on the same rectangles.

Prints times, ratios and the decisions each baseline disagrees on. With ``--reference``
it also draws every image's quality map with the public ``GraspRectangles.draw`` and with
our :func:`~jacquard_cl_gen.grasp.draw_maps` and prints the pixels that differ, before
and after moving each rectangle to the integer-truncated centre the public code uses.

    python benchmarks/metric.py                          # 130 synthetic images, ~100 rectangles each
    python benchmarks/metric.py --build out/             # the test set of a build (task T0 by default)
    python benchmarks/metric.py --reference robotic-grasping/
"""

import argparse
import time

import cv2
import numpy as np

from jacquard_cl_gen.grasp import draw_maps
from jacquard_cl_gen.grasp.metric import angle_difference_deg, grasp_iou, image_successes
from jacquard_cl_gen.grasp.rectangles import corners


def synthetic_image(rng, size):
    """~100 Jacquard-like ground-truth rectangles around one object, at ``size`` px."""
    count = int(rng.integers(60, 140))
    centre = rng.uniform(0.3 * size, 0.7 * size, 2)
    spread = rng.uniform(0.05, 0.15) * size
    xy = centre + rng.normal(0, spread, (count, 2))
    theta = rng.uniform(-90, 90, count)
    opening = rng.uniform(0.05, 0.25, count) * size
    jaw = rng.uniform(0.02, 0.06, count) * size
    return np.column_stack([xy, theta, opening, jaw])


def predictions_for(rng, gt, k, size):
    """``k`` predictions: perturbed ground truths (some good, some not) and a few random ones."""
    base = gt[rng.integers(0, len(gt), k)]
    noise = rng.normal(0, [0.03 * size, 0.03 * size, 15.0, 0.05 * size, 0.02 * size], (k, 5))
    pred = base + noise * rng.uniform(0.2, 2.5, (k, 1))
    wild = rng.random(k) < 0.2
    pred[wild, :2] = rng.uniform(0, size, (int(wild.sum()), 2))
    pred[:, 3:] = np.abs(pred[:, 3:]) + 1.0
    return pred


def raster_iou(a, b, size):
    """IoU of two rectangles filled on a ``size`` x ``size`` pixel canvas (cv2, 1/16 px vertices)."""
    masks = []
    for rectangle in (a, b):
        canvas = np.zeros((size, size), np.uint8)
        points = np.round(corners(rectangle[None])[0] * 16).astype(np.int32)
        cv2.fillPoly(canvas, [points], 1, lineType=cv2.LINE_8, shift=4)
        masks.append(canvas.astype(bool))
    union = np.count_nonzero(masks[0] | masks[1])
    return np.count_nonzero(masks[0] & masks[1]) / union if union else 0.0


def baseline_success(pred, gt, size):
    """Per-prediction success and the (K, M) pair decisions, one pair at a time as the public code."""
    pairs = np.zeros((len(pred), len(gt)), dtype=bool)
    rasterised = 0
    for i, p in enumerate(pred):
        for j, g in enumerate(gt):
            if abs((p[2] - g[2] + 90.0) % 180.0 - 90.0) > 30.0:
                continue
            rasterised += 1
            pairs[i, j] = raster_iou(p, g, size) > 0.25
    return pairs.any(axis=1), pairs, rasterised


def public_success(ref, pred, gt):
    """Per-prediction success and (K, M) pair decisions with the public ``GraspRectangle.iou``."""
    import reference

    pred_grs, gt_grs = reference.rectangles(ref, pred), reference.rectangles(ref, gt)
    pairs = np.array([[p.iou(g) > 0.25 for g in gt_grs] for p in pred_grs], dtype=bool).reshape(
        len(pred), len(gt)
    )
    return pairs.any(axis=1), pairs


def compare_maps(ref, gts, size):
    """Quality pixels that differ between the public drawing and ours, as printed lines."""
    import reference

    differ = differ_moved = positive = 0
    public_seconds = ours_seconds = 0.0
    for gt in gts:
        grs = reference.rectangles(ref, gt)
        start = time.perf_counter()
        public = ref.grasp.GraspRectangles(grs.grs).draw((size, size))[0] > 0
        public_seconds += time.perf_counter() - start
        start = time.perf_counter()
        ours = draw_maps(gt, size).quality > 0
        ours_seconds += time.perf_counter() - start
        # the public compact region: centre truncated to whole pixels, angle/length/width from the corners
        moved = np.array(
            [
                [c[1] + 0.5, c[0] + 0.5, -np.rad2deg(g.angle), g.length, g.width]
                for g in grs
                for c in [g.center]
            ]
        )
        ours_moved = draw_maps(moved, size).quality > 0
        positive += int(np.count_nonzero(public | ours))
        differ += int(np.count_nonzero(public != ours))
        differ_moved += int(np.count_nonzero(public != ours_moved))
    pixels = len(gts) * size * size
    rectangles = sum(len(gt) for gt in gts) / len(gts)
    return [
        f"quality maps, public GraspRectangles.draw vs draw_maps, {len(gts)} images at {size} px "
        f"({rectangles:.0f} rectangles each):",
        f"  time per image: public {1e3 * public_seconds / len(gts):.2f} ms, ours "
        f"{1e3 * ours_seconds / len(gts):.2f} ms ({public_seconds / ours_seconds:.1f}x)",
        f"  differ on {differ} pixels = {100 * differ / positive:.2f} % of the pixels positive in either "
        f"map, {100 * differ / pixels:.3f} % of all pixels",
        f"  with each rectangle moved to the public code's truncated centre: {differ_moved} pixels differ",
    ]


def load_images(args, rng):
    if args.build is None:
        gts = [synthetic_image(rng, args.size) for _ in range(args.images)]
        return gts, args.size
    from jacquard_cl_gen import data

    with data.load(args.build, args.task, "test") as split:
        gts = [np.asarray(g, np.float64) for g in split.all_grasps()][: args.images]
        return gts, split.image_size


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--build", default=None, help="build folder or .h5 (default: synthetic rectangles)"
    )
    parser.add_argument("--task", default="T0")
    parser.add_argument("--images", type=int, default=130)
    parser.add_argument("--grasps", type=int, default=10)
    parser.add_argument("--size", type=int, default=224)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--reference", default=None, help="checkout of skumra/robotic-grasping: compare with it too"
    )
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    gts, size = load_images(args, rng)
    preds = [predictions_for(rng, gt, args.grasps, size) for gt in gts]
    n_pairs = sum(len(p) * len(g) for p, g in zip(preds, gts))

    start = time.perf_counter()
    exact = image_successes(preds, gts)
    exact_seconds = time.perf_counter() - start

    start = time.perf_counter()
    baseline = [baseline_success(p, g, size) for p, g in zip(preds, gts)]
    baseline_seconds = time.perf_counter() - start

    exact_pairs = [
        (angle_difference_deg(p, g) <= 30.0) & (grasp_iou(p, g) > 0.25) for p, g in zip(preds, gts)
    ]
    pair_diff = sum(int(np.count_nonzero(e != b[1])) for e, b in zip(exact_pairs, baseline))
    grasp_diff = sum(int(np.count_nonzero(e != b[0])) for e, b in zip(exact, baseline))
    image_diff = sum(int(e[0] != b[0][0]) for e, b in zip(exact, baseline))
    rasterised = sum(b[2] for b in baseline)
    one_ga = np.mean([e[0] for e in exact]), np.mean([b[0][0] for b in baseline])

    print(
        f"{len(gts)} images x {args.grasps} predicted grasps at {size} px, {n_pairs} pairs "
        f"({rasterised} within 30° rasterised by the baseline)"
    )
    print(f"exact vectorised : {exact_seconds:8.3f} s")
    print(
        f"raster baseline  : {baseline_seconds:8.3f} s ({1e3 * baseline_seconds / max(rasterised, 1):.3f} ms per rasterised pair)"
    )
    print(f"ratio            : {baseline_seconds / exact_seconds:8.1f}x  (target >= 50x)")
    print(
        f"disagreements    : {pair_diff} of {n_pairs} pair decisions ({100 * pair_diff / n_pairs:.3f} %), "
        f"{grasp_diff} of {len(gts) * args.grasps} grasp decisions, "
        f"{image_diff} of {len(gts)} image (1-GA) decisions"
    )
    print(f"1-GA exact {100 * one_ga[0]:.2f} %  raster {100 * one_ga[1]:.2f} %")
    if args.reference is None:
        return
    import reference

    ref = reference.load(args.reference)
    start = time.perf_counter()
    public = [public_success(ref, p, g) for p, g in zip(preds, gts)]
    public_seconds = time.perf_counter() - start
    pair_diff = sum(int(np.count_nonzero(e != b[1])) for e, b in zip(exact_pairs, public))
    grasp_diff = sum(int(np.count_nonzero(e != b[0])) for e, b in zip(exact, public))
    image_diff = sum(int(e[0] != b[0][0]) for e, b in zip(exact, public))
    print(
        f"public code      : {public_seconds:8.3f} s ({1e3 * public_seconds / n_pairs:.3f} ms per pair), "
        f"ratio {public_seconds / exact_seconds:.1f}x"
    )
    print(
        f"disagreements    : {pair_diff} of {n_pairs} pair decisions ({100 * pair_diff / n_pairs:.3f} %), "
        f"{grasp_diff} of {len(gts) * args.grasps} grasp decisions, "
        f"{image_diff} of {len(gts)} image (1-GA) decisions  (public GraspRectangle.iou vs exact)"
    )
    print("\n".join(compare_maps(ref, gts, size)))


if __name__ == "__main__":
    main()
