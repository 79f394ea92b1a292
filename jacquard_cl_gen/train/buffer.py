"""The replay buffer of the memory methods: a fixed quota of images per finished task.

The buffer stores (task id, index into that task's training set) pairs, not
images, so that it is tiny in a checkpoint and its samples are read (and
augmented) exactly like training data.
"""

from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from .config import derive_seed


class ReplayBuffer:
    """Per-task exemplar memory.

    Parameters
    ----------
    per_task : int
        Images kept from each finished task (the paper: 20 in Table 1).
    seed : int
        Root seed; the choice for a task depends only on (seed, task id, its size).
    """

    def __init__(self, per_task: int, seed: int):
        self.per_task = per_task
        self.seed = seed
        self.entries: Dict[str, List[int]] = {}

    def __len__(self) -> int:
        return sum(len(v) for v in self.entries.values())

    def add_task(self, task_id: str, n_train: int) -> List[int]:
        """Choose ``min(per_task, n_train)`` random training indices of a finished task."""
        rng = np.random.default_rng(derive_seed(self.seed, "buffer", task_id))
        chosen = rng.choice(n_train, size=min(self.per_task, n_train), replace=False)
        self.entries[task_id] = sorted(int(i) for i in chosen)
        return self.entries[task_id]

    def items(self) -> List[Tuple[str, int]]:
        """All (task id, index) pairs, in insertion order of the tasks."""
        return [(task, i) for task, indices in self.entries.items() for i in indices]

    def sample(
        self,
        rng: np.random.Generator,
        batch_size: int,
        dataset_of: Callable[[str], object],
        tasks: Optional[list] = None,
    ):
        """A mini-batch of buffer items (list of dataset item dicts), drawn without replacement;
        ``tasks``, when given, receives each item's task id (a multi-head model's heads)."""
        items = self.items()
        if not items:
            return []
        picks = sorted(rng.choice(len(items), size=min(batch_size, len(items)), replace=False))
        if tasks is not None:
            tasks.extend(items[p][0] for p in picks)
        return [dataset_of(items[p][0])[items[p][1]] for p in picks]

    def state_dict(self) -> dict:
        return {
            "per_task": self.per_task,
            "seed": self.seed,
            "entries": {k: list(v) for k, v in self.entries.items()},
        }

    def load_state_dict(self, state: dict) -> None:
        self.per_task = state["per_task"]
        self.seed = state["seed"]
        self.entries = {k: list(v) for k, v in state["entries"].items()}
