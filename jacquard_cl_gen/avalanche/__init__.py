"""Avalanche (avalanche-lib 0.6) on a build: a benchmark, and what stock strategies need on it.

``pip install "jacquard-cl-gen[avalanche]"`` (see ``docs/your-method.md`` for a torch /
torchvision pair that imports). A stock strategy trains the reference GR-ConvNet unmodified
with four things passed to it::

    benchmark = grasp_benchmark("out", order=0)             # train / valid / test streams
    strategy = Naive(GraspModel(GraspNet(n_classes=5)), optimizer,
                     criterion=GraspCriterion(),            # the trainer's grasp loss
                     plugins=[GraspPlugin(benchmark)],      # each epoch's augmentation
                     evaluator=grasp_evaluator(benchmark))  # 1-GA, 10-GA, 10-GA-any, Ac

Importing this module imports avalanche (``import jacquard_cl_gen`` never does).
"""

try:
    import avalanche  # noqa: F401
except ImportError as exc:  # pragma: no cover - the message is the point
    raise ImportError(
        "jacquard_cl_gen.avalanche needs avalanche-lib: pip install "
        "'jacquard-cl-gen[avalanche]' (docs/your-method.md, 'With Avalanche')"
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
