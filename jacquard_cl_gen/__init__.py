"""jacquard-cl-gen: the Jacquard-CL continual grasp detection benchmark.

The public API, by the job it does (each name is importable from here):

- build and check: :func:`build`, :class:`BuildResult`, :func:`verify`, :func:`load_recipe`;
- read a Jacquard release: :func:`scan`, :class:`Scene`, :func:`load_scene`, :func:`read_grasps`;
- load a build: :func:`load` (a :class:`Split` of :class:`Sample`), :func:`tasks`, :func:`orders`,
  :func:`classes`;
- grasps and the metric: :func:`decode_grasps`, :class:`DecodeConfig`, :data:`DEFAULT_DECODE`,
  :func:`draw_maps`, :func:`grasp_iou`, :func:`grasp_success`, :func:`score_maps`,
  :func:`one_grasp_accuracy`, :func:`ten_grasp_accuracy`, :func:`ten_grasp_any_accuracy`,
  :func:`class_accuracy`;
- score: :func:`write_predictions`, :func:`open_predictions`, :func:`score_predictions`,
  :func:`average_accuracy`, :func:`backward_transfer`, :func:`lopez_paz_bwt`, :func:`forgetting`;
- errors: :class:`JclError`.

The PyTorch dataset (:mod:`jacquard_cl_gen.torch_data`), the trainer (:mod:`jacquard_cl_gen.train`) and
the Avalanche benchmark (:mod:`jacquard_cl_gen.avalanche`) need their optional extras and are
imported from their modules.
"""

import sys as _sys
import types as _types

__version__ = "0.2.0"

# The public API is re-exported lazily so that `import jacquard_cl_gen` stays
# cheap and never pulls in torch.
_EXPORTS = {
    "build": "builder",
    "BuildResult": "builder",
    "verify": "builder.verify",
    "load_recipe": "recipe",
    "scan": "source",
    "read_grasps": "source",
    "load_scene": "source",
    "Scene": "source",
    "load": "data",
    "tasks": "data",
    "orders": "data",
    "classes": "data",
    "Split": "data",
    "Sample": "data",
    "decode_grasps": "grasp",
    "grasp_iou": "grasp",
    "grasp_success": "grasp",
    "draw_maps": "grasp",
    "score_maps": "grasp",
    "DecodeConfig": "grasp",
    "DEFAULT_DECODE": "grasp",
    "one_grasp_accuracy": "grasp",
    "ten_grasp_accuracy": "grasp",
    "ten_grasp_any_accuracy": "grasp",
    "class_accuracy": "grasp",
    "write_predictions": "score.predictions",
    "open_predictions": "score.predictions",
    "score_predictions": "score.scoring",
    "average_accuracy": "score.cl_metrics",
    "backward_transfer": "score.cl_metrics",
    "lopez_paz_bwt": "score.cl_metrics",
    "forgetting": "score.cl_metrics",
    "JclError": "errors",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        module = importlib.import_module(f"jacquard_cl_gen.{_EXPORTS[name]}")
        return getattr(module, name)
    raise AttributeError(f"module 'jacquard_cl_gen' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))


class _Package(_types.ModuleType):
    """This package's module object: its ``build`` is always the pipeline function.

    Importing the deprecated module ``jacquard_cl_gen.build`` (``build.py``) would bind that
    module as the package's ``build`` attribute, so that ``jacquard_cl_gen.build`` would change
    with what happened to be imported; the package keeps the function instead.
    """

    def __setattr__(self, name, value):
        if name == "build" and isinstance(value, _types.ModuleType):
            return
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package
