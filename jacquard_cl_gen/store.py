"""The HDF5 layout of a build: names written and read in one place.

See ``docs/benchmark.md`` and the output contract. ``/tasks/<task_id>/<split>/``
holds the arrays below; arrays that do not change between tasks are stored
once and hard-linked into every task group.
"""

FORMAT = "jacquard-cl"
FORMAT_VERSION = 1
SPLITS = ("train", "val", "test")
# per-split datasets
RGB, DEPTH, MASK, LABEL, SAMPLE_ID, GRASPS, GRASP_OFFSETS = (
    "rgb", "depth", "mask", "label", "sample_id", "grasps", "grasp_offsets")
ARRAYS = (RGB, DEPTH, MASK, LABEL, SAMPLE_ID, GRASPS, GRASP_OFFSETS)
# root attributes
ROOT_ATTRS = ("format", "format_version", "name", "version", "tool_version", "recipe",
              "recipe_sha256", "image_size", "source_size", "width_scale", "classes", "orders")


def split_group(task_id: str, split: str) -> str:
    """HDF5 path of one task's split group."""
    return f"/tasks/{task_id}/{split}"
