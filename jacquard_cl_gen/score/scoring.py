"""Scoring predictions from any framework against a build.

A predictions file (HDF5 or NPZ, format in ``docs/metrics.md``) holds, per
task and test sample, either the four predicted maps or decoded grasp rows,
and optionally class logits — for one evaluation (``tasks/<task_id>/...``)
and/or after each training position of a run (``after/<i>/tasks/<task_id>/...``
with the run's ``order``). :func:`score_predictions` checks it against the
build, decodes maps with a named :class:`~jacquard_cl_gen.grasp.decode.DecodeConfig`
preset (``canonical`` by default, or ``grconvnet``) and a width scale whose origin
is recorded (the build's, the predictions file's or the caller's; never guessed),
and returns 1-GA, both readings of 10-GA, Ac, the accuracy matrices and the
continual-learning metrics.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Mapping, Optional, Sequence, Union

import h5py
import numpy as np

from .. import data
from ..fileio import write_text
from . import cl_metrics, evaluation
from ..errors import ArgumentError, PredictionError, ScoresWriteError
from ..grasp.decode import DecodeConfig, decode_preset
from ..grasp.metric import ANGLE_THRESHOLD_DEG, IOU_THRESHOLD, TEN_GRASP_K
from .predictions import MAP_NAMES, open_predictions, write_predictions
from ..progress import progress

__all__ = [
    "score_predictions",
    "write_predictions",
    "write_scores",
    "format_table",
    "SCORES_FORMAT",
]

SCORES_FORMAT = "jacquard-cl-scores"
GRASP_METRICS = evaluation.GRASP_METRICS


class _Truth:
    """The ground truth of one split of every task, read once per task from the build."""

    def __init__(self, build_path, split: str):
        build = data.info(build_path)  # checked root attributes (LoadError if damaged)
        self.build_file = build.path
        self.split = split
        self.task_ids = build.task_ids
        self.scenario = build.scenario
        self.first_order = list(build.orders[0]) if build.orders else list(build.task_ids)
        self._cache: dict[str, dict] = {}
        self.build_info = {
            "file": build.path.name,
            "name": build.name,
            "version": build.version,
            "recipe_sha256": build.recipe_sha256,
        }

    def task(self, task_id: str) -> dict:
        if task_id not in self._cache:
            with data.load(self.build_file, task_id, self.split) as split:
                truth = evaluation.truth_of_split(split)
                self._cache[task_id] = {
                    "n": truth.n,
                    "split": self.split,
                    "size": truth.image_size,
                    "width_scale": split.width_scale,
                    "classes": truth.n_classes,
                    "sample_ids": truth.sample_ids,
                    "truth": truth,
                }
        return self._cache[task_id]


def _check_finite(source: str, name: str, values: np.ndarray) -> np.ndarray:
    if values.dtype.kind not in "biuf":
        raise PredictionError(f"{source}: {name}: dtype {values.dtype} is not a real number type")
    bad = int(np.count_nonzero(~np.isfinite(values))) if values.dtype.kind == "f" else 0
    if bad:
        raise PredictionError(f"{source}: {name}: {bad} values are NaN or infinite")
    return values


def _check_shape(source: str, name: str, values, expected: tuple, what: str) -> None:
    """``values`` (an array, or its declared shape tuple) must have shape ``expected``."""
    shape = tuple(values) if isinstance(values, tuple) else values.shape
    if shape != expected:
        raise PredictionError(f"{source}: {name}: shape {shape}, expected {expected} ({what})")


#: Longest sample id (characters) a predictions file may declare; the builds' ids are far shorter.
MAX_SAMPLE_ID_CHARS = 1024


def _check_declared(source: str, prefix: str, declared: Mapping, truth: dict) -> None:
    """Shapes and dtypes of one prediction set against the build, before any array is read.

    Each array must be what the build needs — maps ``(N, S, S)``, logits ``(N, C)``, offsets
    and ids ``(N + 1,)`` / ``(N,)`` — and ``grasps`` ``(M, 5)`` with ``M <= N * S * S`` (one
    row per pixel: more than the four maps would take, never more than 2.5 times as much), so
    a file cannot make the scorer allocate more than the build's own test arrays would.
    """
    n, size = truth["n"], truth["size"]
    samples = f"{n} {truth['split']} samples"
    expected = {
        **{m: ((n, size, size), f"{samples} at image_size {size}") for m in MAP_NAMES},
        "class_logits": ((n, truth["classes"]), f"{n} samples x {truth['classes']} classes"),
        "grasp_offsets": ((n + 1,), f"{samples} + 1"),
        "sample_id": ((n,), f"{samples}"),
    }
    for name, (shape, dtype) in declared.items():
        where = f"{prefix}/{name}"
        if name == "sample_id":
            kind = (
                "U"
                if dtype.kind == "U"
                else ("S" if h5py.check_string_dtype(dtype) is not None else None)
            )
            if kind is None:
                raise PredictionError(f"{source}: {where}: dtype {dtype}, expected strings")
            chars = dtype.itemsize // (4 if dtype.kind == "U" else 1)
            if chars > MAX_SAMPLE_ID_CHARS:
                raise PredictionError(
                    f"{source}: {where}: {chars}-character ids, at most {MAX_SAMPLE_ID_CHARS}"
                )
        elif name == "grasp_offsets":
            if dtype.kind not in "iu":
                raise PredictionError(f"{source}: {where}: dtype {dtype}, expected integers")
        elif dtype.kind not in "biuf" or dtype.itemsize > 8:
            raise PredictionError(f"{source}: {where}: dtype {dtype} is not a real number type")
        if name == "grasps":
            if len(shape) != 2 or shape[1] != 5:
                raise PredictionError(f"{source}: {where}: shape {shape}, expected (M, 5)")
            if shape[0] > n * size * size:
                raise PredictionError(
                    f"{source}: {where}: {shape[0]} rows for {samples} of {size}x{size} px; "
                    f"at most {n * size * size} (one per pixel)"
                )
        else:
            _check_shape(source, where, shape, *expected[name])


def _decoded_rows(
    source: str, prefix: str, arrays: Mapping, truth: dict, config: DecodeConfig
) -> tuple:
    """Per-sample grasp rows of one prediction set and whether they came from maps."""
    n, size = truth["n"], truth["size"]
    present = [m for m in MAP_NAMES if m in arrays]
    if present and "grasps" in arrays:
        raise PredictionError(f"{source}: {prefix}: holds both maps and grasps; keep one")
    if present:
        missing = [m for m in MAP_NAMES if m not in arrays]
        if missing:
            raise PredictionError(
                f"{source}: {prefix}: has {', '.join(present)} but lacks {', '.join(missing)}"
            )
        maps = []
        for name in MAP_NAMES:
            values = _check_finite(source, f"{prefix}/{name}", arrays[name])
            _check_shape(
                source,
                f"{prefix}/{name}",
                values,
                (n, size, size),
                f"{n} {truth['split']} samples at image_size {size}",
            )
            maps.append(values)
        return evaluation.decode_maps(maps, config), "maps"
    if "grasps" not in arrays:
        raise PredictionError(
            f"{source}: {prefix}: holds neither maps ({', '.join(MAP_NAMES)}) nor grasps"
        )
    if "grasp_offsets" not in arrays:
        raise PredictionError(f"{source}: {prefix}: grasps without grasp_offsets")
    rows = _check_finite(source, f"{prefix}/grasps", arrays["grasps"])
    if rows.ndim != 2 or rows.shape[1] != 5:
        raise PredictionError(f"{source}: {prefix}/grasps: shape {rows.shape}, expected (M, 5)")
    offsets = arrays["grasp_offsets"]
    if offsets.dtype.kind not in "iu":
        raise PredictionError(
            f"{source}: {prefix}/grasp_offsets: dtype {offsets.dtype}, expected integers"
        )
    _check_shape(
        source, f"{prefix}/grasp_offsets", offsets, (n + 1,), f"{n} {truth['split']} samples + 1"
    )
    offsets = offsets.astype(np.int64)
    if offsets[0] != 0 or offsets[-1] != len(rows) or np.any(np.diff(offsets) < 0):
        raise PredictionError(
            f"{source}: {prefix}/grasp_offsets: must rise from 0 to {len(rows)} (len(grasps))"
        )
    return np.split(rows.astype(np.float64), offsets[1:-1]), "grasps"


def _score_set(
    source: str, prefix: str, arrays: Mapping, truth: dict, config: DecodeConfig, allowed=None
) -> dict:
    """1-GA, 10-GA and Ac (among the ``allowed`` classes) of one task's prediction set."""
    if "sample_id" in arrays:
        ids = [str(s) for s in np.asarray(arrays["sample_id"]).reshape(-1)]
        if len(ids) != truth["n"]:
            raise PredictionError(
                f"{source}: {prefix}/sample_id: {len(ids)} ids for {truth['n']} samples"
            )
        for n, (got, want) in enumerate(zip(ids, truth["sample_ids"])):
            if got != want:
                raise PredictionError(
                    f"{source}: {prefix}/sample_id: sample {n} is {got!r}, the build's is {want!r}"
                )
    rows, kind = _decoded_rows(source, prefix, arrays, truth, config)
    logits = None
    if "class_logits" in arrays:
        logits = _check_finite(source, f"{prefix}/class_logits", arrays["class_logits"])
        _check_shape(
            source,
            f"{prefix}/class_logits",
            logits,
            (truth["n"], truth["classes"]),
            f"{truth['n']} samples x {truth['classes']} classes",
        )
    # maps and rows of a predictions file are at the build's image size
    scores = evaluation.score_rows(
        truth["truth"], rows, frame_size=truth["size"], logits=logits, allowed=allowed
    )
    return {"n": scores["n"], "predicted": kind, **{m: scores[m] for m in evaluation.METRIC_NAMES}}


def _matrices(after_scores: list, order: list) -> dict:
    names = list(GRASP_METRICS)
    if all(s[t]["class_accuracy"] is not None for s in after_scores for t in order):
        names.append("class_accuracy")
    return {name: [[s[t][name] for t in order] for s in after_scores] for name in names}


def _width_scale(predictions, config: DecodeConfig, requested, build_scale) -> tuple:
    """(W in pixels, where it came from) for decoding the maps; refuses to guess.

    Sources, which must agree where several are given: the caller's ``requested``
    (a number, or ``"build"``), the predictions file's ``width_scale`` attribute, a
    ``config`` that carries one, and — only for the canonical preset, whose maps are
    the build's own training maps — the build's ``width_scale``.
    """
    name = predictions.name
    stated = []
    if requested is not None:
        if requested == "build":
            stated.append((build_scale, "build"))
        else:
            stated.append((_positive_scale(requested, "--width-scale"), "option"))
    if predictions.width_scale is not None:
        stated.append(
            (
                _positive_scale(predictions.width_scale, f"{name}: attribute width_scale"),
                "predictions",
            )
        )
    if config.width_scale is not None:
        stated.append((float(config.width_scale), "config"))
    values = {value for value, _ in stated}
    if len(values) > 1:
        said = ", ".join(f"{value:g} px ({where})" for value, where in stated)
        raise PredictionError(
            f"{name}: conflicting width scales {said}; the maps were trained with one of them"
        )
    if stated:
        return stated[0]
    if config.preset == "canonical" or not predictions.has_maps():
        return build_scale, "build"
    raise PredictionError(
        f"{name}: decode preset {config.preset!r} needs the width scale the maps were trained with: "
        f"--width-scale build (this build's, {build_scale:g} px) or --width-scale 150 (the public "
        "GR-ConvNet training at 224 px), or a width_scale attribute in the predictions file"
    )


def _positive_scale(value, what: str) -> float:
    try:
        scale = float(value.item() if isinstance(value, np.ndarray) else value)
    except (TypeError, ValueError):
        raise PredictionError(
            f"{what}: width scale must be a number of pixels, got {value!r}"
        ) from None
    if not (math.isfinite(scale) and scale > 0):
        raise PredictionError(
            f"{what}: width scale must be a positive number of pixels, got {value!r}"
        )
    return scale


def score_predictions(
    build_path,
    predictions_path,
    *,
    split: str = "test",
    config: Optional[DecodeConfig] = None,
    decode: Optional[str] = None,
    width_scale: Union[None, str, float] = None,
    trained: Optional[Sequence[str]] = None,
) -> dict:
    """Score a predictions file against a build.

    Parameters
    ----------
    build_path : str or Path
        Build folder or its ``.h5`` file.
    predictions_path : str or Path
        ``.h5`` / ``.hdf5`` or ``.npz`` predictions (``docs/metrics.md``).
    split : str
        Split the predictions are for (``"test"``).
    config : DecodeConfig, optional
        Decoding parameters; give this or ``decode``, not both.
    decode : str, optional
        A preset of :data:`~jacquard_cl_gen.grasp.decode.PRESETS`: ``"canonical"`` (the
        default) or ``"grconvnet"``.
    width_scale : float or "build", optional
        ``W`` (pixels at the build's image size) the width maps were trained with, or
        ``"build"`` for the build's ``width_scale``. Without it: the predictions file's
        ``width_scale`` attribute, else the config's, else (canonical preset only) the
        build's; ``grconvnet`` maps with no stated scale are refused (150 px for maps
        from the public code's training, the build's for ours: a 1.34x difference at 224).
    trained : sequence of str, optional
        The tasks the model of the ``tasks/`` sets had been trained on, in order (default
        the build's order 0, all of it): on a scenario build they decide the classes the
        class prediction may name (:func:`~.evaluation.allowed_classes`). The ``after/<i>``
        rows are after ``order[0..i]``.

    Returns
    -------
    dict
        JSON-ready: ``build``, ``split``, ``decode`` (the preset name and config used, its
        ``width_scale`` the W applied), ``width_scale_from`` (``build``, ``option``,
        ``predictions`` or ``config``), ``metric``, ``tasks`` (per task ``n``, ``predicted``,
        ``one_grasp``, ``ten_grasp`` (the paper's), ``ten_grasp_any`` (GR-ConvNet's),
        ``class_accuracy``; from ``tasks/`` or, without it, the last row of the run) and, for
        a run, ``run`` with ``order``, ``matrices`` (row i = after position i, column j =
        task ``order[j]``) and per metric ``average_accuracy`` / ``backward_transfer``
        (lists, BF_0 = None), ``lopez_paz_bwt``, ``forgetting``.

    Raises
    ------
    PredictionError
        Any mismatch with the build, naming the task and array; an unknown preset; a
        width scale that is missing (``grconvnet``), invalid or stated twice differently.
    """
    if config is not None and decode is not None:
        raise ArgumentError("score_predictions: give config or decode, not both")
    if config is None:
        try:
            config = decode_preset("canonical" if decode is None else decode)
        except ValueError as exc:
            raise PredictionError(f"--decode: {exc}") from None
    truth = _Truth(build_path, split)
    predictions = open_predictions(predictions_path, truth.task_ids)
    try:
        first = truth.task(predictions.all_tasks()[0])
        scale, scale_from = _width_scale(
            predictions, config, width_scale, float(first["width_scale"])
        )
        config = config.with_width_scale(scale)
        source = predictions.name
        scores = {
            "format": SCORES_FORMAT,
            "format_version": 1,
            "build": truth.build_info,
            "predictions": source,
            "split": split,
            "decode": config.to_dict(),
            "width_scale_from": scale_from,
            "metric": {
                "iou_threshold": IOU_THRESHOLD,
                "angle_threshold_deg": ANGLE_THRESHOLD_DEG,
                "ten_grasp_k": TEN_GRASP_K,
            },
        }
        jobs = [(None, t) for t in predictions.tasks] + [
            (i, t) for i in predictions.after for t in predictions.order
        ]
        results = {}
        for position, task_id in progress(jobs, desc="scoring", unit="set"):
            prefix = predictions.prefix(position, task_id)
            _check_declared(
                source, prefix, predictions.declared(position, task_id), truth.task(task_id)
            )
            done = list(trained or truth.first_order) if position is None else predictions.order
            row = len(done) - 1 if position is None else position
            results[position, task_id] = _score_set(
                source,
                prefix,
                predictions.arrays(position, task_id),
                truth.task(task_id),
                config,
                evaluation.allowed_classes(truth.scenario, done, row, task_id),
            )
    finally:
        predictions.close()
    if predictions.tasks:
        scores["tasks"] = {t: results[None, t] for t in predictions.tasks}
    if predictions.after:
        after = [
            {t: results[i, t] for t in predictions.order} for i in range(len(predictions.after))
        ]
        matrices = _matrices(after, predictions.order)
        run = {"order": predictions.order, "rows": len(after), "matrices": matrices}
        for name, matrix in matrices.items():
            run[name] = cl_metrics.summarize(np.asarray(matrix, dtype=np.float64))
        scores["run"] = run
        scores.setdefault("tasks", after[-1])
        scores["tasks_from"] = "tasks" if predictions.tasks else f"after/{len(after) - 1}"
    else:
        scores["tasks_from"] = "tasks"
    return scores


def _cell(value) -> str:
    return "-" if value is None else f"{100 * value:6.2f}"


_SCALE_FROM: dict[Optional[str], str] = {
    "build": "the build's width_scale",
    "option": "--width-scale",
    "predictions": "the predictions file's width_scale",
    "config": "the decode config",
}


def format_table(scores: dict) -> str:
    """A plain-text table of a :func:`score_predictions` result (accuracies in %).

    ``10-GA`` is the paper's (successes / 10 x images), ``10-GA any`` GR-ConvNet's
    (images with a success among their 10 grasps).
    """
    lines = [f"{'task':<10} {'n':>5} {'1-GA':>7} {'10-GA':>7} {'10-GA any':>9} {'Ac':>7}"]
    for task_id, row in scores["tasks"].items():
        lines.append(
            f"{task_id:<10} {row['n']:>5} {_cell(row['one_grasp']):>7} "
            f"{_cell(row['ten_grasp']):>7} {_cell(row.get('ten_grasp_any')):>9} "
            f"{_cell(row['class_accuracy']):>7}"
        )
    run = scores.get("run")
    if run:
        lines.append(f"run over order {', '.join(run['order'])} ({run['rows']} rows)")
        for name in run["matrices"]:
            metrics = run[name]
            lines.append(
                f"  {name}: A_i  " + " ".join(_cell(v).strip() for v in metrics["average_accuracy"])
            )
            lines.append(
                f"  {name}: BF_i "
                + " ".join(_cell(v).strip() for v in metrics["backward_transfer"])
            )
            if metrics["lopez_paz_bwt"] is not None:
                lines.append(
                    f"  {name}: BWT (Lopez-Paz) {_cell(metrics['lopez_paz_bwt']).strip()}  "
                    f"forgetting (Chaudhry) {_cell(metrics['forgetting']).strip()}"
                )
    decode = dict(scores["decode"])
    preset, scale = decode.pop("preset", "custom"), decode.pop("width_scale")
    where = _SCALE_FROM.get(scores.get("width_scale_from"), scores.get("width_scale_from", "?"))
    lines.append(
        f"decode: preset {preset}, width scale {scale:g} px ({where}); "
        + ", ".join(f"{k}={v}" for k, v in decode.items())
    )
    return "\n".join(lines)


def write_scores(scores: dict, path) -> Path:
    """Write a score dict as strict JSON (temp name, then rename); returns the path.

    Raises
    ------
    ScoresWriteError
        The file cannot be written (full disk, read-only folder, ...); nothing is left
        behind, neither the temporary file nor a partial ``path``.
    """
    text = json.dumps(scores, indent=2, allow_nan=False) + "\n"
    return write_text(path, text, "scores", ScoresWriteError)
