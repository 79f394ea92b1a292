"""Speed switches of the trainer: compute precision, memory format, compilation, threads.

They change how fast a step runs, not what the run means: weights, Adam state and
gradients stay float32 whatever the precision, and every loss, decode and metric sees
float32 outputs. ``precision`` and ``channels_last`` are part of the training config
(bf16 changes the numbers a little, so it is recorded and a resume must match);
``compile`` and the thread count are run options. ``benchmarks/train_step.py``
measures each; ``docs/training.md`` ("Speed switches") has the numbers.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from .config import TrainError

PRECISIONS = ("fp32", "bf16")


def bf16_supported(device: torch.device) -> bool:
    """Whether bf16 autocast has fast kernels here (CPU: oneDNN with AVX512-BF16/AMX; CUDA: sm80+)."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


@dataclass(frozen=True)
class SpeedSettings:
    """How the network computes.

    Attributes
    ----------
    precision : {"fp32", "bf16"}
        ``bf16``: forward passes (training, evaluation, the old models of LwF/PodNet) run
        under ``torch.autocast(dtype=torch.bfloat16)``; outputs are cast back to float32.
    channels_last : bool
        Model and input in NHWC memory format (oneDNN's and cuDNN's preferred layout).
    compile : bool
        ``torch.compile`` the model in place (its state_dict keys are unchanged).
    """

    precision: str = "fp32"
    channels_last: bool = False
    compile: bool = False

    def __post_init__(self):
        if self.precision not in PRECISIONS:
            raise TrainError(
                f"option precision must be one of {', '.join(PRECISIONS)}, got {self.precision!r}"
            )

    def prepare_model(self, model: torch.nn.Module) -> torch.nn.Module:
        """Apply the switches to a :class:`~.model.GraspNet` in place; returns it."""
        model.autocast_dtype = torch.bfloat16 if self.precision == "bf16" else None
        model.channels_last = bool(self.channels_last)
        if self.channels_last:
            model.to(memory_format=torch.channels_last)
        if self.compile:
            model.compile()
        return model


def check_precision(precision: str, device: torch.device) -> None:
    """Refuse bf16 where this device has no bf16 kernels (it would be slower, not faster)."""
    if precision == "bf16" and not bf16_supported(device):
        raise TrainError(
            f"--precision bf16: this {device.type.upper()} has no fast bf16 kernels "
            f"(needs AVX512-BF16/AMX on CPU, compute capability 8.0+ on CUDA); "
            f"use --precision fp32"
        )


def default_threads() -> tuple[int, str]:
    """The thread count a run uses when none is given, and why (one line).

    torch's own default is one thread per physical core, also when other jobs keep those
    cores busy; OpenMP threads then mostly wait for each other (``jcl-gen train --quick``
    took 13 min at 2 threads on 2 busy cores, 58 s at 1; docs/training.md). The rule: the
    CPUs this process may run on (``os.sched_getaffinity``), less the 1-minute load average
    (rounded), at least 1 and at most torch's default. An idle laptop gets torch's default;
    a shared, busy machine gets what is free.
    """
    cpus = (
        len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    )
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # not on this platform
        load = 0.0
    threads = max(1, min(torch.get_num_threads(), cpus - int(load + 0.5)))
    return threads, f"{cpus} CPUs, load average {load:.1f}"


def set_threads(threads) -> str:
    """``torch.set_num_threads``; None applies :func:`default_threads`. Returns a status line."""
    if threads is None:
        threads, why = default_threads()
        torch.set_num_threads(threads)
        return f"torch threads: {threads} ({why}; --threads N to choose)"
    if threads < 1:
        raise TrainError(f"--threads must be >= 1, got {threads}")
    torch.set_num_threads(int(threads))
    return f"torch threads: {int(threads)}"
