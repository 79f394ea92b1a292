"""The trainer's class head per the build's scenario: masks, task heads, scoring per cell.

A build's scenario (``docs/scenarios.md``) names its class head. The trainer follows it:

- ``all`` (the paper, and every build without a scenario): one head over every class, as before;
- ``seen`` (class-incremental, NIC): one head whose units of classes not yet seen are masked
  while a task trains (their logits are left out of the cross-entropy, the usual NC practice)
  and at its tests; the class prediction is among the classes of the tasks trained so far;
- ``per-task`` (task labels at test): the class prediction is among the tested task's own
  classes; with ``--multi-head`` the network has one class head per task, picked by the task
  id at training and test (:class:`~.model.GraspNet`'s ``task_heads``).

Every score goes through the evaluation core's :func:`~jacquard_cl_gen.score.evaluation.allowed_classes`,
as at every other door.
"""

from typing import Optional

from .. import data
from ..score import evaluation
from .config import TrainConfig, TrainError
from .evaluate import evaluate


class ClassHeads:
    """The class head of one run: the build's scenario, the run's order and method.

    Parameters
    ----------
    build : str or Path
    config : TrainConfig
    task_ids : sequence of str
        The run's tasks in training order.
    joint : bool
        One stage over every task (the joint method): its one stage is the last row.

    Raises
    ------
    TrainError
        ``multi_head`` on a build that gives no task labels at training and test, or with a
        joint method (one line saying why).
    """

    def __init__(self, build, config: TrainConfig, task_ids, joint: bool):
        self.scenario = data.scenario(build)
        self.task_ids = list(task_ids)
        self.joint = bool(joint)
        self.head = "all" if self.scenario is None else self.scenario["class_head"]
        self.multi_head = bool(config.multi_head)
        if self.multi_head:
            labels = (self.scenario or {}).get("task_labels", {"train": False, "test": False})
            if not (labels.get("train") and labels.get("test")):
                raise TrainError(
                    f"--multi-head needs a build that gives task labels at training and test "
                    f"(scenario task_labels: true, docs/scenarios.md); this one gives "
                    f"train {bool(labels.get('train'))}, test {bool(labels.get('test'))}"
                )
            if self.joint:
                raise TrainError(
                    f"--multi-head: method {config.method} trains every task in one stage, "
                    f"whose batches mix tasks; it has no task id per batch to pick a head with"
                )

    def task_heads(self) -> Optional[list]:
        """``GraspNet(task_heads=...)``: each task's classes in order, or None (one head)."""
        if not self.multi_head:
            return None
        return [data_classes(self.scenario, t) for t in self.task_ids]

    def row(self, position: int) -> int:
        """The matrix row of training stage ``position``."""
        return len(self.task_ids) - 1 if self.joint else int(position)

    def allowed(self, position: int, task: str) -> Optional[list]:
        """The classes a prediction on ``task`` may name after stage ``position`` (None = all);
        a joint stage's validation, which mixes every task, gets those of every task."""
        task = task if task in self.task_ids else None
        return evaluation.allowed_classes(self.scenario, self.task_ids, self.row(position), task)

    def begin_stage(self, model, position: int) -> None:
        """Before stage ``position`` trains: mask the units of classes not yet seen (``seen``
        head) and pick the stage's task head (multi-head)."""
        if self.head == "seen" and not self.multi_head:
            model.set_active_classes(self.allowed(position, None))
        if self.multi_head:
            model.current_head = int(position)

    def evaluate(self, model, dataset, task: str, position: int, collate, device, workers=0):
        """:func:`~.evaluate.evaluate` of ``dataset`` (of ``task``) after stage ``position``,
        through the task's head, the class among the allowed classes."""
        head = model.current_head
        if self.multi_head and task in self.task_ids:
            model.current_head = self.task_ids.index(task)
        try:
            return evaluate(
                model,
                dataset,
                collate,
                device,
                workers=workers,
                allowed=self.allowed(position, task),
            )
        finally:
            model.current_head = head

    def record(self) -> Optional[dict]:
        """The scenario to stamp on the result (``RunResult.scenario``)."""
        return self.scenario


def data_classes(scenario, task: str) -> list:
    """The labels of task ``task``'s classes in a scenario record."""
    return [int(c) for c in scenario["tasks"][task]["classes"]]
