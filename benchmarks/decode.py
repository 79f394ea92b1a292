"""Decoding presets on the same predicted maps, and the ``grconvnet`` preset vs the public code.

Predicted maps are simulated the same way every run (``--seed``): for each of ``--images``
synthetic Jacquard-like images at 224 px (the ground truth of ``benchmarks/metric.py``),
20 of its rectangles are moved a little (centre ±3 px, angle ±8°, opening ±15 %), drawn
with :func:`~jacquard_cl_gen.grasp.draw_maps` (W = 112) and made network-like: quality
blurred (σ = 3) plus smooth noise (``--noise``), per-pixel angle noise (σ = 6°), width noise. The same
maps are then decoded and scored with

- ``canonical d=10``: the canonical preset with the peak distance of the old default (10);
- ``canonical``: the benchmark's decoding (d = 20);
- ``grconvnet``: the public code's decoding, W = 112 (the maps' own scale);
- ``grconvnet W=150``: as the public code decodes our maps (its fixed ×150);

printing 1-GA, 10-GA (the paper's: hits / 10 x images), 10-GA any (GR-ConvNet's: images
with a hit among 10) and peaks per image, and the same for the ground truth's own maps.
A second set, single rectangles with θ within 10° of ±90° and the same angle noise, gives
each preset's median angle error there.

With ``--reference`` (a checkout of skumra/robotic-grasping, ``benchmarks/reference.py``)
the public ``post_process_output`` + ``detect_grasps`` decode the same maps: the script
prints on how many images its peaks equal the ``grconvnet`` preset's (W = 150), the largest
angle and opening differences, and its scores with its own rasterised IoU.

    python benchmarks/decode.py
    python benchmarks/decode.py --reference robotic-grasping/ --images 130
"""

import argparse
import time

import numpy as np

from jacquard_cl_gen.grasp import DecodeConfig, decode_preset, draw_maps
from jacquard_cl_gen.grasp.decode import decode_batch, gaussian
from jacquard_cl_gen.grasp.metric import TEN_GRASP_K, image_successes, score_grasps

from metric import synthetic_image

SIZE = 224


def predicted_maps(rng, gt, noise):
    """Network-like ``(4, S, S)`` float32 maps near 20 of the image's ground-truth rectangles."""
    rows = gt[rng.choice(len(gt), size=min(20, len(gt)), replace=False)].copy()
    rows[:, :2] += rng.normal(0, 3.0, (len(rows), 2))
    rows[:, 2] += rng.normal(0, 8.0, len(rows))
    rows[:, 3:] *= rng.normal(1.0, 0.15, (len(rows), 1)).clip(0.5, 1.5)
    maps = draw_maps(rows, SIZE)
    quality = 0.9 * gaussian(maps.quality, 3.0, 4.0) + gaussian(
        rng.normal(0, noise, (SIZE, SIZE)), 2.0, 4.0
    )
    phi = np.arctan2(maps.sin, maps.cos) / 2 + np.deg2rad(rng.normal(0, 6.0, (SIZE, SIZE)))
    width = maps.width + rng.normal(0, 0.02, (SIZE, SIZE))
    return np.stack([quality, np.cos(2 * phi), np.sin(2 * phi), width]).astype(np.float32)


def near_vertical(rng, n):
    """``n`` single-rectangle maps with θ within 10° of ±90° and per-pixel angle noise; their θ."""
    thetas = rng.uniform(80, 100, n)
    thetas = (thetas + 90) % 180 - 90
    maps = []
    for theta in thetas:
        drawn = draw_maps(
            [[SIZE / 2 + rng.uniform(-30, 30), SIZE / 2 + rng.uniform(-30, 30), theta, 60, 24]],
            SIZE,
        )
        phi = np.arctan2(drawn.sin, drawn.cos) / 2 + np.deg2rad(rng.normal(0, 6.0, (SIZE, SIZE)))
        maps.append(
            np.stack([drawn.quality, np.cos(2 * phi), np.sin(2 * phi), drawn.width]).astype(
                np.float32
            )
        )
    return np.stack(maps), thetas


def angle_error(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + 90.0) % 180.0 - 90.0)


def public_decode(ref, maps, k):
    """Rows of the public ``post_process_output`` + ``detect_grasps`` for one image, and its Grasps."""
    import reference
    import torch

    q, ang, width = ref.post_process_output(*(torch.from_numpy(m[None]) for m in maps))
    grasps = ref.grasp.detect_grasps(q, ang, width_img=width, no_grasps=k)
    return reference.grasps_to_rows(grasps), grasps


def compare_public(ref, maps, gts, ours_150):
    """Lines: the public code against the grconvnet preset (W = 150) on the same maps."""
    import reference

    same_peaks, angle_diff, opening_diff, hits, any_hit, first_hit = 0, 0.0, 0.0, 0, 0, 0
    start = time.perf_counter()
    for image, gt, ours in zip(maps, gts, ours_150):
        rows, grasps = public_decode(ref, image, TEN_GRASP_K)
        if len(rows) == len(ours) and np.array_equal(rows[:, :2], ours[:, :2]):
            same_peaks += 1
            if len(rows):
                angle_diff = max(angle_diff, float(angle_error(rows[:, 2], ours[:, 2]).max()))
                opening_diff = max(opening_diff, float(np.abs(rows[:, 3] - ours[:, 3]).max()))
        gt_grs = reference.rectangles(ref, gt)
        success = [g.max_iou(gt_grs) > 0.25 for g in grasps]
        hits += sum(success)
        any_hit += any(success)
        first_hit += bool(success[:1] and success[0])
    seconds = time.perf_counter() - start
    n = len(maps)
    return [
        f"public post_process_output + detect_grasps vs grconvnet preset (W = 150), {n} images:",
        f"  identical peaks (same pixels, same order) on {same_peaks} of {n} images; "
        f"largest differences there: angle {angle_diff:.2e}°, opening {opening_diff:.2e} px",
        f"  public scores (its rasterised IoU, W = 150): 1-GA {100 * first_hit / n:.2f} %  "
        f"10-GA {100 * hits / (TEN_GRASP_K * n):.2f} %  10-GA any (calculate_iou_match) "
        f"{100 * any_hit / n:.2f} %   ({seconds:.1f} s)",
    ]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=130)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--noise",
        type=float,
        default=0.15,
        help="σ of the quality noise before its σ = 2 px blur "
        "(0.15: clean maps, 0.8: many false peaks)",
    )
    parser.add_argument(
        "--reference", default=None, help="checkout of skumra/robotic-grasping: compare with it too"
    )
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    gts = [synthetic_image(rng, SIZE) for _ in range(args.images)]
    maps = np.stack([predicted_maps(rng, gt, args.noise) for gt in gts])
    batch = [maps[:, i] for i in range(4)]
    configs = {
        "canonical d=10": DecodeConfig(min_distance=10, width_scale=SIZE / 2),
        "canonical": decode_preset("canonical").with_width_scale(SIZE / 2),
        "grconvnet": decode_preset("grconvnet").with_width_scale(SIZE / 2),
        "grconvnet W=150": decode_preset("grconvnet").with_width_scale(150.0),
    }
    print(
        f"{args.images} images at {SIZE} px, simulated predicted maps (seed {args.seed}, noise {args.noise})"
    )
    print(
        f"{'decoding':<24} {'1-GA':>7} {'10-GA':>7} {'10-GA any':>9} {'peaks/image':>11} {'s':>6}"
    )
    decoded = {}
    for name, config in configs.items():
        start = time.perf_counter()
        decoded[name] = decode_batch(*batch, k=TEN_GRASP_K, config=config)
        scores = score_grasps(decoded[name], gts)
        seconds = time.perf_counter() - start
        peaks = np.mean([len(d) for d in decoded[name]])
        print(
            f"{name:<24} {100 * scores['one_grasp']:7.2f} {100 * scores['ten_grasp']:7.2f} "
            f"{100 * scores['ten_grasp_any']:9.2f} {peaks:11.2f} {seconds:6.2f}"
        )
    perfect = [draw_maps(gt, SIZE) for gt in gts]
    perfect = [np.stack([m[i] for m in perfect]) for i in range(4)]
    for name in ("canonical d=10", "canonical"):
        scores = score_grasps(decode_batch(*perfect, k=TEN_GRASP_K, config=configs[name]), gts)
        print(
            f"{'perfect, ' + name:<24} {100 * scores['one_grasp']:7.2f} {100 * scores['ten_grasp']:7.2f} "
            f"{100 * scores['ten_grasp_any']:9.2f}   (the ground truth's own maps as predictions)"
        )
    changed = sum(
        not np.array_equal(a[:, :2], b[:, :2])
        for a, b in zip(decoded["canonical"], decoded["grconvnet"])
    )
    print(f"canonical and grconvnet peaks differ on {changed} of {args.images} images")

    vertical, thetas = near_vertical(
        np.random.default_rng(args.seed + 1), 200
    )  # whatever --images is
    print("200 single rectangles with θ within 10° of ±90°, per-pixel angle noise 6°: median |Δθ|")
    for name in ("canonical", "grconvnet"):
        rows = decode_batch(*(vertical[:, i] for i in range(4)), k=1, config=configs[name])
        errors = [angle_error(r[0, 2], t) if len(r) else 90.0 for r, t in zip(rows, thetas)]
        print(
            f"  {name:<10} median {np.median(errors):6.2f}°  above 30°: {np.mean(np.array(errors) > 30):.1%}"
        )

    if args.reference is not None:
        import reference

        ref = reference.load(args.reference)
        print("\n".join(compare_public(ref, maps, gts, decoded["grconvnet W=150"])))
        exact = image_successes(decoded["grconvnet W=150"], gts, k=TEN_GRASP_K)
        print(
            f"  exact IoU on the same rows: 1-GA {100 * np.mean([bool(s[:1].any()) for s in exact]):.2f} %  "
            f"10-GA {100 * sum(int(s.sum()) for s in exact) / (TEN_GRASP_K * len(gts)):.2f} %  "
            f"10-GA any {100 * np.mean([bool(s.any()) for s in exact]):.2f} %"
        )


if __name__ == "__main__":
    main()
