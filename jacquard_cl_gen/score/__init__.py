"""Scoring: predictions files (:mod:`.predictions`), the benchmark scores (:mod:`.scoring`) and the
continual-learning metrics (:mod:`.cl_metrics`)."""

from .cl_metrics import average_accuracy, backward_transfer, forgetting, lopez_paz_bwt
from .predictions import open_predictions, write_predictions
from .scoring import SCORES_FORMAT, format_table, score_predictions, write_scores

__all__ = [
    "score_predictions",
    "write_predictions",
    "open_predictions",
    "write_scores",
    "format_table",
    "SCORES_FORMAT",
    "average_accuracy",
    "backward_transfer",
    "lopez_paz_bwt",
    "forgetting",
]
