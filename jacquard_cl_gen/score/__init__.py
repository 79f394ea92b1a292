"""Scoring: predictions files (:mod:`.predictions`), the benchmark scores (:mod:`.scoring`) and the
continual-learning metrics (:mod:`.cl_metrics`)."""

from .cl_metrics import (
    anytime_auc,
    anytime_curve,
    average_accuracy,
    backward_transfer,
    forgetting,
    forward_transfer,
    lopez_paz_bwt,
    seen_average_accuracy,
)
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
    "seen_average_accuracy",
    "forward_transfer",
    "anytime_curve",
    "anytime_auc",
]
