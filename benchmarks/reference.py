"""The public GR-ConvNet code (skumra/robotic-grasping), imported from a checkout you supply.

The comparisons in ``benchmarks/metric.py`` and ``benchmarks/decode.py`` run its own
functions side by side with ours; nothing of it is copied into this project. Get it with
``git clone https://github.com/skumra/robotic-grasping`` and pass the folder as
``--reference``. It needs numpy, scikit-image, torch and matplotlib, all in the project's
``[test,train,plot]`` extras.
"""

import importlib
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np


def load(path) -> SimpleNamespace:
    """``grasp`` (utils/dataset_processing/grasp.py) and ``post_process_output`` of a checkout."""
    root = Path(path)
    if not (root / "utils" / "dataset_processing" / "grasp.py").is_file():
        raise SystemExit(
            f"{root}: not a checkout of skumra/robotic-grasping "
            "(no utils/dataset_processing/grasp.py)"
        )
    # it uses np.int / np.float, removed in numpy 1.24: restore them in this process only
    for name, value in (("int", int), ("float", float)):
        if name not in np.__dict__:
            setattr(np, name, value)
    import matplotlib

    matplotlib.use("Agg")
    sys.path.insert(0, str(root))
    grasp = importlib.import_module("utils.dataset_processing.grasp")
    post = importlib.import_module("inference.post_process")
    return SimpleNamespace(grasp=grasp, post_process_output=post.post_process_output)


def rectangles(ref, rows, truncate: bool = False):
    """Our rows ``x, y, theta_deg, opening, jaw`` as the public code's ``GraspRectangles``.

    The public code puts pixel centres at integer (row, column) coordinates, ours at
    ``c + ½``, so the corners move by −½; its angles are counter-clockwise. With
    ``truncate`` every corner is then cut to an integer, as its Jacquard loader does
    (``get_gtbb`` rotates by 0, which applies ``astype(int)``).
    """
    grs = ref.grasp.GraspRectangles(
        [
            ref.grasp.Grasp(np.array([y - 0.5, x - 0.5]), -np.deg2rad(theta), opening, jaw).as_gr
            for x, y, theta, opening, jaw in np.asarray(rows, dtype=np.float64)
        ]
    )
    if truncate:
        for gr in grs:
            gr.points = gr.points.astype(int)
    return grs


def grasps_to_rows(grasps) -> np.ndarray:
    """The public code's ``Grasp`` objects (centre = integer pixel) as our rows, ``(K, 5)``."""
    return np.array(
        [
            [g.center[1] + 0.5, g.center[0] + 0.5, -np.rad2deg(g.angle), g.length, g.width]
            for g in grasps
        ],
        dtype=np.float64,
    ).reshape(-1, 5)
