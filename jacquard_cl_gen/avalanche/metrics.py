"""Avalanche evaluation metrics of a grasp benchmark: 1-GA, both 10-GA readings, class accuracy.

The predicted maps of an evaluation experience are scored by the evaluation core
(:mod:`jacquard_cl_gen.score.evaluation`), which every door calls: decoded at the network size
``S`` with the preset and the W they were trained with, scored in the build's pixels against
the build's own ground truth — exactly as ``jcl-gen score`` scores the predictions file
``jcl-gen predict`` writes for the same model (tested to give the same numbers). The scores are
named by the core's vocabulary (:data:`~jacquard_cl_gen.score.evaluation.METRIC_NAMES`).

Class accuracy follows the build's class head (``docs/scenarios.md``): the class prediction is
the argmax among the classes the core allows in the evaluation's matrix cell
(:func:`~jacquard_cl_gen.score.evaluation.allowed_classes`): on a class-incremental build the
classes of the tasks trained so far, with task labels at test the evaluated task's own, every
class otherwise — as the Recorder and ``jcl-gen score`` score the same cell.
"""

from __future__ import annotations

import warnings
from typing import Optional, Sequence

import numpy as np

from avalanche.evaluation import PluginMetric
from avalanche.evaluation.metric_results import MetricValue
from avalanche.evaluation.metric_utils import get_metric_name

from ..errors import ArgumentError
from ..grasp.decode import decode_preset
from ..score import evaluation
from ..score.evaluation import METRIC_NAMES
from .benchmark import STREAMS, GraspBenchmarkInfo
from .packing import split_output, target_indices

#: metric key (:data:`~jacquard_cl_gen.score.evaluation.METRIC_NAMES`) -> name in Avalanche's
#: logs (``1-GA_Exp/eval_phase/test_stream/Exp001``)
METRICS = dict(zip(METRIC_NAMES, ("1-GA", "10-GA", "10-GA-any", "Ac")))


def score_task(
    info: GraspBenchmarkInfo,
    task_id: str,
    split: str,
    maps: np.ndarray,
    logits: Optional[np.ndarray],
    decode: str = "canonical",
    truth: Optional[evaluation.SplitTruth] = None,
    row: int = 0,
) -> dict:
    """1-GA, 10-GA (both readings) and Ac of one task's predicted maps, by the evaluation core.

    Parameters
    ----------
    info : GraspBenchmarkInfo
    task_id, split : str
        The task and split (``"val"`` or ``"test"``) predicted, in its stored sample order.
    maps : (N, 4, S, S) float32
        Predicted quality, cos 2φ, sin 2φ and width / W at the network size ``S = info.size``.
    logits : (N, C) float32 or None
    decode : {"canonical", "grconvnet"}
        Decoding preset; W is the one the maps were trained with (``info.width_scale``).
    truth : SplitTruth, optional
        The split's ground truth (:func:`read_truth`), read when None.
    row : int
        The matrix row the scores belong to: after training ``info.order[0..row]``. It decides
        the classes the class prediction may name (the build's class head); it changes nothing
        on a build whose head is ``all``.

    Returns
    -------
    dict
        ``n`` and :data:`~jacquard_cl_gen.score.evaluation.METRIC_NAMES` (``class_accuracy``
        None without logits), fractions in [0, 1].
    """
    if truth is None:
        truth = read_truth(info, task_id, split)
    config = evaluation.decoder(decode, info.width_scale)
    allowed = evaluation.allowed_classes(info.scenario, info.order, row, task_id)
    return evaluation.score_maps(truth, maps, config, logits, allowed)


def read_truth(info: GraspBenchmarkInfo, task_id: str, split: str) -> evaluation.SplitTruth:
    """The ground truth of a task's split, as stored in the build (build pixels)."""
    return evaluation.read_truth(info.build, task_id, split)


class GraspMetrics(PluginMetric):
    """1-GA, 10-GA, 10-GA-any and Ac of every evaluated experience of the valid and test streams.

    ``records`` holds one dict per scored experience: ``stream``, ``trained`` (training
    experiences begun before it: 0 before any training), ``position``, ``task`` and the scores.
    Emits one value per metric and experience, named ``<metric>_Exp/eval_phase/<stream>_stream/
    Task<t>/Exp<e>`` (``Task<t>/`` with task labels only; ``1-GA``, ``10-GA`` (the paper's: successes / 10 × images),
    ``10-GA-any`` (GR-ConvNet's: images with a success among 10), ``Ac``), and keeps every
    score in :attr:`records` for :meth:`matrix`. Training-stream experiences (augmented, so
    without stored ground truth) are not scored. The class accuracy of an evaluation is that of
    its matrix row, the furthest training experience begun so far (``JointTraining``: the last
    of those it trains together; before any training, the first).

    Parameters
    ----------
    benchmark
        A :func:`~jacquard_cl_gen.avalanche.grasp_benchmark`.
    metrics : sequence of str
        Keys of :data:`METRICS` to emit (all are computed and recorded).
    decode : {"canonical", "grconvnet"}
        Decoding preset (``jcl-gen score --decode``).
    """

    def __init__(
        self, benchmark, metrics: Sequence[str] = tuple(METRICS), decode: str = "canonical"
    ):
        super().__init__()
        unknown = [m for m in metrics if m not in METRICS]
        if unknown:
            raise ArgumentError(
                f"unknown grasp metric {unknown[0]!r} (choose from {', '.join(METRICS)})"
            )
        decode_preset(decode)  # an unknown preset fails here, not after the first experience
        self.info: GraspBenchmarkInfo = benchmark.grasp_info
        self.metrics, self.decode = tuple(metrics), decode
        self.records: list = []
        self._truth: dict = {}
        self._begun = 0  # training experiences begun: the matrix row of what is evaluated now
        self._row = 0  # the furthest training experience begun: the row whose classes are allowed
        self.reset()

    def reset(self) -> None:
        self._maps = self._logits = self._seen = None

    def result(self) -> Optional[dict]:
        return self.records[-1] if self.records else None

    def before_training_exp(self, strategy) -> None:
        # an evaluation after (or at the end of) training experience i is row i, whether made by
        # strategy.eval after strategy.train returned or from a plugin's after_training_exp, where
        # Avalanche's clock has not counted the experience yet
        self._begun += 1
        together = getattr(strategy, "_experiences", None) if _joint(strategy) else None
        positions = [e.current_experience for e in together or [strategy.experience]]
        self._row = max(self._row, *positions)

    def before_eval_exp(self, strategy) -> None:
        self.reset()
        count = len(strategy.experience.dataset)
        size = self.info.size
        self._maps = np.zeros((count, 4, size, size), dtype=np.float32)
        self._logits = np.zeros((count, self.info.n_classes), dtype=np.float32)
        self._seen = np.zeros(count, dtype=bool)

    def after_eval_iteration(self, strategy) -> None:
        super().after_eval_iteration(strategy)
        out = split_output(strategy.mb_output.detach(), self.info.size)
        index = target_indices(strategy.mb_y).cpu().numpy()
        self._maps[index] = out["maps"].float().cpu().numpy()
        self._logits[index] = out["logits"].float().cpu().numpy()
        self._seen[index] = True

    def after_eval_exp(self, strategy) -> Optional[list]:
        experience = strategy.experience
        stream = experience.origin_stream.name
        split = STREAMS.get(stream)
        if split not in ("val", "test"):
            return None
        if not self._seen.all():
            raise RuntimeError(
                f"{stream} experience {experience.current_experience}: "
                f"{int((~self._seen).sum())} samples were not evaluated"
            )
        position = experience.current_experience
        task_id = self.info.order[position]
        key = (task_id, split)
        if key not in self._truth:
            self._truth[key] = read_truth(self.info, task_id, split)
        scores = score_task(
            self.info,
            task_id,
            split,
            self._maps,
            self._logits,
            self.decode,
            self._truth[key],
            row=self._row,
        )
        self.records.append(
            {
                "stream": stream,
                "trained": self._begun,
                "position": position,
                "task": task_id,
                **scores,
            }
        )
        step = strategy.clock.train_iterations
        return [
            MetricValue(
                self,
                get_metric_name(METRICS[m] + "_Exp", strategy, add_experience=True),
                scores[m],
                step,
            )
            for m in self.metrics
        ]

    def matrix(self, metric: str = "one_grasp", stream: str = "test") -> list:
        """Accuracy matrix of the run: row ``i`` after training experience ``i``, column ``j`` the
        task ``order[j]`` (the latest evaluation of each cell; rows without every column are left
        out, as are evaluations before any training)."""
        cells = {}
        for record in self.records:
            if record["stream"] == stream and record["trained"] > 0:
                cells[record["trained"] - 1, record["position"]] = record[metric]
        tasks = len(self.info.order)
        rows = sorted({i for i, _ in cells})
        return [
            [cells[i, j] for j in range(tasks)]
            for i in rows
            if all((i, j) in cells for j in range(tasks))
        ]

    def __str__(self) -> str:
        return "GraspMetrics"


def _joint(strategy) -> bool:
    from avalanche.training import JointTraining

    return isinstance(strategy, JointTraining)


def grasp_metrics(
    benchmark, metrics: Sequence[str] = tuple(METRICS), decode: str = "canonical"
) -> list:
    """``[GraspMetrics(...)]``, to pass to ``EvaluationPlugin`` beside Avalanche's own metrics."""
    return [GraspMetrics(benchmark, metrics, decode)]


def grasp_evaluator(
    benchmark, *, decode: str = "canonical", metrics: Sequence[str] = tuple(METRICS), loggers=None
):
    """An ``EvaluationPlugin`` with :class:`GraspMetrics` and Avalanche's loss metrics.

    ``evaluator.grasp_metrics`` is the :class:`GraspMetrics` (its :meth:`~GraspMetrics.matrix`).
    Pass it as ``evaluator=`` to a strategy: the default evaluator's accuracy is a classifier's
    (an argmax of the output against the target) and means nothing on grasp outputs.
    ``loggers``: None (the default) logs to the terminal with Avalanche's ``InteractiveLogger``,
    as a strategy's default evaluator does; a list of Avalanche loggers instead; ``[]`` for none.
    """
    from avalanche.evaluation.metrics import loss_metrics
    from avalanche.logging import InteractiveLogger
    from avalanche.training.plugins import EvaluationPlugin

    loggers = [InteractiveLogger()] if loggers is None else list(loggers)
    metric = GraspMetrics(benchmark, metrics, decode)
    with warnings.catch_warnings():
        # "No loggers specified": with loggers=[] none were asked for
        warnings.filterwarnings("ignore", "No loggers specified", UserWarning)
        evaluator = EvaluationPlugin(
            metric, loss_metrics(epoch=True, experience=True), loggers=loggers
        )
    evaluator.grasp_metrics = metric  # its records and matrix(), e.g. for the result file
    return evaluator
