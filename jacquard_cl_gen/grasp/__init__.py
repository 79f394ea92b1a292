"""Grasp geometry, training maps, decoding and the rectangle metric.

Submodules: ``rectangles`` (rows, corners, exact transforms), ``transforms``
(the matching image operations), ``maps`` (training maps), ``decode`` (maps to
grasps), ``metric`` (exact rectangle metric and accuracies).
"""
from .rectangles import FIELDS, as_rows, corners, phi, rot90, scale, zoom  # noqa: F401

try:  # filled in by the maps / decode / metric modules
    from .maps import GraspMaps, draw_maps  # noqa: F401
except ImportError:  # pragma: no cover - during development only
    pass
try:
    from .decode import DecodeConfig, DEFAULT_DECODE, decode_grasps  # noqa: F401
except ImportError:  # pragma: no cover
    pass
try:
    from .metric import (class_accuracy, grasp_iou, grasp_success,  # noqa: F401
                         one_grasp_accuracy, ten_grasp_accuracy)
except ImportError:  # pragma: no cover
    pass
