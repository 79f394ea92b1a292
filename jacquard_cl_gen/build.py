"""The old import path of the build pipeline, kept so that existing scripts still run.

The pipeline package is :mod:`jacquard_cl_gen.builder` (a folder named ``build/`` is skipped by
formatters and structure tools as build output). ``from jacquard_cl_gen.build import build`` and
``jacquard_cl_gen.build(...)`` both still work: importing this module binds it as the package's
``build`` attribute, so the module itself is callable and runs :func:`jacquard_cl_gen.builder.build`.
"""

import sys
import types

from .builder import BuildResult, build as _build

__all__ = ["build", "BuildResult"]

build = _build


class _CallableModule(types.ModuleType):
    def __call__(self, *args, **kwargs):
        return _build(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
