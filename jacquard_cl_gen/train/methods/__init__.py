"""The continual-learning methods as plugins over one loop, one file each.

Which methods exist, and which class is each one's plugin, is the catalogue's
(:data:`jacquard_cl_gen.train.catalogue.CATALOGUE`); this package only holds the plugins.
"""

import importlib
import inspect

from ..catalogue import CATALOGUE, method_entry
from ..config import TrainConfig, TrainError
from .base import Method, TaskContext


def plugin_class(name: str) -> type:
    """The :class:`Method` subclass of catalogue method ``name``."""
    entry = method_entry(name)
    if entry is None:
        raise TrainError(f"unknown method {name!r}")
    module, _, cls = entry.plugin.partition(":")
    plugin = getattr(importlib.import_module(f"{__name__}.{module}"), cls)
    if plugin.name != entry.name:
        raise TrainError(
            f"catalogue entry {entry.name!r} names plugin {entry.plugin}, "
            f"whose name is {plugin.name!r}"
        )
    try:
        inspect.signature(plugin).bind(None, **entry.defaults())
    except TypeError as exc:
        raise TrainError(
            f"plugin {entry.plugin} of method {entry.name!r} must take the config and its "
            f"hyperparameters {', '.join(entry.defaults()) or '(none)'} as keywords ({exc})"
        ) from None
    return plugin


def make_method(config: TrainConfig) -> Method:
    """The plugin for ``config.method``, given the config and the method's hyperparameters."""
    return plugin_class(config.method)(config, **config.hyperparameters)


# every plugin imported once, so that a catalogue entry naming a missing class fails at import
REGISTRY = {entry.name: plugin_class(entry.name) for entry in CATALOGUE}

__all__ = ["REGISTRY", "make_method", "plugin_class", "Method", "TaskContext"]
