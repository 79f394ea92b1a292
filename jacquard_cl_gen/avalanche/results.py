"""End an Avalanche run with the benchmark's result file (what ``jcl-gen report`` reads).

:class:`ResultPlugin` does after each training experience what ``jcl-gen train`` does after
each task: it evaluates the model on the current task's validation set and on the test set of
every task of the order (through ``strategy.eval``, as Avalanche's own periodic evaluation
does, so the strategy's evaluator logs those evaluations too), hands the row to a
:class:`jacquard_cl_gen.score.recorder.Recorder`, and after the last experience writes the
recorder's result file (``producer: "avalanche"``): the ``one_grasp``, ``ten_grasp``,
``ten_grasp_any`` and ``class_accuracy`` matrices, the validation curve and the provenance.
The scores are :class:`~.metrics.GraspMetrics`' (``jcl-gen score``'s).

The evaluation runs in the plugin's ``after_training`` hook, once ``strategy.train(experience)``
has run every plugin's ``after_training_exp``: an evaluation clears the strategy's mini-batch,
loader and dataset, which other plugins still read there (MIR updates its buffer from
``strategy.mb_y``). ``JointTraining`` (one training stage over every experience it is given)
gives a joint result, a single row, as ``jcl-gen train --method offline`` does.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Optional

from avalanche.core import SupervisedPlugin

from ..score.evaluation import METRIC_NAMES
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
        self._trained: Optional[int] = None  # the experience trained, not yet recorded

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

    # -- one row per training experience, recorded once the strategy's train() has run its hooks -
    def before_training(self, strategy, **kwargs):
        if self.recorder is None:
            self.recorder = self._make_recorder(strategy)

    def before_training_exp(self, strategy, **kwargs):
        self.scores.before_training_exp(strategy)
        position = strategy.experience.current_experience
        stream = strategy.experience.origin_stream.name
        if self._trained is not None:
            raise RuntimeError(
                "ResultPlugin: train one experience per strategy.train call (the plugin "
                "evaluates after each call): for experience in benchmark.train_stream: "
                "strategy.train(experience)"
            )
        expected = 0 if self.recorder.joint else self.recorder.done
        if position != expected or stream != "train":
            raise RuntimeError(
                f"ResultPlugin: train on benchmark.train_stream in order, one experience at "
                f"a time: got {stream} experience {position}, expected train experience {expected}"
            )

    def after_training_exp(self, strategy, **kwargs):
        # noted only: an evaluation here would clear what the other plugins' after_training_exp
        # still reads of the strategy (its mini-batch, loader and dataset)
        self._trained = strategy.experience.current_experience

    def after_training(self, strategy, **kwargs):
        if self._trained is None:
            return
        position, self._trained = self._trained, None
        tasks = len(self.recorder.task_ids)
        valid = (
            self.benchmark.valid_stream[:tasks]  # a joint run: every task it trained on
            if self.recorder.joint
            else self.benchmark.valid_stream[position : position + 1]
        )
        row, validation = self._evaluate(strategy, valid, self.benchmark.test_stream[:tasks])
        self.recorder.add_row(row, validation)
        if self.recorder.done == self.recorder.positions:
            self.written = self.recorder.write(self.path)

    def _evaluate(self, strategy, valid, test) -> tuple:
        """``(test row, validation scores)``: every experience of ``test``, and those of
        ``valid`` pooled as one split."""
        self._recording = True
        try:
            start = len(self.scores.records)
            strategy.eval(valid)
            strategy.eval(test)
        finally:
            self._recording = False
        records = self.scores.records[start:]
        validation = _pooled(
            [_scores(r) for r in records if r["stream"] == "valid"],
            [len(e.dataset) for e in valid],
        )
        return {r["task"]: _scores(r) for r in records if r["stream"] == "test"}, validation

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
        joint = _joint_positions(strategy)
        order = list(self.info.order) if joint is None else [self.info.order[p] for p in joint]
        recorder = Recorder(
            self.info.build,
            method=self.method or f"avalanche-{name.lower()}",
            label=self.label,
            order=order,
            joint=joint is not None,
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


def _scores(record: Mapping) -> dict:
    """The scores of a :class:`~.metrics.GraspMetrics` record, by the core's names."""
    return {name: record[name] for name in METRIC_NAMES}


def _pooled(scores: list, counts: list) -> dict:
    """The scores of several splits as those of their concatenation (each score is a mean over
    images: the count-weighted mean; None where any is None)."""
    if len(scores) == 1:
        return scores[0]
    total = sum(counts)
    return {
        name: None
        if any(s[name] is None for s in scores)
        else sum(s[name] * n for s, n in zip(scores, counts)) / total
        for name in scores[0]
    }


def _joint_positions(strategy) -> Optional[list]:
    """The train-stream positions a ``JointTraining`` trains on together (None for any other
    strategy): the first K experiences of the stream, in order."""
    from avalanche.training import JointTraining

    if not isinstance(strategy, JointTraining):
        return None
    # JointTraining.train keeps the experiences it was given here (avalanche-lib 0.6)
    experiences = list(getattr(strategy, "_experiences", []))
    positions = [e.current_experience for e in experiences]
    names = {e.origin_stream.name for e in experiences}
    if not positions or positions != list(range(len(positions))) or names != {"train"}:
        raise RuntimeError(
            f"ResultPlugin: JointTraining records a joint run of the first K experiences of "
            f"benchmark.train_stream (strategy.train(benchmark.train_stream[:K])): got "
            f"{sorted(names)} experiences {positions}"
        )
    return positions
