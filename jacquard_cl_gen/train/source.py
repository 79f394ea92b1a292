"""Where the trainer gets its data: the build's tasks as torch datasets.

A :class:`BuildSource` hands out one dataset per (task, split), applying the
config's size, augmentation (train only) and seeded subsets. Everything the
loop needs to rebuild a dataset after a resume is (task id, split).
"""

from typing import List, Optional

import numpy as np
from torch.utils.data import Dataset

from .. import buildfile
from .config import TrainConfig, TrainError, derive_seed


class SubsetDataset(Dataset):
    """A fixed subset of a dataset that forwards ``set_epoch`` and ``targets``."""

    def __init__(self, dataset, indices):
        self.dataset = dataset
        self.indices = [int(i) for i in indices]

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, n):
        return self.dataset[self.indices[n]]

    def __getitems__(self, ns):
        """A DataLoader's batch fetch, forwarded (``GraspDataset`` then draws the batch at once)."""
        indices = [self.indices[n] for n in ns]
        fetch = getattr(self.dataset, "__getitems__", None)
        return fetch(indices) if fetch is not None else [self.dataset[i] for i in indices]

    def set_epoch(self, epoch: int) -> None:
        if hasattr(self.dataset, "set_epoch"):
            self.dataset.set_epoch(epoch)

    def preload(self):
        """Fill the wrapped dataset's cache with this subset's samples only."""
        if getattr(self.dataset, "cache", False):
            for i in self.indices:
                self.dataset._raw(i)
        return self

    @property
    def targets(self):
        return [self.dataset.targets[i] for i in self.indices]


def subset_indices(n: int, limit: Optional[int], *seed_parts) -> np.ndarray:
    """Sorted seeded random choice of ``min(n, limit)`` of ``range(n)``; all when limit is None."""
    if limit is None or limit >= n:
        return np.arange(n)
    rng = np.random.default_rng(derive_seed(*seed_parts))
    return np.sort(rng.choice(n, size=limit, replace=False))


class BuildSource:
    """Datasets of one build for one training config.

    Parameters
    ----------
    path : str or Path
        The build folder (or its ``.h5``).
    config : TrainConfig
    cache : bool
        Datasets keep their decoded arrays in memory (``GraspDataset(cache=True)``); a speed
        switch, items are byte-identical.
    """

    def __init__(self, path, config: TrainConfig, cache: bool = False):
        self.cache = bool(cache)
        from .. import data

        self.path = path
        self.config = config
        from ..score.results import build_provenance

        build = data.info(path)  # the root attributes, checked once (LoadError if damaged)
        try:
            _, order = data.resolve_order(path, config.order, config.tasks or None)
        except data.OrderError as exc:  # the option's name, for the command line
            where = f"--order {config.order}" + (f" --tasks {config.tasks}" if config.tasks else "")
            raise TrainError(f"{where}: {exc}") from None
        self.task_ids: List[str] = order
        with buildfile.errors_as(TrainError):
            empty = buildfile.empty_splits(path, self.task_ids, buildfile.SPLITS)
        if empty:
            task, split = empty[0]
            raise TrainError(
                f"{path}: {buildfile.split_group(task, split)} holds no samples; training "
                "fits on train, selects on val and scores on test of every task it runs, so "
                "each needs scenes (a recipe with val: 0 builds a set for scoring only)"
            )
        self.classes = list(build.classes)
        self.image_size = build.image_size
        self.info = {**build_provenance(build), "orders": [list(o) for o in build.orders]}
        self.size = config.size or self.image_size

    @property
    def n_classes(self) -> int:
        return len(self.classes)

    def dataset(self, task_id: str, split: str):
        """The dataset of one task's split (train augmented when the config says so)."""
        from ..torch_data import GraspDataset

        augment = self.config.augment and split == "train"
        full = GraspDataset(
            self.path,
            task_id,
            split,
            augment=augment,
            size=self.size,
            seed=derive_seed(self.config.seed, "augment", task_id),
            cache=self.cache,
        )
        limit = self.config.max_train if split == "train" else self.config.max_eval
        indices = subset_indices(len(full), limit, self.config.seed, "subset", task_id, split)
        return full if len(indices) == len(full) else SubsetDataset(full, indices)
