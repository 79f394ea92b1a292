"""The online protocol's "anytime" curve: the test accuracy of every seen task during the stream.

With ``TrainConfig.online`` a task is one pass over its training stream (one epoch, in the
seeded order, batches of ``batch_size``) and the model after the stream is the task's model.
Every ``eval_every`` training samples, counted over the whole run, :meth:`AnytimeCurve.after_batch`
measures the accuracies on the test sets of the tasks seen so far; at each task's end the
point is the task's row of the test matrices (:meth:`AnytimeCurve.end`), so the last point of a
task equals that row. The points are ``RunResult.anytime["points"]``::

    {"samples": 24, "task": 1, "accuracy": {"one_grasp": [0.2, 0.1, None], ...}}

``samples``: training samples seen so far in the run; ``task``: the position in the order of the
task being trained; ``accuracy[metric][j]``: test accuracy on task j, None for j > task.
"""

from __future__ import annotations

from ..progress import echo
from ..score.results import METRIC_NAMES


class AnytimeCurve:
    """The curve points of the task at ``position`` of ``run`` (a :class:`.steps.Run`).

    Parameters
    ----------
    run : Run
    position : int
        The task being trained.
    points : list
        This task's points so far (those of a checkpoint when resumed), extended in place.
    """

    def __init__(self, run, position: int, points: list):
        self.run, self.position, self.points = run, position, points
        self.before = sum(len(train) for _, train, _ in run.stages[:position])
        self.size = len(run.stages[position][1])
        self.seen = 0

    def after_batch(self, images: int) -> None:
        """Count a step's ``images``; measure a point when the run's count passes a multiple
        of ``eval_every`` (not at the task's end: :meth:`end` gives that point)."""
        every = self.run.config.eval_every
        old = self.before + self.seen
        self.seen += images
        if (old + images) // every > old // every and self.seen < self.size:
            self.points.append(self._point(self._measure()))
            self.run.model.train()  # the stream goes on in training mode

    def end(self, row: list) -> list:
        """This task's points, the last one from its test ``row`` (every task of the order)."""
        self.seen = self.size
        return self.points + [self._point(row[: self.position + 1])]

    def _measure(self) -> list:
        run = self.run
        seen = zip(run.source.task_ids, run.tests[: self.position + 1])
        row = [
            run.heads.evaluate(
                run.model, test, task, self.position, run.collate, run.device, run.workers
            )
            for task, test in seen
        ]
        echo(
            f"{run.label(self.position)} after {self.before + self.seen} samples: test 1-GA "
            + ", ".join(f"{100 * r['one_grasp']:.1f}%" for r in row)
        )
        return row

    def _point(self, seen_row: list) -> dict:
        unseen = [None] * (len(self.run.tests) - len(seen_row))
        return {
            "samples": self.before + self.seen,
            "task": self.position,
            "accuracy": {m: [r[m] for r in seen_row] + unseen for m in METRIC_NAMES},
        }


def anytime_record(run) -> dict | None:
    """``RunResult.anytime`` of an online run; None for the epoch protocol."""
    if not run.config.online:
        return None
    return {
        "eval_every": int(run.config.eval_every),
        "batch_size": int(run.config.batch_size),
        "points": list(run.progress.anytime),
    }
