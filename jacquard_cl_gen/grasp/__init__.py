"""Grasp geometry, training maps, decoding and the rectangle metric.

Submodules: ``rectangles`` (rows, corners, exact transforms), ``transforms``
(the matching image operations), ``maps`` (training maps), ``decode`` (maps to
grasps), ``polygon`` (convex clipping), ``metric`` (exact rectangle metric and
accuracies).
"""
from .decode import DEFAULT_DECODE, DecodeConfig, decode_grasps
from .maps import GraspMaps, draw_maps
from .metric import (class_accuracy, grasp_iou, grasp_success, image_successes,
                     one_grasp_accuracy, score_maps, ten_grasp_accuracy)
from .rectangles import FIELDS, as_rows, corners, phi, rot90, scale, zoom

__all__ = [
    "FIELDS", "as_rows", "corners", "phi", "rot90", "scale", "zoom",
    "GraspMaps", "draw_maps", "DecodeConfig", "DEFAULT_DECODE", "decode_grasps",
    "grasp_iou", "grasp_success", "image_successes", "one_grasp_accuracy",
    "ten_grasp_accuracy", "class_accuracy", "score_maps",
]
