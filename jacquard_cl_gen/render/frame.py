"""The image of one (task, scene) as it passes through the task's operations.

:func:`jacquard_cl_gen.render.render_task` hands one :class:`Frame` to each operation's step in
turn. A frame keeps the scene's 8-bit levels untouched for as long as no step needed floats, so
that a light alone can relight the levels directly (and, when it is the last step and
pointwise, by one table lookup), and it converts to float only when a step asks
(:meth:`Frame.float_image`). Every step sees the same frame interface, so an operation added
to the table runs wherever it stands in the order: no step can end the chain early.
"""

from __future__ import annotations

import numpy as np

from jacquard_cl_gen.render.pixels import to_uint8, unit
from jacquard_cl_gen.seeds import task_rng


class Frame:
    """One scene being rendered for one task.

    Attributes
    ----------
    prepared : PreparedScene
        The scene at the output size ``S`` (its ``rgb``, ``alpha``, ``depth``, ``size``).
    levels : numpy.ndarray
        ``(S, S, 3)`` uint8: the current image while :attr:`image` is ``None``.
    image : numpy.ndarray or None
        ``(S, S, 3)`` float32 in ``[0, 1]`` once a step has worked in floats.
    depth : numpy.ndarray
        ``(S, S)`` float32 metres; ``prepared.depth`` itself until a step changes depth.
    last : bool
        Whether the step now running is the task's last (set by ``render_task``).
    """

    def __init__(self, prepared, task_seed: int, sample_id: str):
        self.prepared = prepared
        self.levels = prepared.rgb
        self.image = None
        self.depth = prepared.depth
        self.last = False
        self._seed, self._sample_id = task_seed, sample_id
        self._rng = None

    @property
    def size(self) -> int:
        """The output side ``S`` in pixels."""
        return self.prepared.size

    def rng(self) -> np.random.Generator:
        """The (task, scene) generator, :func:`jacquard_cl_gen.seeds.task_rng`, made on first use
        and shared by the steps that follow."""
        if self._rng is None:
            self._rng = task_rng(self._seed, self._sample_id)
        return self._rng

    def float_image(self) -> np.ndarray:
        """The current image as float32 in ``[0, 1]`` (the levels over 255 the first time)."""
        if self.image is None:
            self.image = unit(self.levels)
        return self.image

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rgb, depth)``: ``(S, S, 3)`` uint8 (rounded once at the end) and ``(S, S)`` float32."""
        rgb = self.levels if self.image is None else to_uint8(self.image)
        return rgb, self.depth
