"""Continual-learning metrics on hand-computed matrices, with each paper's sign."""

import numpy as np
import pytest

from jacquard_cl_gen.errors import ArgumentError
from jacquard_cl_gen.score import cl_metrics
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


# The metrics per scenario (issue 31, item 4), against values computed by hand from a 3-task
# matrix (docs/metrics.md's worked example).
# a[i][j]: accuracy on task j after training tasks 0..i (docs/metrics.md)
A = [[0.8, 0.1, 0.2], [0.4, 0.9, 0.3], [0.6, 0.5, 0.7]]
B = [0.1, 0.2, 0.1]  # the untrained model's accuracy on each task


def test_seen_and_all_task_averages_differ_until_the_last_task():
    # ACC_i by hand: 0.8; (0.4 + 0.9) / 2 = 0.65; (0.6 + 0.5 + 0.7) / 3 = 0.6
    assert cl_metrics.seen_average_accuracy(A).tolist() == pytest.approx([0.8, 0.65, 0.6])
    # A_i by hand: 1.1 / 3, 1.6 / 3, 1.8 / 3
    assert cl_metrics.average_accuracy(A).tolist() == pytest.approx([1.1 / 3, 1.6 / 3, 0.6])
    assert cl_metrics.seen_average_accuracy([[0.2, 0.6]]).tolist() == pytest.approx([0.4])


def test_backward_transfer_signs_and_forgetting():
    # BF_2 = ((0.8 - 0.6) + (0.9 - 0.5)) / 2 = 0.3 ; BF_1 = 0.8 - 0.4 = 0.4
    bf = cl_metrics.backward_transfer(A)
    assert np.isnan(bf[0]) and bf[1:].tolist() == pytest.approx([0.4, 0.3])
    assert cl_metrics.lopez_paz_bwt(A) == pytest.approx(-0.3)  # GEM's sign: negative = forgot
    # max over earlier rows: task 0 best 0.8, task 1 best 0.9 -> (0.2 + 0.4) / 2
    assert cl_metrics.forgetting(A) == pytest.approx(0.3)
    # forgetting differs from BF when a task got better after it was trained
    rising = [[0.5, 0.0], [0.7, 0.9]]
    assert cl_metrics.forgetting(rising) == pytest.approx(-0.2)


def test_forward_transfer_needs_and_uses_the_reference():
    # (a[0][1] - b_1 + a[1][2] - b_2) / 2 = (0.1 - 0.2 + 0.3 - 0.1) / 2 = 0.05
    assert cl_metrics.forward_transfer(A, B) == pytest.approx(0.05)
    with pytest.raises(ArgumentError, match="one reference per task"):
        cl_metrics.forward_transfer(A, B[:2])
    with pytest.raises(ArgumentError, match="every row"):
        cl_metrics.forward_transfer(A[:2], B)


def _anytime(points):
    return {"eval_every": 4, "batch_size": 2, "points": points}


def test_anytime_curve_averages_the_seen_tasks_and_auc_weighs_by_samples():
    curve = _anytime(
        [
            {"samples": 0, "task": 0, "accuracy": {"one_grasp": [0.0, None, None]}},
            {"samples": 4, "task": 0, "accuracy": {"one_grasp": [0.5, None, None]}},
            {"samples": 6, "task": 0, "accuracy": {"one_grasp": [0.75, None, None]}},
            {"samples": 10, "task": 1, "accuracy": {"one_grasp": [0.25, 0.75, None]}},
            {"samples": 12, "task": 2, "accuracy": {"one_grasp": [0.5, 0.5, 0.8]}},
        ]
    )
    samples, accuracy = cl_metrics.anytime_curve(curve, "one_grasp")
    assert samples.tolist() == [0, 4, 6, 10, 12]
    assert accuracy.tolist() == pytest.approx([0.0, 0.5, 0.75, 0.5, 0.6])
    # (0*0 + 0.5*4 + 0.75*2 + 0.5*4 + 0.6*2) / 12 = 6.7 / 12
    assert cl_metrics.anytime_auc(samples, accuracy) == pytest.approx(6.7 / 12)
    # evaluations every Δn: the plain mean of the points
    assert cl_metrics.anytime_auc([5, 10, 15], [0.2, 0.4, 0.9]) == pytest.approx(0.5)
    missing = cl_metrics.anytime_curve(curve, "class_accuracy")[1]
    assert np.isnan(missing).all()
    with pytest.raises(ArgumentError, match="never decrease"):
        cl_metrics.anytime_auc([4, 2], [0.5, 0.5])
    with pytest.raises(ArgumentError, match="end above 0"):
        cl_metrics.anytime_auc([0], [0.5])
