"""End an Avalanche run with the benchmark's result file (what ``jcl-gen report`` reads).

:class:`ResultPlugin` does after each training experience what ``jcl-gen train`` does after
each task: it evaluates the model on the current task's validation set and on the test set of
every task of the order (through ``strategy.eval``, as Avalanche's own periodic evaluation
does, so the strategy's evaluator logs those evaluations too), hands the row to a
:class:`jacquard_cl_gen.score.recorder.Recorder`, and after the last experience writes the
recorder's result file (``producer: "avalanche"``): the ``one_grasp``, ``ten_grasp``,
``ten_grasp_any`` and ``class_accuracy`` matrices, the validation curve and the provenance.
The scores are :class:`~.metrics.GraspMetrics`' (``jcl-gen score``'s).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Optional

from avalanche.core import SupervisedPlugin

from ..score.recorder import Recorder
from .metrics import GraspMetrics


class ResultPlugin(SupervisedPlugin):
    """Record an Avalanche run and write its result file after the last experience.

    Parameters
    ----------
    benchmark
        A :func:`~jacquard_cl_gen.avalanche.grasp_benchmark`; train on its ``train_stream``
        in order, one ``strategy.train(experience)`` per experience.
    path : str or Path
        The result JSON to write (a temporary name, then renamed), e.g.
        ``results/my-method-order0.json``.
    method : str, optional
        The method's name in Table 1 (default ``avalanche-<strategy class>``, lower case).
    label : str, optional
        How Table 1 and Figure 6 name it (default ``method``).
    decode : {"canonical", "grconvnet"}
        Decoding preset of the scores.
    memory : bool, optional
        Whether the method keeps past samples (Table 1's section); None: "other methods".
    profile, quick, config
        Provenance as :class:`~jacquard_cl_gen.score.recorder.Recorder` records it; ``config``
        is merged into what the plugin records of the strategy (class, batch sizes, epochs,
        optimizer, learning rate, plugins).

    Attributes
    ----------
    recorder : Recorder or None
        Made at the first experience; ``recorder.result()`` is the file's content.
    written : Path or None
        The file, once written.
    """

    def __init__(
        self,
        benchmark,
        path,
        *,
        method: Optional[str] = None,
        label: Optional[str] = None,
        decode: str = "canonical",
        memory: Optional[bool] = None,
        profile: str = "custom",
        quick: bool = False,
        config: Optional[Mapping] = None,
    ):
        super().__init__()
        self.benchmark, self.info = benchmark, benchmark.grasp_info
        self.path = Path(path)
        self.method, self.label, self.decode, self.memory = method, label, decode, memory
        self.profile, self.quick, self.config = profile, bool(quick), dict(config or {})
        self.scores = GraspMetrics(benchmark, decode=decode)  # scores our own evaluations
        self.recorder: Optional[Recorder] = None
        self.written: Optional[Path] = None
        self._recording = False

    # -- our evaluations: scored by our own GraspMetrics, whatever the strategy's evaluator ----------
    def before_eval_exp(self, strategy, **kwargs):
        if self._recording:
            self.scores.before_eval_exp(strategy)

    def after_eval_iteration(self, strategy, **kwargs):
        if self._recording:
            self.scores.after_eval_iteration(strategy)

    def after_eval_exp(self, strategy, **kwargs):
        if self._recording:
            self.scores.after_eval_exp(strategy)

    # -- one row per training experience -------------------------------------------------------
    def before_training_exp(self, strategy, **kwargs):
        self.scores.before_training_exp(strategy)
        if self.recorder is None:
            self.recorder = self._make_recorder(strategy)
        position = strategy.experience.current_experience
        if position != self.recorder.done or strategy.experience.origin_stream.name != "train":
            raise RuntimeError(
                f"ResultPlugin: train on benchmark.train_stream in order, one experience at "
                f"a time: got {strategy.experience.origin_stream.name} experience {position}, "
                f"expected train experience {self.recorder.done}"
            )

    def after_training_exp(self, strategy, **kwargs):
        position = strategy.experience.current_experience
        self._recording = True
        try:
            start = len(self.scores.records)
            strategy.eval(self.benchmark.valid_stream[position : position + 1])
            strategy.eval(self.benchmark.test_stream)
        finally:
            self._recording = False
        records = self.scores.records[start:]
        validation = next(r for r in records if r["stream"] == "valid")
        row = {r["task"]: r for r in records if r["stream"] == "test"}
        self.recorder.add_row(row, validation)
        if self.recorder.done == self.recorder.positions:
            self.written = self.recorder.write(self.path)

    def _make_recorder(self, strategy) -> Recorder:
        name = type(strategy).__name__
        optimizer = strategy.optimizer
        config = {
            "strategy": name,
            "train_mb_size": strategy.train_mb_size,
            "train_epochs": strategy.train_epochs,
            "eval_mb_size": strategy.eval_mb_size,
            "optimizer": type(optimizer).__name__,
            "lr": optimizer.param_groups[0].get("lr") if optimizer.param_groups else None,
            "plugins": [type(p).__name__ for p in strategy.plugins],
            "task_labels": self.info.task_labels,
            "augment": self.info.augment,
            "seed": self.info.seed,
            **self.config,
        }
        recorder = Recorder(
            self.info.build,
            method=self.method or f"avalanche-{name.lower()}",
            label=self.label,
            order=list(self.info.order),
            size=self.info.size,
            decode=self.decode,
            width_scale=self.info.width_scale,
            memory=self.memory,
            config=config,
            profile=self.profile,
            epochs=int(strategy.train_epochs),
            quick=self.quick,
            producer="avalanche",
        )
        return recorder
