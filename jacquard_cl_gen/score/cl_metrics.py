"""Continual-learning metrics from an accuracy matrix.

``a[i][j]`` is the accuracy on the test set of the task at position ``j`` of
the training order, after training on positions ``0..i``. ``a`` has shape
``(R, T)``: ``R <= T`` rows when a run stopped early (the final-row metrics
:func:`lopez_paz_bwt` and :func:`forgetting` need ``R == T``).

Signs differ between papers, so every function says which way is forgetting:

- :func:`average_accuracy` — the paper's ``A_i``: mean over **all** ``T`` tasks.
- :func:`seen_average_accuracy` — ``ACC_i``: mean over the ``i + 1`` tasks **seen** so far.
- :func:`backward_transfer` — the paper's ``BF_i``, **positive = forgetting**.
- :func:`lopez_paz_bwt` — Lopez-Paz & Ranzato's BWT, **negative = forgetting**.
- :func:`forgetting` — Chaudhry et al.'s average forgetting, **positive = forgetting**.
- :func:`forward_transfer` — Lopez-Paz & Ranzato's FWT against a reference row ``b``
  (the accuracy of the untrained model), **positive = earlier tasks helped**.
- :func:`anytime_auc` — Koh et al.'s area under the accuracy-vs-samples curve of an online
  run (:func:`anytime_curve`), normalised by the samples seen.

Every scenario (``docs/scenarios.md``) is scored with these; ``docs/metrics.md`` has a worked
example.
"""

from __future__ import annotations

from typing import Mapping, Tuple

from numpy.typing import ArrayLike

import numpy as np

from ..errors import ArgumentError


def _matrix(a, square: bool = False) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] == 0 or a.shape[0] > a.shape[1]:
        raise ArgumentError(f"accuracy matrix must be (R, T) with 1 <= R <= T, got shape {a.shape}")
    if square and a.shape[0] != a.shape[1]:
        raise ArgumentError(f"this metric needs every row of the run: (T, T), got shape {a.shape}")
    return a


def average_accuracy(a) -> np.ndarray:
    """The paper's average accuracy after each training position.

    ``A_i = (1/T) Σ_{j=0}^{T-1} a[i][j]`` — over all tasks, seen or not.

    Parameters
    ----------
    a : array_like, (R, T)

    Returns
    -------
    ndarray, (R,) float64

    Examples
    --------
    >>> a = [[0.9, 0.1, 0.0], [0.6, 0.8, 0.2], [0.5, 0.7, 0.9]]
    >>> average_accuracy(a).round(4).tolist()
    [0.3333, 0.5333, 0.7]
    """
    return _matrix(a).mean(axis=1)


def seen_average_accuracy(a) -> np.ndarray:
    """Average accuracy over the tasks seen so far after each training position.

    ``ACC_i = (1/(i+1)) Σ_{j<=i} a[i][j]``; after the last task it equals ``A_{T-1}``.
    A one-row (joint / offline) matrix has seen every task: its ``ACC`` is its ``A``.

    Parameters
    ----------
    a : array_like, (R, T)

    Returns
    -------
    ndarray, (R,) float64

    Examples
    --------
    >>> a = [[0.9, 0.1, 0.0], [0.6, 0.8, 0.2], [0.5, 0.7, 0.9]]
    >>> seen_average_accuracy(a).round(4).tolist()
    [0.9, 0.7, 0.7]
    """
    a = _matrix(a)
    if a.shape[0] == 1:
        return a.mean(axis=1)
    return np.array([a[i, : i + 1].mean() for i in range(a.shape[0])])


def backward_transfer(a) -> np.ndarray:
    """The paper's backward transfer after each training position, positive = forgetting.

    ``BF_i = (1/i) Σ_{j<i} (a[j][j] − a[i][j])`` for ``i >= 1``.

    Parameters
    ----------
    a : array_like, (R, T)

    Returns
    -------
    ndarray, (R,) float64
        ``BF_i`` at index ``i``; index 0 is NaN (nothing learnt before the
        first task), so indices match training positions.

    Examples
    --------
    >>> a = [[0.9, 0.1, 0.0], [0.6, 0.8, 0.2], [0.5, 0.7, 0.9]]
    >>> backward_transfer(a).round(4).tolist()
    [nan, 0.3, 0.25]
    """
    a = _matrix(a)
    rows = a.shape[0]
    result = np.full(rows, np.nan)
    diagonal = np.diagonal(a)[:rows]
    for i in range(1, rows):
        result[i] = np.mean(diagonal[:i] - a[i, :i])
    return result


def lopez_paz_bwt(a) -> float:
    """Lopez-Paz & Ranzato (2017) backward transfer, negative = forgetting.

    ``BWT = (1/(T−1)) Σ_{j<T−1} (a[T−1][j] − a[j][j])``; needs ``(T, T)``, T >= 2.

    Examples
    --------
    >>> a = [[0.9, 0.1, 0.0], [0.6, 0.8, 0.2], [0.5, 0.7, 0.9]]
    >>> round(lopez_paz_bwt(a), 4)
    -0.25
    """
    a = _matrix(a, square=True)
    t = a.shape[0]
    if t < 2:
        raise ArgumentError("backward transfer needs at least two tasks")
    return float(np.mean(a[t - 1, : t - 1] - np.diagonal(a)[: t - 1]))


def forgetting(a) -> float:
    """Chaudhry et al. (2018) average forgetting, positive = forgetting.

    ``F = (1/(T−1)) Σ_{j<T−1} max_{l<T−1} (a[l][j] − a[T−1][j])``; needs ``(T, T)``, T >= 2.
    The maximum runs over all earlier rows ``l < T−1`` as written in the
    benchmark specification (rows before task ``j`` was trained count too).

    Examples
    --------
    >>> a = [[0.9, 0.1, 0.0], [0.6, 0.8, 0.2], [0.5, 0.7, 0.9]]
    >>> round(forgetting(a), 4)
    0.25
    """
    a = _matrix(a, square=True)
    t = a.shape[0]
    if t < 2:
        raise ArgumentError("forgetting needs at least two tasks")
    best_before = a[: t - 1, : t - 1].max(axis=0)
    return float(np.mean(best_before - a[t - 1, : t - 1]))


def forward_transfer(a, reference) -> float:
    """Lopez-Paz & Ranzato (2017) forward transfer, positive = earlier tasks helped.

    ``FWT = (1/(T−1)) Σ_{j>=1} (a[j−1][j] − b_j)``: the accuracy on task ``j`` just before it
    is trained, against ``b_j``, the accuracy on task ``j`` of the model at its
    initialisation; needs ``(T, T)``, T >= 2.

    Parameters
    ----------
    a : array_like, (T, T)
    reference : array_like, (T,)
        ``b``: the untrained model's accuracy on each task (``RunResult.reference``).

    Examples
    --------
    >>> a = [[0.9, 0.1, 0.0], [0.6, 0.8, 0.2], [0.5, 0.7, 0.9]]
    >>> round(forward_transfer(a, [0.0, 0.05, 0.1]), 4)
    0.075
    """
    a = _matrix(a, square=True)
    t = a.shape[0]
    b = np.asarray(reference, dtype=np.float64)
    if b.shape != (t,):
        raise ArgumentError(f"forward transfer needs one reference per task: ({t},), got {b.shape}")
    if t < 2:
        raise ArgumentError("forward transfer needs at least two tasks")
    return float(np.mean(np.diagonal(a, offset=1) - b[1:]))


def anytime_curve(anytime: Mapping, metric: str) -> Tuple[np.ndarray, np.ndarray]:
    """The accuracy-vs-samples curve of an online run: at each point, the mean accuracy over
    the tasks seen so far (``j <= task``), as ``ACC_i`` mid-stream.

    Parameters
    ----------
    anytime : mapping
        ``RunResult.anytime``: ``points`` of ``{"samples", "task", "accuracy"}``.
    metric : str
        One of ``evaluation.METRIC_NAMES``.

    Returns
    -------
    samples, accuracy : ndarray (K,) int64, ndarray (K,) float64
        NaN accuracy at every point when the run did not measure ``metric``.

    Examples
    --------
    >>> curve = {"points": [
    ...     {"samples": 4, "task": 0, "accuracy": {"one_grasp": [0.5, None]}},
    ...     {"samples": 8, "task": 1, "accuracy": {"one_grasp": [0.25, 0.75]}}]}
    >>> samples, accuracy = anytime_curve(curve, "one_grasp")
    >>> samples.tolist(), accuracy.tolist()
    ([4, 8], [0.5, 0.5])
    """
    points = anytime["points"]
    samples = np.array([p["samples"] for p in points], dtype=np.int64)
    accuracy = np.full(len(points), np.nan)
    for k, point in enumerate(points):
        values = point["accuracy"].get(metric)
        if values is not None:
            accuracy[k] = np.mean(np.asarray(values[: point["task"] + 1], dtype=np.float64))
    return samples, accuracy


def anytime_auc(samples: ArrayLike, accuracy: ArrayLike) -> float:
    """Koh et al. (ICLR 2022) area under the accuracy-vs-samples curve, normalised.

    ``A_AUC = (1/n_K) Σ_k acc_k · (n_k − n_{k−1})``, ``n_0 = 0`` before the first point: each
    evaluation stands for the samples trained since the one before (a point at 0 samples, or
    a second one at the same count, weighs nothing).
    With evaluations every Δn samples this is ``(1/K) Σ_k acc(k·Δn)``: their
    ``Σ_k acc(k·Δn) · Δn`` divided by the ``K·Δn`` samples seen.

    Parameters
    ----------
    samples : array_like of int, (K,)
        Training samples seen at each evaluation, never decreasing, the last > 0.
    accuracy : array_like of float, (K,)
        The accuracy there (:func:`anytime_curve`).

    Examples
    --------
    >>> round(anytime_auc([4, 8, 10], [0.5, 0.25, 0.75]), 4)
    0.45
    """
    n = np.asarray(samples, dtype=np.float64)
    acc = np.asarray(accuracy, dtype=np.float64)
    if n.ndim != 1 or n.shape != acc.shape or n.size == 0:
        raise ArgumentError(
            f"anytime_auc needs K samples and K accuracies, got {n.shape}, {acc.shape}"
        )
    steps = np.diff(n, prepend=0.0)
    if np.any(steps < 0) or n[-1] <= 0:
        raise ArgumentError("anytime_auc needs sample counts that never decrease and end above 0")
    return float(np.sum(acc * steps) / n[-1])


def summarize(a) -> dict:
    """Every metric of one accuracy matrix as JSON-ready values (NaN → None).

    Returns
    -------
    dict
        ``average_accuracy`` and ``backward_transfer`` (lists, one per row),
        ``lopez_paz_bwt`` and ``forgetting`` (floats, None unless the run is complete).

    Examples
    --------
    >>> scores = summarize([[0.9, 0.1], [0.6, 0.8]])
    >>> scores['backward_transfer'], round(scores['forgetting'], 4)
    ([None, 0.30000000000000004], 0.3)
    >>> summarize([[0.9, 0.1]])['lopez_paz_bwt'] is None
    True
    """
    a = _matrix(a)
    complete = a.shape[0] == a.shape[1] and a.shape[0] >= 2
    return {
        "average_accuracy": _json_list(average_accuracy(a)),
        "backward_transfer": _json_list(backward_transfer(a)),
        "lopez_paz_bwt": lopez_paz_bwt(a) if complete else None,
        "forgetting": forgetting(a) if complete else None,
    }


def _json_list(values: np.ndarray) -> list:
    return [None if np.isnan(v) else float(v) for v in values]
