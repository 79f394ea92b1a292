"""The one training loop: tasks in order, method hooks, best-val selection, tests.

:func:`train_run` is what ``jcl-gen train`` calls. It runs the steps of
``train/steps.py`` over one :class:`~.steps.Run`: prepare, resume, then per task
(position i, :func:`~.steps.train_task`):

1. ``before_task``; a fresh Adam (lr ``config.lr``), lr × ``lr_decay`` per epoch;
2. ``epochs`` epochs over the task's (augmented) training set, each step
   ``batch_loss`` → backward → ``after_backward`` → step → ``after_step``
   (``train/epochs.py``);
3. after each epoch, 1-GA on the current task's validation set; the weights of
   the best epoch (first best on ties) are restored;
4. ``after_task``; test on every task of the order → row i of the 1-GA,
   10-GA and Ac matrices; checkpoint;

and finally finish: the final validation, the weights, the result and timing files.

A checkpoint is also written after every epoch (``train/checkpoint.py``; its content is
``train/state.py``'s :class:`~.state.Checkpoint`), with everything the rest of the task
depends on, so that a run killed or preempted anywhere loses at most the epoch it was in,
and a resumed run writes the same result file, byte for byte, as an uninterrupted one.
Wall-clock measurements, which differ between any two runs, are kept out of the result file:
they go to ``<out>/timing/<name>.json``.

:func:`train_run` also takes the safety steps of ``jcl-gen train``, so that a Python caller
gets them too: the torch thread count (``threads``), the output checks before any work (a
results folder that is not a folder, an output name holding a non-regular file), SIGTERM and
SIGHUP unwinding as Ctrl-C does (unless the caller already handles the stop signals, as a
sweep job does), and a results folder made for a run that fails removed again while empty.
"""

import signal
from contextlib import nullcontext
from pathlib import Path
from typing import Callable, Optional

from .. import fileio
from ..progress import echo
from ..signals import StopSignals
from .checkpoint import checkpoint_path
from .config import TrainConfig, TrainError, describe_profile
from .epochs import RunClock, fit_task, preload, rng_state, set_rng_state, train_epoch
from .steps import (
    WEIGHTS_CHOICES,
    finish_run,
    prepare_run,
    resolve_device,
    resume_run,
    timing_path,
    train_task,
)
from .weights import weights_path

__all__ = [
    "WEIGHTS_CHOICES",
    "RunClock",
    "check_run_outputs",
    "fit_task",
    "preload",
    "resolve_device",
    "rng_state",
    "set_rng_state",
    "stop_signals",
    "timing_path",
    "train_epoch",
    "train_run",
    "use_threads",
]


def check_run_outputs(out_dir, name: str) -> None:
    """Refuse, before any work, a results folder that is not a folder and an output name (the
    result, the checkpoint, the weights) that holds anything but a regular file."""
    fileio.check_output_folder(out_dir, "results", TrainError)
    outputs = [Path(out_dir) / f"{name}.json", checkpoint_path(out_dir, name)]
    fileio.check_outputs(outputs + [weights_path(out_dir, name)], "training output", TrainError)


def stop_signals():
    """:class:`~jacquard_cl_gen.signals.StopSignals`, unless the caller handles the stop
    signals already (a CLI command, a sweep job that leaves SIGTERM to its scheduler)."""
    handler = signal.getsignal(signal.SIGINT)
    if isinstance(getattr(handler, "__self__", None), StopSignals):
        return nullcontext()
    return StopSignals()


def use_threads(threads) -> None:
    """``threads``: None leaves torch's thread count alone; ``"auto"`` takes the CPUs free for
    this process (:func:`.speed.default_threads`); a number sets it. The choice is printed."""
    if threads is None:
        return
    from .speed import set_threads

    echo(set_threads(None if threads == "auto" else threads))


def train_run(
    build,
    config: TrainConfig,
    out_dir,
    *,
    device: str = "auto",
    workers: int = 0,
    name: Optional[str] = None,
    on_task_end: Optional[Callable[[int], None]] = None,
    extra: Optional[dict] = None,
    compile: bool = False,
    weights: str = "final",
    cache: bool = False,
    init=None,
    on_epoch_end: Optional[Callable[[int, int], None]] = None,
    threads=None,
) -> dict:
    """Train one method on one task order of a build; write ``<out_dir>/<name>.json``.

    Parameters
    ----------
    build : str or Path
        Build folder or ``.h5``.
    config : TrainConfig
    out_dir : str or Path
        Results folder (made if missing, removed again if the run fails while it is empty);
        the checkpoint ``.<name>.ckpt`` lives there until the run ends.
    device : {"auto", "cpu", "cuda", "cuda:N"}
    workers : int
        DataLoader worker processes; results do not depend on it.
    name : str, optional
        File stem; default ``config.run_name()``.
    on_task_end, on_epoch_end : callable(position) and callable(position, epoch), optional
        Called after each task's / epoch's checkpoint is written (tests interrupt runs there).
    extra : dict, optional
        Merged into the result JSON (e.g. the λ grid that chose the config).
    compile, cache : bool
        ``torch.compile`` the network (``train/speed.py``); keep decoded arrays in memory
        (``GraspDataset(cache=True)``). Speed switches: results do not depend on them.
    weights : {"final", "tasks", "none"}
        Save the final weights as ``<out_dir>/<name>.weights.pt`` (``train/weights.py``);
        ``tasks`` also after each task (``<name>.after<i>.weights.pt``).
    init : str or Path, optional
        A GR-ConvNet state dict to start from (:func:`~.weights.load_init`); its sha256 is
        part of the run's identity and recorded under ``init``.
    threads : None, "auto" or int
        torch's thread count (:func:`use_threads`; ``jcl-gen train`` passes ``"auto"``).

    Returns
    -------
    dict
        The result, as written, plus ``total_seconds`` (from the timing file).
    """
    name = name or config.run_name()
    use_threads(threads)
    check_run_outputs(out_dir, name)
    with stop_signals(), fileio.output_folder(out_dir, "results", TrainError):
        run = prepare_run(
            build, config, out_dir, device=device, workers=workers, name=name,
            compile=compile, weights=weights, cache=cache, init=init, extra=extra,
            on_task_end=on_task_end, on_epoch_end=on_epoch_end,
        )  # fmt: skip
        resume_run(run)
        echo(f"{name}: {describe_profile(config)}")
        clock = RunClock((len(run.stages) - run.start) * config.epochs)
        for position in range(run.start, len(run.stages)):
            train_task(run, position, clock)
        return finish_run(run)
