"""The build pipeline: recipe + Jacquard root -> one HDF5 file + manifest.

:func:`build` is the entry point (``jcl-gen build`` calls it). Stages:
:mod:`.inputs` (where the sources are, categories, candidates, selection),
:mod:`.worker` (decode one scene once, render every task, hash and compress)
and this module (the worker pool, the single writer, the manifest, atomic outputs).
"""

import contextlib
import json
import os
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

from .. import __version__
from . import croissant, manifest, scenario, store
from . import worker
from ..fileio import os_reason
from ..signals import Interrupted, StopSignals
from .outdir import OutputFolder
from .inputs import find_candidates, relative_name, resolve_sources, sample_scale, select_and_split
from ..errors import BuildError
from ..progress import echo, progress

#: scenes per pool task, and pool tasks in flight per worker: bounds peak memory
BATCH_SCENES, BATCHES_PER_WORKER = 2, 2
#: with one worker: scenes decoded ahead of the one being rendered, and scenes rendered ahead of
#: the one being written (both stages in one helper thread)
PREPARE_AHEAD, ENCODE_AHEAD = 2, 1
DEFAULT_OUT = Path("out")


@dataclass(frozen=True)
class BuildResult:
    """What :func:`build` wrote.

    Attributes
    ----------
    h5_path, manifest_path : Path
    n_scenes : int          scenes rendered (all splits)
    n_tasks : int
    seconds : float         wall time of the build
    bytes : int             size of the HDF5 file
    """

    h5_path: Path
    manifest_path: Path
    n_scenes: int
    n_tasks: int
    seconds: float
    bytes: int


def _root_attrs(recipe, classes, scenario=None) -> dict:
    extra = {} if scenario is None else {store.SCENARIO_ATTR: _scenario_json(scenario)}
    return extra | {
        "format": store.FORMAT,
        "format_version": store.FORMAT_VERSION,
        "name": recipe.name,
        "version": str(recipe.version),
        "tool_version": __version__,
        "recipe": recipe.text,
        "recipe_sha256": recipe.sha256,
        "image_size": int(recipe.image_size),
        "source_size": worker.SOURCE_SIZE,
        "width_scale": float(recipe.image_size) / 2.0,
        "classes": json.dumps(list(classes), allow_nan=False),
        "orders": json.dumps([list(order) for order in recipe.orders], allow_nan=False),
    }


def _scenario_json(scenario: dict) -> str:
    return json.dumps(scenario, sort_keys=True, allow_nan=False)


def _results_in_process(jobs, settings, hashes):
    """Rendered scenes in job order, from this process, each already added to ``hashes``.

    This thread resizes, renders and summarises each scene (:func:`~.worker.prepare_loaded`,
    :func:`~.worker.render_prepared`, :func:`~.worker.summarise`). One helper thread reads and
    decodes up to ``PREPARE_AHEAD`` scenes ahead (:func:`~.worker.read_job`), and compresses
    the rendered scenes and feeds the streaming array hashes (:func:`~.worker.encode_scene`) in
    the order they were handed to it, the order of the file.

    Decode, inflate, deflate and hashlib release the GIL for long stretches; the numpy steps of
    resize and render hold it between their loops, so they all run in this thread. One helper
    for both stages, not one each: each stage keeps a core busy, and three busy threads on two
    cores would take turns with this one, which the others wait for. The summaries are made
    here rather than in the helper because that keeps the two threads' work per scene about
    equal ("Build cost" in docs/benchmark.md has the measurements). At most
    ``PREPARE_AHEAD + ENCODE_AHEAD + 2`` scenes are in memory; the results, made by the same
    functions in the same order, are the same as :func:`~.worker.render_scene`'s.
    """
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="jcl-helper") as helper:
        ready, encoded = deque(), deque()
        try:
            for position, job in enumerate(jobs):
                while len(ready) <= PREPARE_AHEAD and position + len(ready) < len(jobs):
                    ready.append(
                        helper.submit(worker.read_job, jobs[position + len(ready)], settings)
                    )
                prepared = worker.prepare_loaded(job, ready.popleft().result(), settings)
                rendered = worker.render_prepared(job, prepared, settings)
                rendered.summaries = worker.summarise(rendered.arrays)
                encoded.append(helper.submit(_encode_and_hash, rendered, hashes))
                if len(encoded) > ENCODE_AHEAD:
                    yield encoded.popleft().result()
            while encoded:
                yield encoded.popleft().result()
        finally:  # an error or a stop: drop the scenes not started, wait only for the running one
            for future in list(ready) + list(encoded):
                future.cancel()


def _encode_and_hash(rendered, hashes):
    """:func:`~.worker.encode_scene`, then the scene's arrays into the streaming hashes."""
    result = worker.encode_scene(rendered)
    hashes.add(result)
    return result


def _results(jobs, settings, workers, hashes):
    """Rendered scenes in job order (rendered with ``settings``, a
    :class:`~.worker.RenderSettings`), each added to ``hashes`` (in that order); at most
    ``workers * BATCHES_PER_WORKER`` batches in flight."""
    if workers <= 1:
        yield from _results_in_process(jobs, settings, hashes)
        return
    from functools import partial

    from .pool import WorkerPool

    batches = [jobs[i : i + BATCH_SCENES] for i in range(0, len(jobs), BATCH_SCENES)]
    pool = WorkerPool(
        workers,
        partial(worker.render_batch, settings=settings),
        worker.start_worker_process,
        in_flight=BATCHES_PER_WORKER,
    )
    try:
        for done in pool.imap(batches):
            for result in done:
                hashes.add(result)
                yield result
        pool.close()
    finally:
        pool.kill()  # on an error or a signal: at once, never waiting for a worker


class _Hashes:
    """Streaming manifest records of the image arrays (rgb, depth, mask), fed in write order.

    Depth and mask are hashed per scene set (``sets[split][task_id]``: the set's name, None
    without a scenario, and its sample indices; see :class:`~.store.BuildWriter`): keys
    ``(split, name, set)``; rgb and a task's own depth ``(split, name, task_id)``.
    """

    def __init__(self, tasks, sets, size):
        self.hashers, self.sets = {}, sets
        for split, by_task in sets.items():
            for task in tasks:
                key, indices = by_task[task.id]
                n = len(indices)
                self.hashers[split, store.RGB, task.id] = manifest.ArrayHasher(
                    "u1", (n, size, size, 3)
                )
                if task.changes_depth:
                    self.hashers[split, store.DEPTH, task.id] = manifest.ArrayHasher(
                        "<f4", (n, size, size)
                    )
                elif (split, store.DEPTH, key) not in self.hashers:
                    self.hashers[split, store.DEPTH, key] = manifest.ArrayHasher(
                        "<f4", (n, size, size)
                    )
                if (split, store.MASK, key) not in self.hashers:
                    self.hashers[split, store.MASK, key] = manifest.ArrayHasher(
                        "u1", (n, size, size)
                    )
        self._holders = {}  # (split, index) -> the scene sets holding that sample
        for split, by_task in sets.items():
            for key, indices in by_task.values():
                for index in indices:
                    self._holders.setdefault((split, index), set()).add(key)

    def add(self, result):
        for name, owner in result.chunks:
            value, summary = result.arrays[name, owner], result.summaries[name, owner]
            if owner is not None:
                self.hashers[result.split, name, owner].add(value, summary)
                continue
            for key in sorted(self._holders[result.split, result.index], key=str):
                hasher = self.hashers.get((result.split, name, key))
                if hasher is not None:
                    hasher.add(value, summary)

    def set_of(self, split, task_id):
        """The scene set that holds ``task_id``'s depth and mask in ``split``."""
        return self.sets[split][task_id][0]


def _array_records(handle, hashes):
    """``{storage path: record with links}`` for every dataset of the finished file."""
    records = {}
    for storage, paths in store.array_links(handle).items():
        _, task_id, split, name = storage.split("/")
        if name == store.RGB:
            record = hashes.hashers[split, name, task_id].record()
        elif name == store.DEPTH:
            own = (split, name, task_id)
            shared = (split, name, hashes.set_of(split, task_id))
            record = hashes.hashers[own if own in hashes.hashers else shared].record()
        elif name == store.MASK:
            record = hashes.hashers[split, name, hashes.set_of(split, task_id)].record()
        else:
            offsets = handle[f"tasks/{task_id}/{split}/{store.GRASP_OFFSETS}"][()]
            record = manifest.hash_dataset(
                handle[storage],
                offsets if name == store.GRASPS else None,
                per_sample=name != store.GRASP_OFFSETS,
            )
        if len(paths) > 1:
            record["links"] = paths[1:]
        records[storage] = record
    records["classes"] = manifest.hash_dataset(
        handle["classes"], per_sample=False
    )  # /classes, label order
    return records


class BuildInterrupted(Interrupted):
    """A build stopped by SIGINT, SIGTERM or SIGHUP (after its cleanup); ``signum`` says which."""


def _StopSignals():
    """The build's :class:`~jacquard_cl_gen.signals.StopSignals`, raising :class:`BuildInterrupted`."""
    return StopSignals(BuildInterrupted)


@contextlib.contextmanager
def _writing(path):
    """Turn a failed write (full disk, quota, file size limit, I/O error) into one-line BuildError."""
    try:
        yield
    except OSError as exc:
        raise BuildError(
            f"{path}: cannot write ({os_reason(exc)}); the build stopped and removed "
            f"its partial files"
        ) from None


def _select(recipe, candidates, scale):
    """:func:`select_and_split`; where a synthetic sample is too small for the recipe, the one
    line says which sample would do."""
    try:
        return select_and_split(recipe, candidates)
    except BuildError as exc:
        if scale is None or "select.per_category asks for" not in str(exc):
            raise
        instead = (
            "--sample demo (the sample of recipe default), or the recipe tiny with this sample "
            "(`jcl-gen build tiny --sample tiny`)"
            if scale == "tiny"
            else "the Jacquard release (--jacquard-root), or a recipe with a smaller select.per_category"
        )
        raise BuildError(
            f"{exc}; the synthetic {scale} sample is too small for this recipe: use {instead}"
        ) from None


def build(
    recipe_path,
    out_dir=None,
    *,
    jacquard_root=None,
    metadata=None,
    workers=None,
    force=False,
    sample=False,
) -> BuildResult:
    """Build the benchmark described by a recipe.

    Parameters
    ----------
    recipe_path : path
        The recipe YAML (validated before anything is read).
    out_dir : path, optional
        Output folder (default ``./out``); receives ``<name>.h5`` and ``manifest.json``.
    jacquard_root, metadata : path, optional
        Jacquard root and category metadata; default the recipe's ``source.root`` /
        ``source.metadata``, then ``$JACQUARD_ROOT`` / ``$SHAPENET_METADATA``.
    workers : int, optional
        Processes decoding and rendering (default: CPU count); ``1`` renders in
        this process. The output does not depend on it.
    force : bool
        Replace existing outputs (only once the new ones are complete).
    sample : bool or {"demo", "tiny"}
        Build from a synthetic sample in the cache (generated when missing); True is "demo".

    Returns
    -------
    BuildResult

    Raises
    ------
    RecipeError, SourceError, BuildError
        One line naming the file, line or key; nothing is left at the output paths.
    """
    from ..recipe import load_recipe

    started = time.perf_counter()
    recipe = load_recipe(recipe_path)
    workers = max(1, int(workers) if workers else (os.cpu_count() or 1))
    out_dir = Path(out_dir) if out_dir is not None else DEFAULT_OUT
    h5_path, manifest_path = out_dir / f"{recipe.name}.h5", out_dir / manifest.MANIFEST_NAME
    # the paths the user typed are checked before the output folder ("already exists" must not hide a
    # wrong --jacquard-root); the synthetic sample is made only once the outputs are known to be free
    typed = not sample or jacquard_root is not None or metadata is not None
    sources = resolve_sources(recipe, jacquard_root, metadata, sample, workers) if typed else None
    # commit order: the manifest last, so that a manifest always describes files already in place
    folder = OutputFolder(
        out_dir,
        [h5_path.name, croissant.SELECTION_NAME, croissant.CROISSANT_NAME, manifest_path.name],
        force=force,
    )
    with _StopSignals() as stop, folder:
        for path in folder.removed_stale:
            echo(f"removed {path}: left by a build that was killed")
        sources = sources or resolve_sources(recipe, jacquard_root, metadata, sample, workers)
        plan = _plan(recipe, sources, sample)
        tmp_h5 = folder.temporary(h5_path.name)
        written = _write_h5(plan, tmp_h5, h5_path, workers, stop)
        data = _manifest(plan, written, tmp_h5, h5_path)
        _write_manifest_and_derived(folder, data, h5_path, manifest_path)
        stop.check()
        with stop.deferred(), _writing(out_dir):
            folder.commit()
    seconds = time.perf_counter() - started
    result = BuildResult(
        h5_path, manifest_path, len(plan.jobs), len(plan.tasks), seconds, h5_path.stat().st_size
    )
    echo(
        f"built {h5_path}: {result.n_scenes} scenes x {result.n_tasks} tasks, "
        f"{result.bytes / 2**20:.1f} MiB, {seconds:.1f} s"
    )
    return result


@dataclass(frozen=True)
class _Plan:
    """What a build renders and records, known before any scene is decoded.

    Attributes
    ----------
    recipe : Recipe
    sources : the resolved Jacquard root and metadata (:func:`~.inputs.resolve_sources`)
    candidates : Candidates      the scenes found, their files, grasp counts and classes
    splits : dict                ``{split: [(sample_id, label), ...]}`` of the whole selection
    members : dict or None       ``{task id: {split: [index, ...]}}`` of a scenario build
    record : dict or None        the scenario record (root attribute, manifest, croissant)
    jobs : list of SceneJob      the scenes to render, in file order
    """

    recipe: object
    sources: object
    candidates: object
    splits: dict
    members: object
    record: object
    jobs: list

    @property
    def tasks(self) -> list:
        return list(self.recipe.tasks)

    @property
    def size(self) -> int:
        """``image_size``: pixels of every stored image's side."""
        return int(self.recipe.image_size)


def _plan(recipe, sources, sample) -> _Plan:
    """Candidates, selection and splits, the scenario's task members and the jobs to render: a
    scenario build renders each scene only for the tasks that hold it, and skips a scene no
    task holds."""
    candidates = find_candidates(recipe, sources)
    splits = _select(recipe, candidates, sample_scale(sample))
    members = scenario.task_members(recipe, candidates, splits)
    record = (
        None if members is None else scenario.scenario_record(recipe, candidates, splits, members)
    )
    holding = _holders(members)
    jobs = [
        worker.SceneJob(
            split, i, sample_id, candidates.scenes[sample_id], str(sources.root), holders
        )
        for split in store.SPLITS
        for i, (sample_id, _) in enumerate(splits[split])
        for holders in [None if members is None else holding.get((split, i), ())]
        if holders is None or holders
    ]
    return _Plan(recipe, sources, candidates, splits, members, record, jobs)


@dataclass(frozen=True)
class _Written:
    """What writing the HDF5 file gave the manifest: array and object records, source files."""

    arrays: dict
    objects: dict
    files: dict


def _write_h5(plan, tmp_h5, h5_path, workers, stop) -> _Written:
    """Render every job and write the HDF5 file at ``tmp_h5`` (errors name ``h5_path``); an
    error or a stop aborts the writer, which removes what it wrote."""
    writer = None
    try:
        with _writing(h5_path):
            writer = _open_writer(plan, tmp_h5)
        hashes, files = (
            _Hashes(plan.tasks, writer.scene_sets, plan.size),
            dict(plan.candidates.files),
        )
        settings = worker.RenderSettings(tuple(plan.tasks), plan.recipe.source.depth, plan.size)
        results = _results(plan.jobs, settings, min(workers, max(1, len(plan.jobs))), hashes)
        try:
            for result in progress(results, desc="build", total=len(plan.jobs), unit="scene"):
                with _writing(h5_path):
                    writer.write_sample(
                        result.split, result.index, result.chunks, result.arrays[store.GRASPS, None]
                    )
                files.update(result.files)
                stop.check()
        finally:
            results.close()  # stops the worker pool now, not at garbage collection
        with _writing(h5_path):
            writer.finish()
            import h5py

            with h5py.File(tmp_h5, "r") as handle:
                return _Written(
                    _array_records(handle, hashes), manifest.object_records(handle), files
                )
    except BaseException:
        if writer is not None:
            writer.abort()
        raise


def _open_writer(plan, tmp_h5) -> store.BuildWriter:
    """The HDF5 writer with the root attributes, the task list and every split's index arrays."""
    candidates = plan.candidates
    return store.BuildWriter(
        tmp_h5,
        attrs=_root_attrs(plan.recipe, candidates.class_names, plan.record),
        classes=candidates.class_names,
        tasks=[
            (
                t.id,
                t.description,
                json.dumps(t.ops(), sort_keys=True, allow_nan=False),
                t.changes_depth,
            )
            for t in plan.tasks
        ],
        splits={
            split: (
                [r[0] for r in rows],
                [r[1] for r in rows],
                [candidates.grasp_counts[r[0]] for r in rows],
            )
            for split, rows in plan.splits.items()
        },
        image_size=plan.size,
        members=plan.members,
    )


def _manifest(plan, written, tmp_h5, h5_path) -> dict:
    """The manifest of the written file (``tmp_h5``, recorded under ``h5_path``'s name)."""
    recipe, candidates, sources = plan.recipe, plan.candidates, plan.sources
    return manifest.make_manifest(
        recipe=recipe,
        build_info=_build_info(recipe, candidates, plan.splits, plan.tasks, plan.record),
        sources={
            "depth": recipe.source.depth,
            "files": dict(sorted(written.files.items())),
            "metadata": {}
            if sources.metadata is None
            else {
                relative_name(sources.metadata, sources.root): manifest.file_record(
                    sources.metadata
                )
            },
        },
        selection=[
            {
                "sample_id": sid,
                "label": label,
                "class": candidates.class_names[label],
                "split": split,
            }
            for split in store.SPLITS
            for sid, label in plan.splits[split]
        ],
        excluded=candidates.excluded,
        arrays=written.arrays,
        outputs={h5_path.name: manifest.file_record(tmp_h5)},
        objects=written.objects,
    )


def _write_manifest_and_derived(folder, data, h5_path, manifest_path) -> None:
    """selection.csv and croissant.json (made from the manifest dict, recorded in its outputs),
    then the manifest, all as temporaries of ``folder``."""
    for name, content in croissant.add_derived(data, h5_path.name).items():
        with _writing(folder.final(name)):
            folder.write_bytes(name, content)
    with _writing(folder.final(manifest_path.name)):
        folder.write_bytes(manifest_path.name, manifest.dumps(data).encode("utf-8"))


def _holders(members) -> dict:
    """``{(split, index): (task id, ...)}``: the tasks that hold each scene of a scenario
    build, in recipe order (empty without a scenario: every task holds every scene)."""
    holding = {}
    for task_id, by_split in (members or {}).items():
        for split, indices in by_split.items():
            for index in indices:
                holding[split, index] = holding.get((split, index), ()) + (task_id,)
    return holding


def _build_info(recipe, candidates, plan, tasks, scenario_record=None) -> dict:
    extra = {} if scenario_record is None else {"scenario": scenario_record}
    return extra | {
        "image_size": int(recipe.image_size),
        "source_size": worker.SOURCE_SIZE,
        "classes": candidates.class_names,
        "orders": [list(o) for o in recipe.orders],
        "tasks": [
            {
                "id": t.id,
                "description": t.description,
                "ops": t.ops(),
                "changes_depth": bool(t.changes_depth),
            }
            for t in tasks
        ],
        "candidates": len(candidates.rows),
        "n_scenes": sum(len(v) for v in plan.values()),
        "splits": {split: len(plan[split]) for split in store.SPLITS},
    }
