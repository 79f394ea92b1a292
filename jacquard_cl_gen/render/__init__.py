"""Render one task of one scene: background, light, blur, each a pure function.

:func:`render_task` is the only entry point the build calls; the operations
live in :mod:`.backgrounds`, :mod:`.light`, :mod:`.blur` and :mod:`.composite`.
"""
from __future__ import annotations

import numpy as np

from jacquard_cl_gen.render.backgrounds import render_background
from jacquard_cl_gen.render.blur import gaussian_blur
from jacquard_cl_gen.render.composite import PreparedScene, composite, composite_prepared, prepare_scene
from jacquard_cl_gen.render import light
from jacquard_cl_gen.render.light import apply_light
from jacquard_cl_gen.render.pixels import lookup, to_uint8, unit
from jacquard_cl_gen.seeds import task_rng

__all__ = ["PreparedScene", "prepare_scene", "composite", "render_task", "task_rng",
           "render_background", "apply_light", "gaussian_blur"]


def render_task(task, prepared: PreparedScene, sample_id: str) -> tuple[np.ndarray, np.ndarray]:
    """Render ``task`` for one prepared scene.

    Parameters
    ----------
    task : TaskSpec
        Its ``background``, ``light`` and ``blur`` (each optional) are applied in that order:
        composite over the new background, relight, blur.
    prepared : PreparedScene
        The scene at the output size.
    sample_id : str
        ``"<object_id>/<scene>"``; with ``task.seed`` it seeds every random choice.

    Returns
    -------
    rgb : numpy.ndarray
        ``(S, S, 3)`` uint8. A task without operations returns ``prepared.rgb`` itself.
    depth : numpy.ndarray
        ``(S, S)`` float32 metres; ``prepared.depth`` itself unless the blur asks for depth.
    """
    if task.background is None and task.light is None and task.blur is None:
        return prepared.rgb, prepared.depth
    if task.background is not None:
        background = render_background(task.background, prepared.size, task_rng(task.seed, sample_id))
        image = composite_prepared(prepared, background)
        if task.light is not None:
            image = apply_light(image, prepared.alpha, task.light)
    elif task.light is None:
        image = unit(prepared.rgb)
    elif task.blur is None and light.pointwise(task.light):
        # each output level a function of the pixel's level and channel alone: one lookup
        return lookup(prepared.rgb, light.level_table(task.light)), prepared.depth
    else:
        image = light.relight_levels(prepared.rgb, prepared.alpha, task.light)
    depth = prepared.depth
    if task.blur is not None:
        image = gaussian_blur(image, task.blur.sigma)
        if task.blur.depth:
            depth = gaussian_blur(depth, task.blur.sigma)
    return to_uint8(image), depth
