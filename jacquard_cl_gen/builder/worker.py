"""Work on one scene, run in the worker processes (or in-process with ``workers=1``).

A scene is read and decoded (:func:`read_job`), resized once (:func:`prepare_loaded`, with
:func:`~jacquard_cl_gen.render.prepare_scene`) and rendered for every task
(:func:`render_prepared`); then each array is hashed and compressed, and the source files'
bytes hashed (:func:`encode_scene`), so that the single writer only copies bytes.
The stages are separate so that a one-process build can run the decode and the compression,
which spend their time in PNG decode, inflate, deflate and hashlib (C code that releases the
GIL for long stretches), in a helper thread while the main thread resizes and renders.
Every stage takes what it renders with as an argument (:class:`RenderSettings`, the recipe's
tasks, depth kind and output size); the module keeps no state, so it works the same in-process
and under the ``spawn`` start method (a pool's function is :func:`render_batch` with the
settings bound, pickled once per worker).
"""

from __future__ import annotations

import signal
from dataclasses import dataclass

import numpy as np

from . import store
from .manifest import bytes_record, sample_summary

SOURCE_SIZE = 1024


@dataclass(frozen=True)
class RenderSettings:
    """What every scene of a build is rendered with (the recipe's), given to each stage.

    Attributes
    ----------
    tasks : tuple of jacquard_cl_gen.recipe.TaskSpec
        The tasks, in recipe order.
    depth : str
        The depth kind read from the release (``"perfect"`` or ``"stereo"``).
    size : int
        Output size in pixels (square).
    """

    tasks: tuple
    depth: str
    size: int


@dataclass
class SceneJob:
    """One scene to render: where it goes in the file."""

    split: str
    index: int
    sample_id: str
    scene: object  # jacquard_cl_gen.source.Scene
    root: str  # Jacquard root, for relative source paths
    tasks: tuple | None = None  # ids of the tasks that hold the scene (None: every task)


@dataclass
class RenderedScene:
    """A scene rendered but not yet encoded (:func:`render_arrays`).

    Attributes
    ----------
    job : SceneJob
    arrays : dict
        As :attr:`SceneResult.arrays`.
    raw_files : dict
        ``{path relative to the root: bytes}`` of the source files read.
    summaries : dict or None
        As :attr:`SceneResult.summaries` when already made (:func:`summarise`), else None.
    """

    job: SceneJob
    arrays: dict
    raw_files: dict
    summaries: dict | None = None


@dataclass
class SceneResult:
    """A rendered scene.

    Attributes
    ----------
    arrays : dict
        ``{(name, task_id or None): ndarray}``: ``(RGB, task)`` ``(S,S,3) uint8`` per task,
        ``(DEPTH, None)`` / ``(DEPTH, task)`` ``(S,S) float32`` metres, ``(MASK, None)``
        ``(S,S) uint8``, ``(GRASPS, None)`` ``(k,5) float32`` pixels at size S.
    chunks : dict
        Same keys (grasps excepted): the stored chunk bytes (:func:`store.encode_chunk`).
    summaries : dict
        Same keys: :func:`~jacquard_cl_gen.builder.manifest.sample_summary` of each array.
    files : dict
        ``{path relative to the root: {"bytes", "sha256"}}`` of the source files read.
    """

    split: str
    index: int
    sample_id: str
    arrays: dict
    chunks: dict
    summaries: dict
    files: dict


def start_worker_process():
    """Set up a worker process of the pool (its initializer): Ctrl-C ignored, OpenCV on one
    thread (the pool already runs one process per core)."""
    # Ctrl-C goes to the whole process group; only the main process handles it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import cv2

    cv2.setNumThreads(1)


def _relative(path, root):
    from .inputs import relative_name

    return relative_name(path, root)


@dataclass
class PreparedJob:
    """A scene decoded and resized, not yet rendered (:func:`prepare_job`).

    Attributes
    ----------
    prepared : jacquard_cl_gen.render.PreparedScene
    grasps : (k, 5) float32 — the source rectangles in pixels at the output size.
    raw_files : dict — ``{path relative to the root: bytes}`` of the source files read.
    """

    prepared: object
    grasps: np.ndarray
    raw_files: dict


def read_job(job: SceneJob, settings: RenderSettings):
    """Read and decode one scene's files (the first stage): ``(SceneData, {path: bytes})``.

    Almost all of it is file reads, PNG/TIFF decode and inflate, which release the GIL: a
    one-process build runs it in a helper thread, ahead of the scene being rendered.
    """
    from ..source import load_scene_with_bytes

    return load_scene_with_bytes(job.scene, depth=settings.depth)


def prepare_loaded(job: SceneJob, loaded, settings: RenderSettings) -> PreparedJob:
    """Resize a decoded scene once to the output size (the start of the second stage).

    Many numpy steps that hold the GIL between them: a one-process build runs it in the
    thread that renders, so that the decoding thread hardly ever waits for the GIL.
    """
    from ..grasp.rectangles import scale
    from ..render import prepare_scene

    data, raw = loaded
    size = settings.size
    prepared = prepare_scene(data.rgb, data.depth, data.mask, size)
    grasps = scale(data.grasps, size / SOURCE_SIZE).astype(np.float32)
    return PreparedJob(
        prepared, grasps, {_relative(path, job.root): content for path, content in raw.items()}
    )


def prepare_job(job: SceneJob, settings: RenderSettings) -> PreparedJob:
    """:func:`read_job`, then :func:`prepare_loaded`."""
    return prepare_loaded(job, read_job(job, settings), settings)


def render_prepared(job: SceneJob, ready: PreparedJob, settings: RenderSettings) -> RenderedScene:
    """Render every task of a prepared scene that holds it (the second stage)."""
    from ..render import render_task

    prepared = ready.prepared
    arrays = {(store.DEPTH, None): prepared.depth, (store.MASK, None): prepared.mask}
    for task in settings.tasks:
        if job.tasks is not None and task.id not in job.tasks:
            continue
        rgb, depth = render_task(task, prepared, job.sample_id)
        arrays[store.RGB, task.id] = rgb
        if task.changes_depth:
            arrays[store.DEPTH, task.id] = depth
    if all(task.changes_depth for task in settings.tasks):
        del arrays[store.DEPTH, None]
    arrays[store.GRASPS, None] = ready.grasps
    return RenderedScene(job, arrays, ready.raw_files)


def render_arrays(job: SceneJob, settings: RenderSettings) -> RenderedScene:
    """Decode, resize and render one scene (the first two stages of :func:`render_scene`)."""
    return render_prepared(job, prepare_job(job, settings), settings)


def encode_scene(rendered: RenderedScene) -> SceneResult:
    """Compress and summarise every array (unless already summarised), hash the source bytes
    (the last stage of :func:`render_scene`).

    Pure CPU work on its argument, mostly in deflate and hashlib: safe to run in another thread.
    """
    arrays = rendered.arrays
    chunks = {
        key: store.encode_chunk(key[0], value)
        for key, value in arrays.items()
        if key[0] != store.GRASPS
    }
    summaries = rendered.summaries if rendered.summaries is not None else summarise(arrays)
    files = {name: bytes_record(content) for name, content in rendered.raw_files.items()}
    job = rendered.job
    return SceneResult(job.split, job.index, job.sample_id, arrays, chunks, summaries, files)


def summarise(arrays: dict) -> dict:
    """:func:`~jacquard_cl_gen.builder.manifest.sample_summary` of every array of a scene: its
    per-sample digest and statistics for the manifest."""
    return {key: sample_summary(value) for key, value in arrays.items()}


def render_scene(job: SceneJob, settings: RenderSettings) -> SceneResult:
    """Decode, render, hash and compress one scene (see :class:`SceneResult`)."""
    return encode_scene(render_arrays(job, settings))


def render_batch(jobs, settings: RenderSettings):
    """:func:`render_scene` over a list of jobs (one pool task, to amortise the IPC)."""
    return [render_scene(job, settings) for job in jobs]
