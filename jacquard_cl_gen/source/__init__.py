"""Reading a Jacquard release: scanning the tree, decoding one scene, categories."""

from .categories import (
    PAPER_CATEGORIES,
    CategoryAssignment,
    CategorySpec,
    resolve_categories,
    top_categories,
)
from .metadata import ObjectLabels, normalize_synset, read_object_labels
from .files import (
    SceneData,
    load_scene,
    load_scene_with_bytes,
    read_depth,
    read_file_bytes,
    read_mask,
    read_rgb,
)
from .grasps import read_grasps
from .scan import KINDS, Scene, scan, scene_paths

__all__ = [
    "KINDS",
    "Scene",
    "scan",
    "scene_paths",
    "SceneData",
    "load_scene",
    "load_scene_with_bytes",
    "read_file_bytes",
    "read_grasps",
    "read_rgb",
    "read_depth",
    "read_mask",
    "ObjectLabels",
    "CategorySpec",
    "CategoryAssignment",
    "PAPER_CATEGORIES",
    "normalize_synset",
    "read_object_labels",
    "resolve_categories",
    "top_categories",
]
