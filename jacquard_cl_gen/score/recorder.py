"""Record a continual-learning run of any training loop as a jcl-gen result file.

A :class:`Recorder` stands beside a training loop written in any framework (plain
PyTorch, TensorFlow, JAX, ...). After each task of the order the loop calls
:meth:`Recorder.after_task` with a *predict callable*; the recorder feeds it the
network inputs of every task's test split (and of the current task's validation
split), hands what it returns to the evaluation core (:mod:`.evaluation`, what every door
scores with: maps decoded at ``S`` with the canonical decoder or another preset, rows
scored in the build's pixels). :meth:`Recorder.write` then writes the result file
``jcl-gen train`` writes (:class:`~.results.RunResult`, ``docs/training.md``): every
matrix, the validation curves and the provenance, so that ``jcl-gen report`` puts
the run beside the built-in baselines.

The predict callable
--------------------
``predict(inputs)`` receives a batch of network inputs, ``(B, C, S, S)`` float32
numpy (channels depth, R, G, B as :func:`jacquard_cl_gen.items.network_input`
makes them, ``C = 1`` with ``depth_only``; ``S`` the recorder's ``size``), exactly
what the trainer's model sees at test time. It returns one of:

- an array ``(B, 4, S, S)``: the maps quality, cos 2φ, sin 2φ, width (width =
  opening / ``width_scale``, as the training maps of :class:`~jacquard_cl_gen.torch_data.GraspDataset`);
- a tuple ``(maps, class_logits)`` with ``class_logits`` ``(B, C)``;
- a dict with ``"maps"`` ``(B, 4, S, S)`` or ``"quality"``, ``"cos"``, ``"sin"``,
  ``"width"`` ``(B, S, S)`` each, or ``"grasps"`` (a sequence of ``B`` arrays
  ``(K_b, 5)`` of rows x, y, theta_deg, opening, jaw, strongest first, in pixels at size
  ``S`` or of the size ``"frame"`` declares, e.g. ``"frame": recorder.image_size`` for
  rows in the build's pixels), and optionally ``"class_logits"`` ``(B, C)``.

Anything ``numpy.asarray`` converts works (CPU tensors; a torch tensor that needs
grad or lives on a GPU is detached and copied). Without class logits the
``class_accuracy`` matrix is ``null`` and Table 1 leaves Ac empty.

Online runs and forward transfer
--------------------------------
An online loop (one pass over each task's stream in small batches, as ``jcl-gen train
--online``) declares its protocol once with :meth:`Recorder.online` and calls
:meth:`Recorder.anytime` every ``eval_every`` training samples and at each task's end: the
test accuracy of every task seen so far goes into the result's ``anytime`` curve, which
``jcl-gen report`` draws with its A_AUC. :meth:`Recorder.before_training` measures the model at
its initialisation on every task (the result's ``reference``, the ``b_j`` of forward transfer).

The class head comes from the build's scenario (``docs/scenarios.md``): the class prediction
is the argmax among the classes the evaluation core allows in each cell
(:func:`~.evaluation.allowed_classes`: the classes of the tasks trained so far for a
class-incremental build, the tested task's own with task labels at test, every class
otherwise), and the result is stamped with the scenario. A task-aware (multi-head) predict
callable reads the task it is being asked about from :attr:`Recorder.evaluating`.

Predictions files (any framework, no callable): :func:`.record.record_predictions` turns
``jcl-gen score``-able files into the same result file (CLI: ``jcl-gen record``).
"""

from __future__ import annotations

import platform
import time
from pathlib import Path
from typing import Any, Callable, Dict, Iterator, List, Mapping, Optional, Sequence, Union

import numpy as np

from .. import __version__, buildfile, data
from ..grasp import rectangles
from ..grasp.decode import DecodeConfig
from ..items import network_input, transform_sample
from . import evaluation
from .evaluation import METRIC_NAMES
from .outputs import RecorderError, decoded_output
from .results import OPTIONAL_METRICS, PRODUCERS, RunResult, build_provenance, write_result

__all__ = ["Recorder", "RecorderError", "METRICS", "PRODUCERS"]

#: The result file's accuracy matrices: the evaluation core's :data:`~.evaluation.METRIC_NAMES`.
METRICS = METRIC_NAMES

PredictFn = Callable[[np.ndarray], Any]


class Recorder:
    """Evaluate a model after each task of an order and write the benchmark's result file.

    Parameters
    ----------
    build : str or Path
        Build folder or its ``.h5``.
    method : str
        The method's name as Table 1 groups runs (``"my-method"``); one run per
        (method, order) in a report.
    label : str, optional
        How Table 1 and Figure 6 name the method (default: ``method``).
    order : int or sequence of str
        Index of one of the build's task orders (``jcl-gen info``), or the task ids.
    tasks : int, optional
        Only the first ``tasks`` tasks of the order (as ``jcl-gen train --tasks``).
    size : int, optional
        Network input size ``S`` in pixels (default the build's ``image_size``); images
        are resized as the trainer resizes them and grasps are scored at ``S``.
    decode : str
        Preset of :data:`~jacquard_cl_gen.grasp.decode.PRESETS` that turns maps into
        grasps: ``"canonical"`` (the benchmark's) or ``"grconvnet"``.
    width_scale : float, optional
        ``W`` (pixels at size ``S``) the width maps were trained with; default the
        build's, scaled to ``S`` (what the training maps of ``GraspDataset`` use).
    batch_size : int
        Images per call of the predict callable.
    depth_only : bool
        Inputs are the depth channel alone, ``(B, 1, S, S)``.
    joint : bool
        One joint training stage over all tasks (an upper bound like ``offline``): the
        result has a single matrix row, recorded by one :meth:`after_task`.
    memory : bool, optional
        Whether the method keeps a memory of past samples (Table 1's section); None puts
        it under "other methods".
    config : mapping, optional
        The run's hyper-parameters (JSON-ready), stored as ``config``.
    profile : str
        Name of the training protocol (stamped on Table 1 and Figure 6).
    epochs : int, optional
        Epochs per task (stamped on Table 1 and Figure 6).
    quick : bool
        A smoke test, not a benchmark result (flagged in Table 1 and Figure 6).
    name : str, optional
        Run name stored in the file (default ``"<method>-order<k>"``).
    producer : str
        What wrote the file, one of :data:`PRODUCERS` (an adapter such as the Avalanche
        plugin names itself).

    Examples
    --------
    >>> recorder = Recorder("out/", method="my-method", order=0, size=32)  # doctest: +SKIP
    >>> for task_id in recorder.task_ids:                                    # doctest: +SKIP
    ...     train_one_task(model, task_id)
    ...     recorder.after_task(lambda x: model(x))
    >>> recorder.write("results/my-method-order0.json")                      # doctest: +SKIP
    """

    def __init__(
        self,
        build,
        *,
        method: str,
        label: Optional[str] = None,
        order: Union[int, Sequence[str]] = 0,
        tasks: Optional[int] = None,
        size: Optional[int] = None,
        decode: str = "canonical",
        width_scale: Optional[float] = None,
        batch_size: int = 16,
        depth_only: bool = False,
        joint: bool = False,
        memory: Optional[bool] = None,
        config: Optional[Mapping] = None,
        profile: str = "custom",
        epochs: Optional[int] = None,
        quick: bool = False,
        name: Optional[str] = None,
        producer: str = "recorder",
    ):
        if not isinstance(method, str) or not method.strip():
            raise RecorderError("Recorder: method must be a non-empty name")
        if batch_size < 1:
            raise RecorderError(f"Recorder: batch_size must be >= 1, got {batch_size}")
        self.build_file = data.build_file(build)
        self.method, self.label = method, label or method
        self.order_index, self.task_ids = data.resolve_order(self.build_file, order, tasks)
        self.info = build_provenance(self.build_file)
        with buildfile.errors_as(RecorderError):
            empty = buildfile.empty_splits(self.build_file, self.task_ids, ("val", "test"))
        if empty:
            raise RecorderError(
                f"{self.build_file}: {buildfile.split_group(*empty[0])} holds no samples; the "
                "recorder scores the test split of every task of the order and the val split "
                "of each task after it is trained"
            )
        self.image_size = int(self.info["image_size"])
        if size is not None and (isinstance(size, bool) or int(size) <= 0):
            raise RecorderError(f"Recorder: size must be positive, got {size}")
        try:
            self.evaluator = evaluation.Evaluator(
                self.build_file, size=size, decode=decode, width_scale=width_scale
            )
        except ValueError as exc:
            raise RecorderError(f"Recorder: decode: {exc}") from None
        self.size = self.evaluator.size
        self.decode_config: DecodeConfig = self.evaluator.config
        # evaluation.decoder always sets the width scale (the build's, or the one given)
        assert self.decode_config.width_scale is not None
        self.width_scale = float(self.decode_config.width_scale)
        self.batch_size, self.depth_only = int(batch_size), bool(depth_only)
        self.joint, self.memory = bool(joint), memory
        self.config = dict(config or {})
        self.profile, self.epochs, self.quick = str(profile), epochs, bool(quick)
        self.name = (
            name or f"{method}-order{self.order_index if self.order_index is not None else 'x'}"
        )
        if producer not in PRODUCERS:
            raise RecorderError(
                f"Recorder: producer {producer!r} is not one of {', '.join(PRODUCERS)}"
            )
        self.producer = producer
        self._truth: Dict[tuple, list] = {}
        self._readers: Dict[tuple, data.Split] = {}
        #: the task whose inputs the predict callable is given now (None between evaluations)
        self.evaluating: Optional[str] = None
        self.rows: Dict[str, List[list]] = {m: [] for m in METRICS}
        self.validation: Dict[str, list] = {m: [] for m in METRICS}
        self.task_seconds: List[Optional[float]] = []
        self.scenario = data.scenario(self.build_file)
        self._anytime: Optional[dict] = None
        self._reference: Optional[Dict[str, Optional[list]]] = None
        self._started = time.perf_counter()
        self._last = self._started

    # -- what the loop can ask -----------------------------------------------------------------
    @property
    def positions(self) -> int:
        """Number of matrix rows the run will have (1 for a joint run, else one per task)."""
        return 1 if self.joint else len(self.task_ids)

    @property
    def done(self) -> int:
        """Rows recorded so far."""
        return len(self.rows["one_grasp"])

    @property
    def current_task(self) -> Optional[str]:
        """The task the next :meth:`after_task` records (None for a joint run or when done)."""
        if self.joint or self.done >= len(self.task_ids):
            return None
        return self.task_ids[self.done]

    def batches(self, task_id: str, split: str = "test") -> Iterator[dict]:
        """The network inputs of one split in sample order, as the predict callable gets them.

        Yields
        ------
        dict
            ``input`` ``(B, C, S, S)`` float32, ``label`` ``(B,)`` int64, ``grasps`` (list of
            ``B`` ``(M_b, 5)`` float32, pixels at ``S``), ``sample_id`` (list of ``B`` str).
        """
        truth = self._split_truth(task_id, split)
        grasps = self._grasps_at_size(task_id, split)
        channels = 1 if self.depth_only else 4
        reader = self._reader(task_id, split)
        for start in range(0, truth.n, self.batch_size):
            stop = min(start + self.batch_size, truth.n)
            inputs = np.empty((stop - start, channels, self.size, self.size), dtype=np.float32)
            for b, n in enumerate(range(start, stop)):
                sample = transform_sample(reader.read(n, mask=False), size=self.size)
                network_input(sample.image, sample.depth, self.depth_only, out=inputs[b])
            yield {
                "input": inputs,
                "label": truth.labels[start:stop],
                "grasps": grasps[start:stop],
                "sample_id": list(truth.sample_ids[start:stop]),
            }

    def evaluate(
        self, predict: PredictFn, task_id: str, split: str = "test", *, row: Optional[int] = None
    ) -> dict:
        """Scores of ``predict`` on one task's split.

        ``row`` is the matrix row the scores belong to (default the row being recorded: after
        training ``task_ids[0..done]``); it decides the classes the class prediction may name.

        Returns
        -------
        dict
            ``n``, ``one_grasp``, ``ten_grasp`` (the paper's), ``ten_grasp_any`` (GR-ConvNet's),
            ``class_accuracy`` (None without class logits): fractions in [0, 1].
        """
        rows, logits = self._predicted(predict, task_id, split)
        return evaluation.score_rows(
            self._split_truth(task_id, split),
            rows,
            frame_size=self.image_size,
            logits=logits,
            allowed=self.allowed(task_id, row),
        )

    def allowed(self, task_id: Optional[str], row: Optional[int] = None) -> Optional[list]:
        """The classes a class prediction on ``task_id`` (None: every task) may name in matrix
        ``row`` (default the row being recorded): :func:`~.evaluation.allowed_classes`."""
        if row is None:
            row = len(self.task_ids) - 1 if self.joint else min(self.done, len(self.task_ids) - 1)
        return self.evaluator.allowed(self.task_ids, row, task_id)

    def validate(self, predict: PredictFn) -> dict:
        """Scores on the current task's validation split (all tasks' for a joint run): what the
        loop may select its best epoch by. Same keys as :meth:`evaluate`."""
        if self.joint:
            return self._joint_scores(predict, "val")
        task_id = self.current_task
        if task_id is None:
            raise RecorderError(f"Recorder: all {len(self.task_ids)} tasks are recorded already")
        return self.evaluate(predict, task_id, "val")

    def after_task(
        self,
        predict: PredictFn,
        *,
        validation: Optional[Mapping] = None,
        seconds: Optional[float] = None,
    ) -> Dict[str, dict]:
        """Record the row of the task just trained: test scores on every task of the order.

        Parameters
        ----------
        predict : callable
            The model after training ``task_ids[0..position]`` (see the module doc).
        validation : mapping, optional
            The current task's validation scores of the selected checkpoint (a
            :meth:`validate` result); measured here when None (Figure 6's curve).
        seconds : float, optional
            Training time of the task; default the time since the previous row.

        Returns
        -------
        dict
            task id -> :meth:`evaluate` scores (the row just recorded).
        """
        if self.done >= self.positions:
            raise RecorderError(
                f"Recorder: {self.positions} row(s) already recorded; "
                f"after_task was called once too often"
            )
        now = time.perf_counter()
        if validation is None:
            validation = self.validate(predict)
        row = {t: self.evaluate(predict, t, "test") for t in self.task_ids}
        self.add_row(row, validation, seconds=now - self._last if seconds is None else seconds)
        if self.done == self.positions:
            self.close()
        self._last = time.perf_counter()
        return row

    def add_row(
        self,
        row: Mapping[str, Mapping],
        validation: Optional[Mapping] = None,
        *,
        seconds: Optional[float] = None,
    ) -> None:
        """Record a row of scores measured elsewhere (e.g. by ``score_predictions``).

        Parameters
        ----------
        row : mapping task id -> mapping
            Scores with the keys of :data:`METRICS` for every task of the order.
        validation : mapping, optional
            The current task's validation scores; None leaves the curve's point empty.
        """
        if self.done >= self.positions:
            raise RecorderError(f"Recorder: {self.positions} row(s) already recorded")
        lacking = [t for t in self.task_ids if t not in row]
        if lacking:
            raise RecorderError(
                f"Recorder: the row lacks task(s) {', '.join(lacking)} of the order"
            )
        for metric in METRICS:
            self.rows[metric].append([_fraction(row[t].get(metric)) for t in self.task_ids])
            self.validation[metric].append(
                None if validation is None else _fraction(validation.get(metric))
            )
        self.task_seconds.append(None if seconds is None else float(seconds))

    # -- online runs and the reference row (the anytime curve, forward transfer) -------------
    def online(self, *, eval_every: int, batch_size: int) -> None:
        """Declare the online protocol: :meth:`anytime` is called every ``eval_every``
        training samples (and at each task's end) of a stream read in batches of ``batch_size``.

        Raises
        ------
        RecorderError
            A joint run (it has no stream of tasks), or values that are not whole numbers >= 1.
        """
        if self.joint:
            raise RecorderError("Recorder: a joint run has no task stream to record online")
        for key, value in (("eval_every", eval_every), ("batch_size", batch_size)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise RecorderError(f"Recorder: {key} must be a whole number >= 1, got {value!r}")
        if self._anytime is not None and self._anytime["points"]:
            raise RecorderError("Recorder: online() comes before the first anytime() point")
        self._anytime = {"eval_every": eval_every, "batch_size": batch_size, "points": []}

    def anytime(self, predict: PredictFn, samples: int) -> Dict[str, dict]:
        """Record a point of the anytime curve: the test scores of ``predict`` on every task
        seen so far (positions ``0..current``), mid-stream of the current task.

        Parameters
        ----------
        predict : callable
            The model now (see the module doc).
        samples : int
            Training samples seen so far in the run, over all tasks (never decreasing).

        Returns
        -------
        dict
            task id -> :meth:`evaluate` scores of the seen tasks.
        """
        if self._anytime is None:
            raise RecorderError("Recorder: call online(eval_every=..., batch_size=...) first")
        points = self._anytime["points"]
        position = self.done
        if position >= self.positions:
            raise RecorderError("Recorder: every task is recorded; no stream is left to measure")
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
            raise RecorderError(f"Recorder: samples must be a whole number >= 0, got {samples!r}")
        if points and samples < points[-1]["samples"]:
            raise RecorderError(
                f"Recorder: samples {samples} is below the previous point's "
                f"{points[-1]['samples']}: count the samples seen over the whole run"
            )
        seen = self.task_ids[: position + 1]
        scores = {t: self.evaluate(predict, t, "test") for t in seen}
        accuracy: Dict[str, Optional[list]] = {
            m: [_fraction(scores[t].get(m)) if t in scores else None for t in self.task_ids]
            for m in METRICS
        }
        for m in OPTIONAL_METRICS:
            if any(v is None for v in (accuracy[m] or [])[: position + 1]):
                accuracy[m] = None  # not measured (no class head): the whole metric is null
        points.append({"samples": samples, "task": position, "accuracy": accuracy})
        return scores

    def before_training(self, predict: PredictFn) -> Dict[str, dict]:
        """Measure the model at its initialisation on every task's test split: the result's
        ``reference`` row (``b_j``), which makes forward transfer defined.

        Returns
        -------
        dict
            task id -> :meth:`evaluate` scores.
        """
        if self.done:
            raise RecorderError("Recorder: before_training comes before the first after_task")
        scores = {t: self.evaluate(predict, t, "test") for t in self.task_ids}
        reference: Dict[str, Optional[list]] = {
            m: [_fraction(scores[t].get(m)) for t in self.task_ids] for m in METRICS
        }
        for m in OPTIONAL_METRICS:
            if any(v is None for v in reference[m] or []):
                reference[m] = None
        self._reference = reference
        return scores

    # -- the result file -----------------------------------------------------------------------
    def result(self) -> RunResult:
        """The run's :class:`~.results.RunResult` (``docs/training.md``).

        Raises
        ------
        RecorderError
            Fewer rows recorded than the run has positions.
        """
        if self.done != self.positions:
            raise RecorderError(
                f"Recorder: {self.done} of {self.positions} row(s) recorded; call "
                f"after_task once per task before writing the result"
            )
        matrices = {
            m: (None if m == "class_accuracy" and _any_none(self.rows[m]) else self.rows[m])
            for m in METRICS
        }
        seconds = [s for s in self.task_seconds if s is not None]
        return RunResult(
            producer=self.producer,
            name=self.name,
            method=self.method,
            label=self.label,
            order=self.order_index,
            tasks=tuple(self.task_ids),
            joint=self.joint,
            memory=self.memory,
            quick=self.quick,
            profile=self.profile,
            epochs_per_task=self.epochs,
            protocol=self._protocol(),
            config=self.config,
            decode=self.decode_config.to_dict(),
            build=self.info,
            size=self.size,
            matrices=matrices,
            validation=self.validation,
            tool_version=__version__,
            python=platform.python_version(),
            scenario=self.scenario,
            anytime=self._anytime if self._anytime and self._anytime["points"] else None,
            reference=self._reference,
            extra={"task_seconds": self.task_seconds, "total_seconds": float(sum(seconds))},
        )

    def write(self, path) -> Path:
        """Write :meth:`result` as JSON to ``path`` (a temporary name, then renamed).

        Returns
        -------
        Path
            The file written; ``jcl-gen report`` reads it like a trainer's.
        """
        self.close()
        return write_result(path, self.result())

    def close(self) -> None:
        """Close the build's splits the recorder holds open (it keeps each split it evaluates
        open, so that every row reads it without opening and checking the file again). Done
        by the last :meth:`after_task` and by :meth:`write`; a later evaluation opens again."""
        readers, self._readers = self._readers, {}
        for reader in readers.values():
            reader.close()

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # at interpreter exit h5py may be gone already
            pass

    # -- internals -----------------------------------------------------------------------------
    def _protocol(self) -> str:
        epochs = "" if self.epochs is None else f", {self.epochs} epochs/task"
        quick = " (quick smoke test: not a benchmark result)" if self.quick else ""
        return f"profile {self.profile}{quick}: size {self.size}{epochs}, recorded by jcl-gen {__version__}"

    def _split_truth(self, task_id: str, split: str) -> evaluation.SplitTruth:
        """The ground truth of one split, in the build's pixels (read once)."""
        if task_id not in self.task_ids:
            raise RecorderError(
                f"Recorder: task {task_id!r} is not in the order ({', '.join(self.task_ids)})"
            )
        return self.evaluator.truth(task_id, split, self._reader(task_id, split))

    def _grasps_at_size(self, task_id: str, split: str) -> list:
        """The split's rectangles at size ``S``, exactly as ``transform_sample`` scales them."""
        key = (task_id, split)
        if key not in self._truth:
            factor = self.size / self.image_size
            self._truth[key] = [
                g if factor == 1 else rectangles.scale(g, factor).astype(np.float32)
                for g in self._split_truth(task_id, split).grasps
            ]
        return self._truth[key]

    def _reader(self, task_id: str, split: str) -> data.Split:
        """The split, opened (and its layout checked) once and kept until :meth:`close`."""
        key = (task_id, split)
        reader = self._readers.get(key)
        if reader is None:
            reader = self._readers[key] = data.load(self.build_file, task_id, split)
        return reader

    def _predicted(self, predict: PredictFn, task_id: str, split: str) -> tuple:
        """(rows in the build's pixels per sample, class logits or None) of ``predict`` on a split."""
        rows, logits = [], []
        self.evaluating = task_id
        try:
            for batch in self.batches(task_id, split):
                got_rows, got_logits, frame = decoded_output(
                    predict(batch["input"]),
                    len(batch["input"]),
                    self.size,
                    self.decode_config,
                    f"predict on {task_id}/{split}",
                )
                rows.extend(evaluation.to_build_frame(got_rows, frame, self.image_size))
                logits.append(got_logits)
        finally:
            self.evaluating = None
        together = None if any(part is None for part in logits) else np.concatenate(logits)
        return rows, together

    def _joint_scores(self, predict: PredictFn, split: str) -> dict:
        rows, logits, truths = [], [], []
        for task_id in self.task_ids:
            got_rows, got_logits = self._predicted(predict, task_id, split)
            rows.extend(got_rows)
            logits.append(got_logits)
            truths.append(self._split_truth(task_id, split))
        together = None if any(part is None for part in logits) else np.concatenate(logits)
        return evaluation.score_rows(
            evaluation.join_truths(truths),
            rows,
            frame_size=self.image_size,
            logits=together,
            allowed=self.allowed(None),
        )


def _fraction(value) -> Optional[float]:
    return None if value is None else float(value)


def _any_none(matrix) -> bool:
    return any(v is None for row in matrix for v in row)
