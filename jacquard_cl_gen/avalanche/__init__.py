"""Avalanche (avalanche-lib 0.6) on a build: a benchmark, and what stock strategies need on it.

Installed with :func:`install_line` (``docs/your-method.md``, "Install"): the torch /
torchvision pair pinned beside avalanche-lib, so that pip cannot pick a torchvision that does
not import beside the torch it keeps. A stock strategy trains the reference GR-ConvNet
unmodified with four things passed to it::

    benchmark = grasp_benchmark("out", order=0)             # train / valid / test streams
    strategy = Naive(GraspModel(GraspNet(n_classes=5)), optimizer,
                     criterion=GraspCriterion(),            # the trainer's grasp loss
                     plugins=[GraspPlugin(benchmark)],      # each epoch's augmentation
                     evaluator=grasp_evaluator(benchmark))  # 1-GA, 10-GA, 10-GA-any, Ac

Importing this module imports avalanche (``import jacquard_cl_gen`` never does).
"""

import platform

#: avalanche-lib's release the adapter is written and tested for
AVALANCHE = "avalanche-lib==0.6.0"
#: a torch / torchvision pair that imports with it, by CPU (``platform.machine()``): x86_64's
#: is a CUDA build that runs on a CPU too (~5.5 GB), aarch64's a CPU build
TORCH_PAIRS = {
    "x86_64": "torch==2.14.1 torchvision==0.29.1",
    "aarch64": "torch==2.9.1 torchvision==0.24.1",
}


def install_line(machine=None) -> str:
    """The one pip command that installs jacquard-cl-gen with Avalanche on ``machine``
    (default this one's; another CPU gets x86_64's pair), as ``docs/your-method.md`` gives it."""
    pair = TORCH_PAIRS.get(machine or platform.machine(), TORCH_PAIRS["x86_64"])
    return f'python -m pip install "jacquard-cl-gen[avalanche]" {AVALANCHE} {pair}'


try:
    import avalanche  # noqa: F401
except ImportError as exc:  # pragma: no cover - tests/project/test_wheel.py checks the message
    raise ImportError(
        f"jacquard_cl_gen.avalanche needs avalanche-lib; install it with: {install_line()} "
        f"(in a virtual environment of its own: it replaces a CPU-only torch; "
        f"docs/your-method.md, 'With Avalanche')"
    ) from exc

from .benchmark import (  # noqa: E402
    GraspAvalancheDataset,
    GraspBenchmarkInfo,
    GraspItems,
    GraspTuple,
    batched_loader,
    grasp_benchmark,
)
from .metrics import METRICS, GraspMetrics, grasp_evaluator, grasp_metrics, score_task  # noqa: E402
from .packing import GraspTarget, split_output, split_target, target_indices  # noqa: E402
from .results import ResultPlugin  # noqa: E402
from .training import GraspCriterion, GraspModel, GraspPlugin  # noqa: E402

__all__ = [
    "install_line",
    "AVALANCHE",
    "TORCH_PAIRS",
    "grasp_benchmark",
    "GraspBenchmarkInfo",
    "GraspAvalancheDataset",
    "GraspItems",
    "GraspTuple",
    "batched_loader",
    "split_target",
    "target_indices",
    "GraspTarget",
    "GraspModel",
    "GraspCriterion",
    "GraspPlugin",
    "split_output",
    "GraspMetrics",
    "grasp_metrics",
    "grasp_evaluator",
    "score_task",
    "METRICS",
    "ResultPlugin",
]
