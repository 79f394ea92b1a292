"""The one evaluation core: a model's output on a split of a build -> that task's scores. Torch-free.

Every door through which a method enters Table 1 — the trainer, the
:class:`~jacquard_cl_gen.score.recorder.Recorder`, ``jcl-gen score`` / ``record``, ``predict``
over weights and the Avalanche metrics — scores with the functions here and nowhere else.

What it takes: the ground truth of one task's split (:class:`SplitTruth`, read from the build),
the network size ``S``, a :class:`~jacquard_cl_gen.grasp.decode.DecodeConfig` (a preset with
the width scale ``W`` the maps were trained with, pixels at ``S``) and the model's output —
the maps quality, cos 2φ, sin 2φ, width ``(N, 4, S, S)`` at the network size, **or** grasp rows
in a declared pixel frame — and optionally class logits ``(N, C)``.

What it does, in one order: maps are decoded at ``S`` (the ten strongest peaks); rows are
brought into the **build's pixel frame** (x, y, opening and jaw × ``image_size / frame``,
:func:`jacquard_cl_gen.grasp.rectangles.scale`, float64); 1-GA, 10-GA (the paper's), 10-GA-any
(GR-ConvNet's) and the class accuracy are counted there against the stored rectangles, with the
10-GA separation of the build's image size. So a perfect oracle scores the same at every network
size, and every door gives the same number for the same output.

The class head: a scenario build (``docs/scenarios.md``) says which classes a prediction may
name. :func:`allowed_classes` gives them for one cell of the result matrices (row ``i`` = after
training task ``i`` of the order, column = the task tested): the classes of tasks ``0..i`` for
the ``seen`` head (class-incremental, NIC), the tested task's own classes for ``per-task``
(task labels at test), every class for ``all`` (and builds without a scenario). The class
prediction is the argmax among the allowed classes only (:func:`restricted_class_accuracy`).

The vocabulary: :data:`METRIC_NAMES`, the names of the scores, the result file's matrices and
curves, Avalanche's records and the report's columns.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Optional, Sequence

import numpy as np

from ..errors import ArgumentError
from .. import data
from ..grasp import rectangles
from ..grasp.decode import DecodeConfig, decode_batch, decode_preset
from ..grasp.metric import TEN_GRASP_K, class_accuracy, score_grasps

__all__ = [
    "METRIC_NAMES",
    "GRASP_METRICS",
    "SplitTruth",
    "read_truth",
    "join_truths",
    "decoder",
    "decode_maps",
    "to_build_frame",
    "score_rows",
    "score_maps",
    "pooled",
    "allowed_classes",
    "restricted_class_accuracy",
    "Evaluator",
]

#: The benchmark's accuracies, in the order of every table: 1-GA, 10-GA (paper), 10-GA-any
#: (GR-ConvNet), class accuracy. Score dicts, result matrices and curves use these names.
METRIC_NAMES = ("one_grasp", "ten_grasp", "ten_grasp_any", "class_accuracy")
#: The accuracies measured from grasps (every output has them; class accuracy needs logits).
GRASP_METRICS = METRIC_NAMES[:3]


@dataclass(frozen=True)
class SplitTruth:
    """The ground truth of (part of) one task's split, in the build's pixels.

    Attributes
    ----------
    task_id, split : str
        Which split (``"joint"`` for the concatenation of several tasks' splits).
    image_size : int
        The build's image size: the pixel frame of ``grasps`` and of the 10-GA separation.
    n_classes : int
    labels : (N,) int64 ndarray
    sample_ids : tuple of str
    grasps : tuple of (M_n, 5) float32 ndarray
        The stored rectangles of each sample, x, y, theta_deg, opening, jaw at ``image_size``.
    """

    task_id: str
    split: str
    image_size: int
    n_classes: int
    labels: np.ndarray
    sample_ids: tuple
    grasps: tuple

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.labels)

    def subset(self, indices: Sequence[int]) -> "SplitTruth":
        """The truth of the samples ``indices`` (in that order), e.g. a seeded ``--max-eval``."""
        indices = [int(i) for i in indices]
        return SplitTruth(
            self.task_id,
            self.split,
            self.image_size,
            self.n_classes,
            self.labels[indices],
            tuple(self.sample_ids[i] for i in indices),
            tuple(self.grasps[i] for i in indices),
        )


def truth_of_split(split: data.Split) -> SplitTruth:
    """:class:`SplitTruth` of an open :class:`jacquard_cl_gen.data.Split` (one read of its rows)."""
    return SplitTruth(
        split.task,
        split.split,
        int(split.image_size),
        len(split.classes),
        np.asarray(split.labels, dtype=np.int64).copy(),
        tuple(str(s) for s in split.sample_ids),
        tuple(split.all_grasps()),
    )


def read_truth(build, task_id: str, split: str) -> SplitTruth:
    """The ground truth of one task's split of ``build`` (folder or ``.h5``).

    Raises
    ------
    jacquard_cl_gen.data.LoadError
        No such build, task or split, or a damaged file.
    """
    with data.load(build, task_id, split) as stored:
        return truth_of_split(stored)


def join_truths(parts: Sequence[SplitTruth]) -> SplitTruth:
    """Several splits as one (a joint run's validation over all its tasks), in the given order."""
    first = parts[0]
    return SplitTruth(
        "joint" if len(parts) > 1 else first.task_id,
        first.split,
        first.image_size,
        first.n_classes,
        np.concatenate([p.labels for p in parts]),
        tuple(s for p in parts for s in p.sample_ids),
        tuple(g for p in parts for g in p.grasps),
    )


def decoder(preset, width_scale: float) -> DecodeConfig:
    """The decode config of ``preset`` (a name of ``PRESETS`` or a :class:`DecodeConfig`) with the
    width scale ``W`` (pixels at the network size) the width maps were trained with.

    Raises
    ------
    ArgumentError
        An unknown preset name or a width scale that is not positive.
    """
    config = decode_preset(preset) if isinstance(preset, str) else preset
    return config.with_width_scale(width_scale)


def decode_maps(maps, config: DecodeConfig) -> list:
    """The ten strongest grasps of each image of a map batch, pixels at the map size.

    Parameters
    ----------
    maps : (N, 4, S, S) float array, or a sequence (quality, cos, sin, width) of (N, S, S)
    config : DecodeConfig
        With the width scale of the maps (:func:`decoder`).

    Returns
    -------
    list of (K_n, 5) float64 ndarray, K_n <= 10, strongest first.
    """
    quality, cos, sin, width = (
        (maps[:, 0], maps[:, 1], maps[:, 2], maps[:, 3]) if isinstance(maps, np.ndarray) else maps
    )
    return decode_batch(quality, cos, sin, width, k=TEN_GRASP_K, config=config)


def to_build_frame(rows: Sequence, frame_size: float, image_size: int) -> list:
    """Grasp rows in pixels of a ``frame_size`` image -> pixels of the build's ``image_size``.

    Exactly :func:`~jacquard_cl_gen.grasp.rectangles.scale` by ``image_size / frame_size``
    (float64, the angle unchanged); rows already in the build's frame are only made float64.

    Examples
    --------
    >>> to_build_frame([[[16, 8, 30, 10, 5]]], 32, 64)[0].tolist()
    [[32.0, 16.0, 30.0, 20.0, 10.0]]
    """
    factor = image_size / float(frame_size)
    out = []
    for r in rows:
        r = rectangles.as_rows(np.asarray(r, dtype=np.float64).reshape(-1, 5))
        out.append(r if factor == 1.0 else rectangles.scale(r, factor))
    return out


def allowed_classes(
    scenario: Optional[Mapping], order: Sequence[str], row: int, task: Optional[str]
) -> Optional[list]:
    """The class labels a prediction may name in one cell of a run's matrices.

    Parameters
    ----------
    scenario : mapping or None
        The build's scenario record (:func:`jacquard_cl_gen.data.scenario`); None for the
        paper's domain-incremental build.
    order : sequence of str
        The run's task ids in training order.
    row : int
        The matrix row: after training ``order[0..row]`` (0-based; a joint run's one stage is
        its last row).
    task : str or None
        The task whose test (or validation) data is scored; None for data of every task of
        the order at once (a joint run's validation): the union over the tasks.

    Returns
    -------
    list of int or None
        Labels in label order; None = every class (head ``all``, or no scenario).

    Raises
    ------
    ArgumentError
        A row outside the order, or a task the scenario does not record.

    Examples
    --------
    >>> record = {"class_head": "seen", "tasks": {"a": {"classes": [3]}, "b": {"classes": [0]}}}
    >>> allowed_classes(record, ["a", "b"], 0, "b"), allowed_classes(record, ["a", "b"], 1, "a")
    ([3], [0, 3])
    >>> allowed_classes({**record, "class_head": "per-task"}, ["a", "b"], 0, "b")
    [0]
    """
    if scenario is None or scenario.get("class_head", "all") == "all":
        return None
    if not 0 <= int(row) < len(order):
        raise ArgumentError(f"row {row} is outside the order {list(order)}")
    tasks = scenario["tasks"]
    head = scenario["class_head"]
    if head == "per-task":
        chosen = list(order) if task is None else [task]
    elif head == "seen":
        chosen = list(order[: int(row) + 1])
    else:
        raise ArgumentError(f"unknown class head {head!r} in the build's scenario")
    unknown = [t for t in chosen if t not in tasks]
    if unknown:
        raise ArgumentError(f"task {unknown[0]!r} is not in the build's scenario")
    return sorted({int(c) for t in chosen for c in tasks[t]["classes"]})


def restricted_class_accuracy(logits, labels, allowed: Optional[Sequence[int]] = None) -> float:
    """Class accuracy with the prediction the argmax among the ``allowed`` classes only.

    ``allowed=None`` is exactly :func:`~jacquard_cl_gen.grasp.metric.class_accuracy` over every
    class; ties go to the lowest allowed class.

    Examples
    --------
    >>> restricted_class_accuracy([[5.0, 1.0, 2.0], [0.0, 3.0, 1.0]], [2, 2], [1, 2])
    0.5
    """
    logits = np.asarray(logits)
    if allowed is None:
        return class_accuracy(logits, labels)
    classes = np.asarray(sorted(int(c) for c in allowed), dtype=np.int64)
    if not len(classes) or classes[0] < 0 or classes[-1] >= logits.shape[1]:
        raise ArgumentError(
            f"allowed classes {classes.tolist()} do not fit {logits.shape[1]} class logits"
        )
    return class_accuracy(classes[logits[:, classes].argmax(axis=1)], labels)


def score_rows(
    truth: SplitTruth,
    rows: Sequence,
    *,
    frame_size: float,
    logits=None,
    allowed: Optional[Sequence[int]] = None,
) -> dict:
    """The scores of grasp rows (one array per sample, strongest first) on one split.

    Parameters
    ----------
    truth : SplitTruth
    rows : sequence of (K_n, 5) array_like
        One per sample of ``truth``, in its order; pixels of a ``frame_size`` image.
    frame_size : float
        The image size the rows' pixels belong to (the network size for rows decoded from
        the network's maps, the build's image size for rows a predictions file holds).
    logits : (N, C) array_like, optional
        Class logits; ``class_accuracy`` is None without them.
    allowed : sequence of int, optional
        The classes the prediction may name (:func:`allowed_classes`); None = all.

    Returns
    -------
    dict
        ``n`` and the :data:`METRIC_NAMES` as fractions in [0, 1].

    Raises
    ------
    ArgumentError
        As many row sets or logits as samples are needed.
    """
    if len(rows) != truth.n:
        raise ArgumentError(
            f"{truth.task_id}/{truth.split}: {len(rows)} predictions for {truth.n} samples"
        )
    scored = to_build_frame(rows, frame_size, truth.image_size)
    scores = {"n": truth.n, **score_grasps(scored, truth.grasps, image_size=truth.image_size)}
    scores["class_accuracy"] = None
    if logits is not None:
        logits = np.asarray(logits)
        if logits.ndim != 2 or len(logits) != truth.n:
            raise ArgumentError(
                f"{truth.task_id}/{truth.split}: class logits of shape {logits.shape} "
                f"for {truth.n} samples"
            )
        scores["class_accuracy"] = restricted_class_accuracy(logits, truth.labels, allowed)
    return scores


def score_maps(truth: SplitTruth, maps, config: DecodeConfig, logits=None, allowed=None) -> dict:
    """The scores of predicted maps ``(N, 4, S, S)`` at the network size on one split:
    :func:`decode_maps` with ``config``, then :func:`score_rows` in the frame ``S``."""
    size = (maps if isinstance(maps, np.ndarray) else np.asarray(maps[0])).shape[-1]
    return score_rows(
        truth, decode_maps(maps, config), frame_size=size, logits=logits, allowed=allowed
    )


def pooled(parts: Sequence[Mapping]) -> dict:
    """Scores of several splits as one: what :func:`score_rows` gives on their concatenation.

    Each part's successes are recovered as integers from its fractions and sample count
    (1-GA and Ac out of ``n``, 10-GA out of ``10 n``), summed and divided once, so the
    pooled numbers equal those of scoring the joined splits, bit for bit.
    """
    total = sum(int(p["n"]) for p in parts)
    out: dict[str, Optional[float]] = {"n": total}
    for metric in METRIC_NAMES:
        values = [p.get(metric) for p in parts]
        if any(v is None for v in values) or not total:
            out[metric] = None
            continue
        per = TEN_GRASP_K if metric == "ten_grasp" else 1
        hits = sum(int(round(v * p["n"] * per)) for v, p in zip(values, parts))
        out[metric] = hits / (per * total)
    return out


class Evaluator:
    """The evaluation of one model setting on a build: network size, decoder, cached truths.

    Parameters
    ----------
    build : str or Path
        Build folder or its ``.h5``.
    size : int, optional
        Network size ``S`` the maps (and the rows of :meth:`score_maps`) are at; default the
        build's image size.
    decode : str or DecodeConfig
        ``"canonical"`` (the benchmark's) or ``"grconvnet"``, or a config.
    width_scale : float, optional
        ``W`` (pixels at ``S``) the width maps were trained with; default the build's,
        scaled to ``S`` (what ``GraspDataset``'s training maps use).

    Examples
    --------
    >>> evaluator = Evaluator("out/", size=32)                       # doctest: +SKIP
    >>> evaluator.score_maps("T0", "test", maps, logits)["ten_grasp"]  # doctest: +SKIP
    0.3125
    """

    def __init__(self, build, *, size: Optional[int] = None, decode="canonical", width_scale=None):
        info = data.info(build)
        self.build_file = info.path
        self.image_size = int(info.image_size)
        self.size = int(size) if size is not None else self.image_size
        if self.size <= 0:
            raise ArgumentError(f"network size must be positive, got {size}")
        if width_scale is None:
            width_scale = float(info.width_scale) * self.size / self.image_size
        self.config = decoder(decode, float(width_scale))
        self.scenario = info.scenario
        self._truths: dict = {}

    def allowed(self, order: Sequence[str], row: int, task: Optional[str]) -> Optional[list]:
        """:func:`allowed_classes` of this build's scenario."""
        return allowed_classes(self.scenario, order, row, task)

    def truth(self, task_id: str, split: str, stored: Optional[data.Split] = None) -> SplitTruth:
        """The ground truth of a task's split, read once (from ``stored`` when it is open)."""
        key = (task_id, split)
        if key not in self._truths:
            self._truths[key] = (
                truth_of_split(stored)
                if stored is not None
                else read_truth(self.build_file, task_id, split)
            )
        return self._truths[key]

    def score_maps(self, task_id: str, split: str, maps, logits=None, allowed=None) -> dict:
        """:func:`score_maps` of maps at the network size on a task's split."""
        return score_maps(self.truth(task_id, split), maps, self.config, logits, allowed)

    def score_rows(
        self,
        task_id: str,
        split: str,
        rows,
        logits=None,
        *,
        frame_size: Optional[float] = None,
        allowed=None,
    ) -> dict:
        """:func:`score_rows` of rows in pixels of ``frame_size`` (default the network size)."""
        frame = self.size if frame_size is None else frame_size
        return score_rows(
            self.truth(task_id, split), rows, frame_size=frame, logits=logits, allowed=allowed
        )
