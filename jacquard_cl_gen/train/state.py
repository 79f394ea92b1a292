"""What a checkpoint holds, as types: the run's progress and, inside a task, the task's.

One writer and one reader of the checkpoint's content (``to_dict`` / ``from_dict``); the
container around it (header, hash, ``weights_only`` reads, the checks of each entry's type
and of the run's identity) is :mod:`.checkpoint`'s. The dict layout is the checkpoint format
(``CHECKPOINT_KEYS`` / ``TASK_KEYS`` / ``PARTIAL_KEYS`` there): checkpoints written before these
types existed resume unchanged.

Examples
--------
>>> progress = Progress.fresh(("one_grasp",))
>>> progress.to_dict()
{'rows': {'one_grasp': []}, 'validation': {'one_grasp': []}, 'epochs': []}
>>> Progress.from_dict(progress.to_dict()) == progress
True
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Optional, Sequence


@dataclass
class Progress:
    """The result so far: one entry per finished task (``partial`` in a checkpoint).

    Attributes
    ----------
    rows : dict
        metric → the test rows so far (row i: accuracy on every task of the order after
        task i).
    validation : dict
        metric → the selected epoch's current-task validation accuracy, one per task.
    epochs : list
        One epoch log per task (``{"epoch", "lr", "loss", "val"}`` per epoch).
    anytime : list or None
        The online protocol's curve points so far (``RunResult.anytime["points"]``); None for
        the epoch protocol, and then not stored.
    """

    rows: dict
    validation: dict
    epochs: list
    anytime: Optional[list] = None

    @classmethod
    def fresh(cls, metrics: Sequence[str], online: bool = False) -> "Progress":
        return cls(
            rows={m: [] for m in metrics},
            validation={m: [] for m in metrics},
            epochs=[],
            anytime=[] if online else None,
        )

    def to_dict(self) -> dict:
        out = {"rows": self.rows, "validation": self.validation, "epochs": self.epochs}
        if self.anytime is not None:
            out["anytime"] = self.anytime
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "Progress":
        return cls(
            rows=data["rows"],
            validation=data["validation"],
            epochs=list(data["epochs"]),
            anytime=list(data["anytime"]) if data.get("anytime") is not None else None,
        )


@dataclass
class TaskState:
    """Inside a task, after its last finished epoch: everything the rest of the task needs.

    Attributes
    ----------
    epoch : int
        Epochs done.
    optimiser : dict
        Adam's ``state_dict()``.
    best, best_model : dict
        The best epoch's validation scores and weights so far.
    log, times : list
        The epoch log (into the result) and the epoch wall times (into the timing file).
    rng : dict
        Every random state the rest of the task draws from (:func:`.epochs.rng_state`).
    method : dict
        The method's within-task state (``task_state_dict``: SI's path integral).
    start_model : dict
        The weights the task started from (``before_task`` is called on them on resume).
    seconds : float
        Wall time spent in the task so far.
    anytime : list or None
        The online protocol's curve points of this task so far (None: epoch protocol).
    """

    epoch: int
    optimiser: dict
    best: Optional[dict]
    best_model: Optional[dict]
    log: list
    times: list
    rng: dict
    method: dict
    start_model: dict = field(default_factory=dict)
    seconds: float = 0.0
    anytime: Optional[list] = None

    def to_dict(self) -> dict:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        if self.anytime is None:
            del out["anytime"]
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "TaskState":
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})


@dataclass
class Checkpoint:
    """The whole content of ``<out>/.<name>.ckpt`` (module doc of :mod:`.checkpoint`).

    Attributes
    ----------
    identity : dict
        What the run is (config, tasks, build, init): a checkpoint of another run is refused.
    done : int
        Tasks finished.
    model, method : dict
        The network's and the method's ``state_dict()``.
    progress : Progress
        The result so far.
    task : TaskState or None
        The state inside task ``done`` (None between tasks).
    timing : dict
        Wall times so far (``epochs``, ``task_seconds``, ``sessions``).
    """

    identity: dict
    done: int
    model: dict
    method: dict
    progress: Progress
    task: Optional[TaskState] = None
    timing: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {
            "identity": self.identity,
            "done": self.done,
            "model": self.model,
            "method": self.method,
            "partial": self.progress.to_dict(),
            "task": self.task.to_dict() if self.task is not None else None,
            "timing": self.timing or {},
        }

    @classmethod
    def from_dict(cls, data: dict) -> "Checkpoint":
        return cls(
            identity=data["identity"],
            done=int(data["done"]),
            model=data["model"],
            method=data["method"],
            progress=Progress.from_dict(data["partial"]),
            task=TaskState.from_dict(data["task"]) if data["task"] is not None else None,
            timing=data["timing"],
        )

    def save(self, path) -> None:
        """Write it (temporary name + rename, :func:`.checkpoint.save_checkpoint`)."""
        from .checkpoint import save_checkpoint

        content = self.to_dict()
        save_checkpoint(
            path,
            identity=content["identity"],
            done=content["done"],
            model_state=content["model"],
            method_state=content["method"],
            partial=content["partial"],
            task=content["task"],
            timing=content["timing"],
        )

    @classmethod
    def load(cls, path, identity: dict, device=None) -> Optional["Checkpoint"]:
        """The checkpoint at ``path`` if any (:func:`.checkpoint.load_checkpoint`'s checks)."""
        from .checkpoint import load_checkpoint

        content = load_checkpoint(path, identity, device)
        return None if content is None else cls.from_dict(content)
