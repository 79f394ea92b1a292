"""Continual-learning metrics on hand-computed matrices, with each paper's sign."""

import numpy as np
import pytest

from jacquard_cl_gen.score.cl_metrics import (
    average_accuracy,
    backward_transfer,
    forgetting,
    lopez_paz_bwt,
    summarize,
)

# a[i][j]: accuracy on task position j after training positions 0..i
A3 = np.array(
    [
        [0.80, 0.10, 0.20],
        [0.85, 0.90, 0.30],  # task 0 improved after task 1 (backward gain)
        [0.50, 0.70, 0.95],
    ]
)


def test_three_tasks_by_hand():
    np.testing.assert_allclose(
        average_accuracy(A3), [1.10 / 3, 2.05 / 3, 2.15 / 3]
    )  # over all T tasks
    bf = backward_transfer(A3)
    assert np.isnan(bf[0])
    assert bf[1] == pytest.approx(0.80 - 0.85)  # negative: no forgetting
    assert bf[2] == pytest.approx(((0.80 - 0.50) + (0.90 - 0.70)) / 2)  # positive = forgetting
    assert lopez_paz_bwt(A3) == pytest.approx(
        ((0.50 - 0.80) + (0.70 - 0.90)) / 2
    )  # negative = forgetting
    assert forgetting(A3) == pytest.approx(
        ((0.85 - 0.50) + (0.90 - 0.70)) / 2
    )  # max over earlier rows


def ten_task_matrix():
    """0.9 when just learnt, losing 0.05 per later task, 0.2 on unseen tasks."""
    i, j = np.mgrid[0:10, 0:10]
    return np.where(j > i, 0.2, 0.9 - 0.05 * (i - j))


def test_ten_tasks_closed_forms():
    a = ten_task_matrix()
    i = np.arange(10)
    seen = 0.9 * i - 0.05 * i * (i + 1) / 2
    np.testing.assert_allclose(average_accuracy(a), (seen + 0.9 + 0.2 * (9 - i)) / 10)
    np.testing.assert_allclose(backward_transfer(a)[1:], 0.05 * (i[1:] + 1) / 2)
    assert lopez_paz_bwt(a) == pytest.approx(-0.25)
    assert forgetting(a) == pytest.approx(0.25)


def test_no_forgetting_gives_zero_and_signs_flip():
    a = np.triu(np.full((4, 4), 0.7)) + np.tril(np.full((4, 4), 0.7), -1)
    assert (
        np.nanmax(np.abs(backward_transfer(a))) == 0
        and lopez_paz_bwt(a) == 0
        and forgetting(a) == 0
    )
    improving = np.tril(np.full((3, 3), 0.5)) + np.tril(np.ones((3, 3)), -1) * 0.1
    assert backward_transfer(improving)[2] < 0 and lopez_paz_bwt(improving) > 0


def test_partial_runs_and_shapes():
    partial = A3[:2]
    np.testing.assert_allclose(average_accuracy(partial), [1.10 / 3, 2.05 / 3])
    assert backward_transfer(partial)[1] == pytest.approx(-0.05)
    with pytest.raises(ValueError):
        lopez_paz_bwt(partial)
    with pytest.raises(ValueError):
        average_accuracy(np.zeros((4, 3)))
    summary = summarize(partial)
    assert summary["backward_transfer"][0] is None and summary["lopez_paz_bwt"] is None
    assert summarize(A3)["forgetting"] == pytest.approx(0.275)
