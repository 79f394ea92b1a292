"""Render one task of one scene: background, light, blur, each a pure function.

:func:`render_task` is the only entry point the build calls; it runs the step of each of the
task's operations (the table :data:`jacquard_cl_gen.recipe.ops.OPERATIONS`) on one
:class:`~.frame.Frame`. The operations live in :mod:`.backgrounds`, :mod:`.light`, :mod:`.blur`
and :mod:`.composite`.
"""

from __future__ import annotations

import numpy as np

from jacquard_cl_gen.render.backgrounds import render_background
from jacquard_cl_gen.render.blur import gaussian_blur
from jacquard_cl_gen.render.composite import PreparedScene, composite, prepare_scene
from jacquard_cl_gen.render.frame import Frame
from jacquard_cl_gen.render.light import apply_light
from jacquard_cl_gen.seeds import task_rng

__all__ = [
    "PreparedScene",
    "prepare_scene",
    "composite",
    "render_task",
    "task_rng",
    "Frame",
    "render_background",
    "apply_light",
    "gaussian_blur",
]


def render_task(task, prepared: PreparedScene, sample_id: str) -> tuple[np.ndarray, np.ndarray]:
    """Render ``task`` for one prepared scene.

    Parameters
    ----------
    task : TaskSpec
        Its operations (``task.steps()``, in the order of the table
        :data:`jacquard_cl_gen.recipe.ops.OPERATIONS`: composite over the new background,
        relight, blur) are applied one after the other to one :class:`~.frame.Frame`.
    prepared : PreparedScene
        The scene at the output size.
    sample_id : str
        ``"<object_id>/<scene>"``; with ``task.seed`` it seeds every random choice.

    Returns
    -------
    rgb : numpy.ndarray
        ``(S, S, 3)`` uint8. A task without operations returns ``prepared.rgb`` itself.
    depth : numpy.ndarray
        ``(S, S)`` float32 metres; ``prepared.depth`` itself unless an operation changes depth.
    """
    frame = Frame(prepared, task.seed, sample_id)
    steps = task.steps()
    for index, (step, spec) in enumerate(steps):
        frame.last = index == len(steps) - 1
        step(frame, spec)
    return frame.result()
