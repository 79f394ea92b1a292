"""Samples per second of GraspDataset (augmentation + maps) vs decoding the Jacquard files each time.

The baseline does what the public GG-CNN / GR-ConvNet loaders do for every sample: decode the
1024² RGB PNG and the depth TIFF, parse grasps.txt, resize to the training size, then apply the
same augmentation, normalisation and map drawing as ours (so only the storage differs). Both run
on the same scenes in the same process; the ratio is what counts. Each pass of ours starts with
an empty HDF5 chunk cache, so every chunk is decompressed once per pass as in a real epoch.

Usage::

    python benchmarks/loader.py                         # tiny sample + recipes/tiny.yaml at 224 px
    python benchmarks/loader.py --sample DIR --build OUT_OR_H5 [--task T5 --split train]
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import yaml

from jacquard_cl_gen import data
from jacquard_cl_gen.grasp import draw_maps

ROOT = Path(__file__).resolve().parent.parent
PAPER_TRAIN_SCENES = 416  # the train split of every task in the paper


def make_build(workdir: Path, size: int) -> tuple[Path, Path]:
    """Generate the tiny sample and build recipes/tiny.yaml at ``size`` px under ``workdir``."""
    from jacquard_cl_gen.builder import build
    from jacquard_cl_gen.sample import generate_sample

    sample = Path(generate_sample(workdir / "jacquard", scale="tiny", seed=0))
    recipe = yaml.safe_load((ROOT / "recipes" / "tiny.yaml").read_text())
    recipe["image_size"] = size
    recipe_path = workdir / f"tiny-{size}.yaml"
    recipe_path.write_text(yaml.safe_dump(recipe, sort_keys=False))
    result = build(
        recipe_path,
        workdir / "out",
        jacquard_root=sample,
        metadata=sample / "metadata.csv",
        workers=1,
    )
    return sample, Path(result.h5_path)


def source_files(sample_root: Path, sample_ids: list[str]) -> list[tuple[Path, Path, Path]]:
    """(RGB.png, perfect_depth.tiff, grasps.txt) of each scene, found anywhere under the root."""
    by_name = {p.name: p for p in sample_root.rglob("*_grasps.txt")}
    files = []
    for sample_id in sample_ids:
        object_id, scene = sample_id.split("/")
        grasps = by_name[f"{scene}_{object_id}_grasps.txt"]
        stem = grasps.name[: -len("grasps.txt")]
        files.append(
            (
                grasps.with_name(stem + "RGB.png"),
                grasps.with_name(stem + "perfect_depth.tiff"),
                grasps,
            )
        )
    return files


def baseline_item(files, size: int, width_scale: float, key: str, epoch: int, maps: bool = True):
    """One sample the public way: decode, parse, resize, then our augmentation (and maps)."""
    rgb_path, depth_path, grasps_path = files
    image = cv2.cvtColor(cv2.imread(str(rgb_path), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    depth = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED).astype(np.float32)
    rows = [
        [float(v) for v in line.split(";")]
        for line in grasps_path.read_text().splitlines()
        if line.strip()
    ]
    grasps = np.asarray(rows, dtype=np.float64)
    factor = size / image.shape[0]
    image = cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA)
    depth = cv2.resize(depth, (size, size), interpolation=cv2.INTER_AREA)
    grasps[:, [0, 1, 3, 4]] *= factor
    sample = data.Sample(image, depth, np.zeros((size, size), np.uint8), 0, grasps, key)
    k, zoom = data.augmentation(0, epoch, key)
    moved = data.transform_sample(sample, rotation=k, zoom=zoom)
    x = data.network_input(moved.image, moved.depth)
    return x, (np.stack(draw_maps(moved.grasps, size, width_scale)) if maps else None)


def rates(passes: dict, count: int, repeats: int) -> dict:
    """Best samples/s of each pass over ``repeats`` rounds.

    ``passes`` maps a label to ``(run, prepare, epochs)``: ``run(epoch)`` makes every sample of
    the split once, ``prepare()`` (or None) runs untimed before each pass, and a pass runs
    ``epochs`` epochs in a row (each with its own augmentation). Each round runs every pass once
    in turn, so that a slow spell of this shared machine falls on all of them alike, and the
    ratios between them (what counts) move less than the rates.
    """
    best = dict.fromkeys(passes, np.inf)
    for round_ in range(repeats):
        for label, (run, prepare, epochs) in passes.items():
            if prepare is not None:
                prepare()
            start = time.perf_counter()
            for epoch in range(round_ * epochs, (round_ + 1) * epochs):
                run(epoch)
            best[label] = min(best[label], (time.perf_counter() - start) / epochs)
    return {label: count / seconds for label, seconds in best.items()}


def loader_rate(dataset, workers: int, passes: int, batch_size: int, repeats: int = 3) -> float:
    """Best samples/s over ``repeats`` epochs of a DataLoader as the trainer builds it (fresh
    workers per epoch), ``passes`` passes over the split per epoch so that the workers' start-up
    is counted once per epoch."""
    from torch.utils.data import DataLoader
    from jacquard_cl_gen.torch_data import collate

    order = list(range(len(dataset))) * passes
    best = 0.0
    for _ in range(repeats):
        loader = DataLoader(
            dataset, batch_size=batch_size, sampler=order, collate_fn=collate, num_workers=workers
        )
        if workers == 0:
            dataset._reader()  # open the file outside the timing, as a warm epoch does
        start = time.perf_counter()
        n = sum(len(batch["index"]) for batch in loader)
        best = max(best, n / (time.perf_counter() - start))
    return best


def shared_memory_ms(size: int, batch_size: int, repeats: int = 10) -> float:
    """Milliseconds a DataLoader worker spends handing one batch to the main process.

    A worker's batch leaves through a queue: torch moves every tensor's storage into a new
    shared-memory segment (a copy into freshly faulted pages), and the main process maps it.
    Measured on a batch's ``input`` and ``maps`` (float32, 4 planes each), best of ``repeats``.
    """
    import torch

    best = math.inf
    for _ in range(repeats):
        batch = [torch.ones(batch_size, 4, size, size) for _ in range(2)]
        start = time.perf_counter()
        for tensor in batch:
            tensor.share_memory_()
        best = min(best, time.perf_counter() - start)
    return best * 1e3


def gpu_budget(
    size: int,
    batch_size: int,
    samples_per_second: float,
    tflops: float,
    one_worker: float | None = None,
) -> None:
    """Compare the loader's time per batch with an assumed GPU training step.

    Assumption (no GPU here): a step costs the FLOPs torch counts for forward + backward of
    the network on one batch, run at ``tflops`` TFLOP/s sustained. ``one_worker``: the
    samples/s measured through a DataLoader with one worker, which makes the batches in its
    own process and hands each over to the main one (None: not measured).
    """
    import torch
    from torch.utils.flop_counter import FlopCounterMode
    from jacquard_cl_gen.train.loss import grasp_loss
    from jacquard_cl_gen.train.model import GraspNet

    model = GraspNet()
    x = torch.zeros(batch_size, 4, size, size)
    maps, labels = (
        torch.zeros(batch_size, 4, size, size),
        torch.zeros(batch_size, dtype=torch.int64),
    )
    with FlopCounterMode(display=False) as counter:
        grasp_loss(model(x), maps, labels).backward()
    flops = counter.get_total_flops()
    step = flops / (tflops * 1e12)
    batch = batch_size / samples_per_second
    print(
        f"GPU step (assumed): {flops / 1e9:.0f} GFLOP per training step of batch {batch_size} at "
        f"{size} px / {tflops:g} TFLOP/s sustained = {1e3 * step:.1f} ms; the best loader above "
        f"makes a batch in {1e3 * batch:.1f} ms: {'ready before' if batch < step else 'SLOWER than'} "
        f"the step ({step / batch:.1f}x)"
    )
    handover = shared_memory_ms(size, batch_size) / 1e3
    print(
        f"  a worker hands each batch to the main process through shared memory: "
        f"{1e3 * handover:.1f} ms measured here ({2 * batch_size * 4 * size * size * 4 / 2**20:.1f} MiB "
        f"of input and maps)"
    )
    # DataLoader workers are processes, each making whole batches and handing each over: W of
    # them, one core each, deliver a batch every (one worker's time per batch) / W seconds (the
    # assumption: one free core per worker, and a main process that keeps up). One worker's time
    # is measured where it was (its own core here, beside the main process's); otherwise it is
    # estimated as the batch plus the hand-over, which leaves out the worker's queue and pickling
    if one_worker:
        per_worker, source = batch_size / one_worker, "measured with num_workers=1"
    else:
        per_worker, source = batch + handover, "estimated: batch + hand-over"
    workers = max(1, math.ceil(per_worker / step))
    print(
        f"  one worker delivers a batch every {1e3 * per_worker:.1f} ms ({source}); with one core per "
        f"DataLoader worker (assumed), {workers} worker(s) make a batch every "
        f"{1e3 * per_worker / workers:.1f} ms, within the step"
    )


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample", type=Path, help="Jacquard-format root the build was made from")
    parser.add_argument(
        "--build", type=Path, help="build folder or .h5 (default: build the tiny recipe)"
    )
    parser.add_argument("--size", type=int, default=224, help="image size of the default build")
    parser.add_argument("--task", default="T5")
    parser.add_argument("--split", default="train")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--cached-epochs",
        type=int,
        default=8,
        help="epochs in a row per timed pass of the in-memory cache (1 epoch of the "
        "tiny split is 24 samples, ~20 ms: one pass would time little more than "
        "the caches the baseline's decoding just emptied; a real split is 416)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        nargs="*",
        default=[0, 1, 2],
        help="DataLoader num_workers to measure (with 1, the GPU budget's workers "
        "are counted from that measurement)",
    )
    parser.add_argument(
        "--loader-passes",
        type=int,
        help="passes over the split per DataLoader measurement (default: enough for "
        f"one epoch of the paper's {PAPER_TRAIN_SCENES}-scene train split, whose "
        "first batches and start-up a measurement then counts once, as training does)",
    )
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument(
        "--gpu-tflops",
        type=float,
        default=100.0,
        help="assumed sustained TFLOP/s of the GPU step (see gpu_budget)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads of this process (collate; DataLoader workers use 1)",
    )
    parser.add_argument(
        "--cv2-threads",
        type=int,
        default=1,
        help="OpenCV threads of both sides (default 1: samples/s per core, as a "
        "DataLoader worker has one; OpenCV's own default, one per core, lets "
        "the baseline's resize take a second core when it happens to be free)",
    )
    parser.add_argument(
        "--no-retain",
        action="store_true",
        help="keep glibc's malloc defaults instead of jacquard_cl_gen.torch_data."
        "retain_freed_memory() (which jcl-gen train calls): every batch then "
        "faults in fresh pages",
    )
    args = parser.parse_args(argv)
    import torch  # the dataset under test

    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.cv2_threads)
    from jacquard_cl_gen.torch_data import GraspDataset, collate, retain_freed_memory

    retained = False if args.no_retain else retain_freed_memory()

    with tempfile.TemporaryDirectory(prefix="jcl-bench-") as tmp:
        if args.build is None:
            print(
                f"building recipes/tiny.yaml at {args.size} px from the tiny sample ...", flush=True
            )
            args.sample, args.build = make_build(Path(tmp), args.size)
        elif args.sample is None:
            parser.error("--sample is needed with --build (the baseline decodes the source files)")
        dataset = GraspDataset(args.build, args.task, args.split, augment=True)
        files = source_files(args.sample, dataset.sample_ids)
        keys = [f"{args.task}/{args.split}/{sid}" for sid in dataset.sample_ids]
        count, size = len(dataset), dataset.size
        if args.loader_passes is None:
            args.loader_passes = math.ceil(PAPER_TRAIN_SCENES / count)

        def each(item):  # one pass over the split, item by item
            def run(epoch):
                for i in range(count):
                    item(i, epoch)

            return run

        def ours(i, epoch):
            dataset.set_epoch(epoch)
            return dataset[i]

        def theirs(i, epoch):
            return baseline_item(files[i], size, dataset.width_scale, keys[i], epoch)

        def ours_inputs(i, epoch):  # the same item without the map drawing both sides share
            dataset.set_epoch(epoch)
            moved = dataset.sample(i, mask=False)
            return data.network_input(moved.image, moved.depth)

        def theirs_inputs(i, epoch):
            return baseline_item(files[i], size, dataset.width_scale, keys[i], epoch, maps=False)

        def cold_chunk_cache():
            # a fresh handle per pass: HDF5's chunk cache (8 MiB per dataset in HDF5 2.0) would
            # otherwise hold this whole tiny split, unlike a real 416-scene split; not timed
            dataset.close()
            dataset._reader()

        # the in-memory cache (GraspDataset(cache=True)): identical items, no inflate after the first
        cached = GraspDataset(args.build, args.task, args.split, augment=True, cache=True)
        started = time.perf_counter()
        cached.preload()
        fill = time.perf_counter() - started
        nbytes = sum(a.nbytes for arrays in cached._cache.values() for a in arrays)

        def ours_cached(i, epoch):
            cached.set_epoch(epoch)
            return cached[i]

        def cached_batches(epoch):  # what a DataLoader's fetch does: __getitems__, then collate
            cached.set_epoch(epoch)
            for start in range(0, count, args.batch_size):
                collate(cached.__getitems__(range(start, min(start + args.batch_size, count))))

        ours(0, 0), theirs(0, 0), ours_cached(0, 0)  # warm imports alike
        print(
            f"scenes: {count} ({args.task}/{args.split}), size {size} px, "
            f"{np.mean([len(dataset.sample(i).grasps) for i in range(count)]):.0f} grasps per image, "
            f"best of {args.repeats} passes, interleaved (cached: {args.cached_epochs} epochs per pass); "
            f"OpenCV threads: {cv2.getNumThreads()}, "
            f"torch threads: {torch.get_num_threads()}; freed memory retained for the next batch "
            f"(retain_freed_memory, as jcl-gen train): {'yes' if retained else 'no'}"
        )
        # uncached passes: one epoch each, so that every chunk is inflated once per pass
        measured = rates(
            {
                "baseline": (each(theirs), None, 1),
                "baseline inputs": (each(theirs_inputs), None, 1),
                "ours": (each(ours), cold_chunk_cache, 1),
                "ours inputs": (each(ours_inputs), cold_chunk_cache, 1),
                "cached": (each(ours_cached), None, args.cached_epochs),
                "cached batches": (cached_batches, None, args.cached_epochs),
            },
            count,
            args.repeats,
        )
        items_base = measured["baseline"]
        for label, fast, slow in (
            ("items (input + maps)", "ours", "baseline"),
            ("inputs only (no maps)", "ours inputs", "baseline inputs"),
        ):
            print(f"{label}:")
            print(
                f"  baseline (decode PNG + TIFF + grasps.txt, resize, augment): {measured[slow]:8.1f} samples/s"
            )
            print(
                f"  GraspDataset (one HDF5 chunk per array, augment):           {measured[fast]:8.1f} samples/s"
            )
            print(f"  ratio: {measured[fast] / measured[slow]:.1f}x (target >= 20x)")
        print(
            f"cache=True: filled in {fill:.2f} s, {nbytes / count / 1e3:.0f} kB per scene "
            f"({nbytes / count * 416 / 1e6:.0f} MB for a 416-scene split)"
        )
        for label, key in (
            ("items", "cached"),
            (f"batches of {args.batch_size} (__getitems__ + collate)", "cached batches"),
        ):
            print(
                f"  GraspDataset(cache=True), {label + ':':42s} {measured[key]:8.1f} samples/s, "
                f"{measured[key] / items_base:.1f}x the baseline (target >= 20x)"
            )
        print(
            f"DataLoader: {args.loader_passes} passes over the split per measured epoch "
            f"({args.loader_passes * count} samples), best of {args.repeats} epochs:"
        )
        loader_rates = {}
        for workers in args.workers:
            for label, ds in (("uncached", dataset), ("cache=True", cached)):
                loader_rates[label, workers] = loader_rate(
                    ds, workers, args.loader_passes, args.batch_size, args.repeats
                )
                print(
                    f"  DataLoader batch {args.batch_size}, num_workers {workers}, {label:10s}: "
                    f"{loader_rates[label, workers]:8.1f} samples/s "
                    f"({loader_rates[label, workers] / items_base:.1f}x the baseline)"
                )
        cached.close()
        dataset.close()
        gpu_budget(
            size,
            args.batch_size,
            max([measured["cached batches"], *loader_rates.values()]),
            args.gpu_tflops,
            loader_rates.get(("cache=True", 1)),
        )


if __name__ == "__main__":
    main()
