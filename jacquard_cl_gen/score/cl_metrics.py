"""Continual-learning metrics from an accuracy matrix.

``a[i][j]`` is the accuracy on the test set of the task at position ``j`` of
the training order, after training on positions ``0..i``. ``a`` has shape
``(R, T)``: ``R <= T`` rows when a run stopped early (the final-row metrics
:func:`lopez_paz_bwt` and :func:`forgetting` need ``R == T``).

Signs differ between papers, so every function says which way is forgetting:

- :func:`average_accuracy` — the paper's ``A_i``: mean over **all** ``T`` tasks.
- :func:`backward_transfer` — the paper's ``BF_i``, **positive = forgetting**.
- :func:`lopez_paz_bwt` — Lopez-Paz & Ranzato's BWT, **negative = forgetting**.
- :func:`forgetting` — Chaudhry et al.'s average forgetting, **positive = forgetting**.
"""

from __future__ import annotations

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
