"""Grasp geometry, training maps, decoding and the rectangle metric.

Submodules: ``rectangles`` (rows, corners, exact transforms), ``transforms``
(the matching image operations), ``maps`` (training maps) and ``raster`` (the
pixels each rectangle covers, exactly), ``decode`` (maps to
grasps), ``polygon`` (convex clipping), ``metric`` (exact rectangle metric and
accuracies), ``separation`` (which grasps of an image are different, for 10-GA).
"""

from .decode import DEFAULT_DECODE, PRESETS, DecodeConfig, decode_grasps, decode_preset
from .maps import GraspMaps, draw_map_batch, draw_maps
from .metric import (
    class_accuracy,
    grasp_iou,
    grasp_success,
    image_successes,
    one_grasp_accuracy,
    score_maps,
    ten_grasp_accuracy,
    ten_grasp_any_accuracy,
    valid_rectangles,
)
from .rectangles import FIELDS, as_rows, corners, phi, rot90, scale, zoom
from .separation import different_grasps, grasp_separation

__all__ = [
    "FIELDS",
    "as_rows",
    "corners",
    "phi",
    "rot90",
    "scale",
    "zoom",
    "GraspMaps",
    "draw_maps",
    "draw_map_batch",
    "DecodeConfig",
    "DEFAULT_DECODE",
    "PRESETS",
    "decode_preset",
    "decode_grasps",
    "grasp_iou",
    "grasp_success",
    "image_successes",
    "valid_rectangles",
    "one_grasp_accuracy",
    "ten_grasp_accuracy",
    "ten_grasp_any_accuracy",
    "class_accuracy",
    "score_maps",
    "different_grasps",
    "grasp_separation",
]
