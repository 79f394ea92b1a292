"""The old import path of the build pipeline (0.1.0's ``jacquard_cl_gen/build/``), kept so that
existing scripts still run; importing it warns.

The pipeline package is :mod:`jacquard_cl_gen.builder` (a folder named ``build/`` is skipped by
formatters and structure tools as build output). ``from jacquard_cl_gen.build import build,
BuildResult`` still works. The package's attribute ``jacquard_cl_gen.build`` is the pipeline
function whether or not this module was imported (the package does not let the import bind this
module in its place).
"""

import warnings

from .builder import BuildResult, build

__all__ = ["build", "BuildResult"]

warnings.warn(
    "the module jacquard_cl_gen.build is deprecated: write 'from jacquard_cl_gen import build' "
    "(or 'from jacquard_cl_gen.builder import build, BuildResult')",
    FutureWarning,
    stacklevel=2,
)
