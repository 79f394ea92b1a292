"""Seconds per training step of the reference network: today's fp32 step vs the speed switches.

One step = forward, the training loss, backward and an Adam step on the same batch of real
training items (a task of the tiny build, resized to ``--size``). Every variant runs in this
process on that batch; rounds interleave the variants (so a neighbour's load hits them alike) and
the median over rounds is reported with its ratio to the baseline:

- ``fp32`` (baseline): what ``jcl-gen train`` did before the switches: NCHW, eager, float32,
  torch's default thread count;
- ``channels_last``: NHWC memory format for model and input (``--channels-last``);
- ``bf16``: ``torch.autocast(device, torch.bfloat16)`` around forward and loss
  (``--precision bf16``); weights, optimiser and gradients stay float32;
- ``bf16+channels_last``: both;
- ``threads=N``: the best of the above with ``torch.set_num_threads(N)`` (``--threads``);
- ``compile`` (``--compile``): ``torch.compile`` of the model, when it works here (first
  step, which compiles, not timed).

Usage::

    python benchmarks/train_step.py                      # tiny build at 96 px, batch 8
    python benchmarks/train_step.py --size 224 --rounds 3 --compile
    python benchmarks/train_step.py --device cuda --size 224   # on a GPU (bf16 autocast there too)
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))


def real_batch(build, size: int, batch_size: int, task: str = "T0"):
    """``batch_size`` augmented training items of ``task`` at ``size`` px, collated."""
    from jacquard_cl_gen.torch_data import GraspDataset, collate

    dataset = GraspDataset(build, task, "train", augment=True, size=size)
    items = [dataset[i % len(dataset)] for i in range(batch_size)]
    dataset.close()
    return collate(items)


def make_step(
    batch, device, *, precision: str, channels_last: bool, compile_model: bool, n_classes: int = 5
):
    """A closure running one training step with the given switches (fresh model, seeded)."""
    from jacquard_cl_gen.train.loss import grasp_loss
    from jacquard_cl_gen.train.model import GraspNet
    from jacquard_cl_gen.train.speed import SpeedSettings

    speed = SpeedSettings(precision=precision, channels_last=channels_last, compile=compile_model)
    torch.manual_seed(0)
    model = speed.prepare_model(GraspNet(n_classes=n_classes).to(device))
    optimiser = torch.optim.Adam(model.parameters(), lr=5e-5)
    x = batch["input"].to(device)
    maps, labels = batch["maps"].to(device), batch["label"].to(device)
    model.train()

    def step():
        outputs = model(x)  # the switches act inside GraspNet.forward, as in the trainer
        loss = grasp_loss(outputs, maps, labels)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        return float(loss.detach())

    return step


def timed(step, steps: int) -> float:
    start = time.perf_counter()
    for _ in range(steps):
        step()
    return (time.perf_counter() - start) / steps


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--build", type=Path, help="build folder or .h5 (default: build the tiny recipe)"
    )
    parser.add_argument("--size", type=int, default=96, help="network input size (px)")
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--steps", type=int, default=3, help="timed steps per variant and round")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--device", default="cpu")
    parser.add_argument(
        "--threads",
        type=int,
        nargs="*",
        default=[1],
        help="extra thread counts tried with the best variant",
    )
    parser.add_argument("--compile", action="store_true", help="also try torch.compile")
    parser.add_argument(
        "--main-threads",
        type=int,
        help="torch threads of the main table (default: torch's, one per core)",
    )
    args = parser.parse_args(argv)
    device = torch.device(args.device)
    if args.main_threads:
        torch.set_num_threads(args.main_threads)
    torch.use_deterministic_algorithms(True, warn_only=True)  # as the trainer runs
    default_threads = torch.get_num_threads()

    with tempfile.TemporaryDirectory(prefix="jcl-step-") as tmp:
        build = args.build
        if build is None:
            from loader import make_build

            print("building recipes/tiny.yaml from the tiny sample ...", flush=True)
            _, build = make_build(Path(tmp), 64)
        batch = real_batch(build, args.size, args.batch_size)

    variants = {
        "fp32": dict(precision="fp32", channels_last=False, compile_model=False),
        "channels_last": dict(precision="fp32", channels_last=True, compile_model=False),
        "bf16": dict(precision="bf16", channels_last=False, compile_model=False),
        "bf16+channels_last": dict(precision="bf16", channels_last=True, compile_model=False),
    }
    if args.compile:
        variants["compile"] = dict(precision="fp32", channels_last=False, compile_model=True)
        variants["bf16+channels_last+compile"] = dict(
            precision="bf16", channels_last=True, compile_model=True
        )
    steps = {}
    warmup = {}
    for name, kw in list(variants.items()):
        try:
            started = time.perf_counter()
            steps[name] = make_step(batch, device, **kw)
            steps[name]()  # warm-up (and compilation): not timed
            warmup[name] = time.perf_counter() - started
        except Exception as exc:  # e.g. torch.compile without a working C++ toolchain
            print(
                f"{name}: unavailable here ({exc.__class__.__name__}: {str(exc).splitlines()[0][:120]})"
            )
            steps.pop(name, None)
    times = {name: [] for name in steps}
    for _ in range(args.rounds):
        for name, step in steps.items():
            times[name].append(timed(step, args.steps))
    median = {name: statistics.median(t) for name, t in times.items()}
    best = min((n for n in median if n != "fp32"), key=median.get)
    for n in args.threads:
        if n == default_threads:
            continue
        torch.set_num_threads(n)
        for name in ("fp32", best):
            label = f"{name}, threads={n}"
            started = time.perf_counter()
            step = make_step(batch, device, **variants[name])
            step()
            warmup[label] = time.perf_counter() - started
            median[label] = statistics.median(timed(step, args.steps) for _ in range(args.rounds))
        torch.set_num_threads(default_threads)

    base = median["fp32"]
    print(
        f"device {device}, {default_threads} torch threads in the main table, batch {args.batch_size} at "
        f"{args.size} px, median of {args.rounds} rounds x {args.steps} steps, torch {torch.__version__}"
    )
    print(f"bf16 supported by this CPU (oneDNN): {torch.ops.mkldnn._is_mkldnn_bf16_supported()}")
    for name, value in median.items():
        print(
            f"  {name:40s} {value:7.3f} s/step   {base / value:5.2f}x vs fp32   "
            f"(first step {warmup.get(name, float('nan')):.1f} s)"
        )
    print(f"best: {min(median, key=median.get)}, {base / min(median.values()):.2f}x (target >= 2x)")


if __name__ == "__main__":
    main()
