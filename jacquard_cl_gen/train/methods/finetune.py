"""Fine-tuning (lower bound) and offline joint training (upper bound)."""

from .base import Method


class Finetune(Method):
    """Sequential training, no protection against forgetting."""

    name = "finetune"


class Offline(Method):
    """Joint training on all tasks' training sets at once; evaluated once at the end.

    The loop trains a single "task" whose train / val sets are the union of
    every task's (its catalogue entry says ``joint=True``); its accuracy matrices have one row.
    """

    name = "offline"
