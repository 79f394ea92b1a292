"""The build pipeline, in the order it runs.

``inputs`` (resolve sources, find candidates) → ``select`` (selection and splits) → ``worker`` (decode
once, render every task, encode) → ``store`` (the HDF5 layout) → ``manifest`` (hashes, verify) →
``preview`` (contact sheet). :func:`build` runs them all.

``build`` is imported lazily so that the loaders, which only need :mod:`.store`, stay cheap.
"""

__all__ = ["build", "BuildResult"]


def __getattr__(name):
    if name in __all__:
        from . import pipeline

        return getattr(pipeline, name)
    raise AttributeError(f"module 'jacquard_cl_gen.builder' has no attribute {name!r}")
