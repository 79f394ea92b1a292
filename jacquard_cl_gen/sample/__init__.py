"""Synthetic Jacquard generator: a release in the exact Jacquard layout, for trying everything.

``generate_sample(out_dir, scale="tiny"|"demo", seed=0, workers=None) -> Path``
writes ``Jacquard_Dataset_<k>/<object_id>/<scene>_<object_id>_{RGB.png,
perfect_depth.tiff, stereo_depth.tiff, mask.png, grasps.txt}`` and a
ShapeNetSem-style ``metadata.csv``. See ``docs/sample.md``.
"""

from .generate import SampleSummary, generate_sample, write_sample

__all__ = ["SampleSummary", "generate_sample", "write_sample"]
