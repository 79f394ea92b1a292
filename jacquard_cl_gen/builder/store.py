"""The writer of a build file (its layout and readers: :mod:`jacquard_cl_gen.buildfile`).

See ``docs/benchmark.md`` and the output contract. ``/tasks/<task_id>/<split>/``
holds the arrays of :data:`~jacquard_cl_gen.buildfile.ARRAYS`; arrays that do not
change between tasks are stored once and hard-linked into every task group. The
names written come from :mod:`jacquard_cl_gen.buildfile`, which every reader uses.
"""

import json
from pathlib import Path

import h5py
import numpy as np

from ..buildfile import (  # noqa: F401  (re-exported: store.FORMAT, store.read_strings, ...)
    ARRAYS,
    CLASSES,
    DEPTH,
    DESCRIPTION_ATTR,
    FORMAT,
    FORMAT_VERSION,
    GRASP_OFFSETS,
    GRASPS,
    LABEL,
    MASK,
    OPS_ATTR,
    RGB,
    ROOT_ATTRS,
    SAMPLE_ID,
    SCENARIO_ATTR,
    SPLITS,
    TASK_IDS_ATTR,
    TASKS,
    read_strings,
    split_group,
    task_group,
)
from ..errors import BuildError


# ---------------------------------------------------------------------------
# Storage choices. Every per-sample array is chunked one sample per chunk so a
# reader decompresses exactly what it asks for. Byte-identical output needs a
# fixed creation order (see ``BuildWriter``) and no timestamps.

#: datasets that are the same in every task and therefore stored once and
#: hard-linked: the first task that uses them owns the storage.
SHARED_ARRAYS = (DEPTH, MASK, LABEL, SAMPLE_ID, GRASPS, GRASP_OFFSETS)
#: rows per chunk of the ``(M, 5)`` grasp table (M is not a multiple of samples).
GRASP_CHUNK_ROWS = 4096
#: filters per dataset name; measured in ``benchmarks/build.py`` (see docs/benchmark.md).
FILTERS = {
    RGB: {"compression": "gzip", "compression_opts": 1, "shuffle": False},
    DEPTH: {"compression": "gzip", "compression_opts": 1, "shuffle": True},
    MASK: {"compression": "gzip", "compression_opts": 4, "shuffle": False},
    GRASPS: {"compression": "gzip", "compression_opts": 4, "shuffle": True},
}


def encode_strings(strings) -> np.ndarray:
    """Strings as a fixed-length, NUL-padded UTF-8 array (``|S<L>``, L = longest, at least 1).

    Fixed-length strings need no global heap, so ``h5dump``, MATLAB ``h5read`` and
    C readers see plain character arrays; h5py users call ``.asstr()`` or
    :func:`read_strings`.
    """
    encoded = [str(s).encode("utf-8") for s in strings]
    length = max([1] + [len(e) for e in encoded])
    return np.array(encoded, dtype=f"S{length}")


def write_strings(group, name, strings):
    """Create dataset ``name``: :func:`encode_strings` stored with the UTF-8 character set.

    Written with the file type as memory type: HDF5 converts no ASCII -> UTF-8 strings.
    """
    data = encode_strings(strings)
    dataset = group.create_dataset(
        name,
        shape=data.shape,
        track_times=False,
        dtype=h5py.string_dtype("utf-8", length=data.dtype.itemsize),
    )
    if data.size:
        dataset.id.write(h5py.h5s.ALL, h5py.h5s.ALL, data, mtype=dataset.id.get_type())
    return dataset


def array_links(handle) -> dict:
    """Every per-split array, grouped by the HDF5 object that stores it.

    Returns
    -------
    dict
        ``{storage_path: [path, ...]}`` where paths are ``tasks/<id>/<split>/<name>``
        without the leading slash, the first path of each list is the storage
        path (first in recipe/split/array order) and the others are hard links
        to the same object.
    """
    groups = {}
    for task_id in json.loads(handle[TASKS].attrs[TASK_IDS_ATTR]):
        for split in SPLITS:
            group = handle.get(split_group(task_id, split))
            if group is None:
                continue
            for name in ARRAYS:
                if name in group:
                    path = f"tasks/{task_id}/{split}/{name}"
                    groups.setdefault(group[name].id, []).append(path)
    return {paths[0]: paths for paths in groups.values()}


def encode_chunk(name: str, sample: np.ndarray) -> bytes:
    """One sample of dataset ``name`` as the bytes HDF5 stores for its chunk.

    Applies the filters of :data:`FILTERS` (byte shuffle, then deflate at its level) as the
    HDF5 filter pipeline would, so that workers can compress in parallel and the single
    writer stores chunks with ``write_direct_chunk``. The zlib-format deflate stream comes from
    libdeflate (the ``deflate`` package), which any zlib inflates, as HDF5's filter does: its
    output is a function of the input, the level and the libdeflate version only (one
    compressor per call, no state kept between calls). On the demo build it is 1.8x faster
    than zlib at level 1 and 4 % smaller. ISA-L, used before zlib, gave two different streams
    for the same 4 MB depth chunk in 2 of 6 builds with ``--workers 2`` (issue 9); libdeflate
    and zlib gave 6 of 6 identical files.
    """
    import deflate

    data = np.ascontiguousarray(sample)
    options = FILTERS.get(name)
    if options is None:
        return data.tobytes()
    raw = data.view(np.uint8).reshape(-1, data.dtype.itemsize)
    raw = np.ascontiguousarray(raw.T) if options["shuffle"] and data.dtype.itemsize > 1 else raw
    return deflate.zlib_compress(raw, options["compression_opts"])


class BuildWriter:
    """The one writer of a build file; datasets are created up front, samples streamed in.

    Parameters
    ----------
    path : Path
        File to create (the caller renames it into place).
    attrs : dict
        Root attributes, written in :data:`ROOT_ATTRS` order.
    classes : list of str
        Class names in label order.
    tasks : list of (task_id, description, ops_json, changes_depth)
        In recipe order.
    splits : dict
        ``{split: (sample_ids, labels, grasp_counts)}``, samples in sample-id order.
    image_size : int
        Output side S in pixels.

    Notes
    -----
    Shared arrays are owned by the first task (depth by the first task that does
    not change it) and hard-linked into the others; tasks whose operations
    change depth get their own depth dataset. Everything is created in a fixed
    order (tasks in recipe order, splits in :data:`SPLITS` order, arrays in
    :data:`ARRAYS` order) and no dataset records times, so equal inputs give
    equal bytes.
    """

    def __init__(self, path, *, attrs, classes, tasks, splits, image_size, members=None):
        self.path = Path(path)
        self.size = int(image_size)
        self.tasks = [(t[0], bool(t[3])) for t in tasks]
        self._file = h5py.File(self.path, "w")
        self._rgb, self._depth, self._mask, self._grasps = {}, {}, {}, {}
        self._grasp_buffer, self._written, self._grasp_rows, self._offsets = {}, {}, {}, {}
        self._local, self._sets = {}, {}
        f = self._file
        for key in ROOT_ATTRS:
            f.attrs[key] = attrs[key]
        if SCENARIO_ATTR in attrs:
            f.attrs[SCENARIO_ATTR] = attrs[SCENARIO_ATTR]
        write_strings(f, CLASSES, classes)
        root = f.create_group(TASKS)
        root.attrs[TASK_IDS_ATTR] = json.dumps([t[0] for t in tasks], allow_nan=False)
        groups = {}
        for task_id, description, ops_json, _ in tasks:
            group = root.create_group(task_id)
            group.attrs[DESCRIPTION_ATTR] = description
            group.attrs[OPS_ATTR] = ops_json
            groups[task_id] = group
        for split in SPLITS:
            self._create_split(groups, split, *splits[split], members)

    @property
    def scene_sets(self) -> dict:
        """``{split: {task_id: (scene set, sample indices)}}`` (see :meth:`_scene_sets`)."""
        return self._sets

    def _dataset(self, group, name, shape, dtype, chunks=None, data=None):
        if chunks and shape[0] == 0:
            chunks = (
                None  # an empty split (e.g. ``val: 0``): HDF5 rejects chunks larger than the data
            )
        options = dict(FILTERS.get(name, {})) if chunks else {}
        return group.create_dataset(
            name, shape=shape, dtype=dtype, data=data, chunks=chunks, track_times=False, **options
        )

    def _scene_sets(self, split, n, members) -> dict:
        """``{task_id: scene set}``: tasks holding the same scenes share a set (named by its
        first task; ``None`` when every task holds the whole split), whose arrays other than
        ``rgb`` are stored once. Also fills ``self._local``: per task, the global index of a
        split's sample to its index in the task (absent: the task does not hold it)."""
        sets, first = {}, {}
        for task_id, _ in self.tasks:
            indices = tuple(range(n)) if members is None else tuple(members[task_id][split])
            key = None if members is None else first.setdefault(indices, task_id)
            sets[task_id] = (key, indices)
            self._local[task_id, split] = {g: i for i, g in enumerate(indices)}
        return sets

    def _create_split(self, groups, split, sample_ids, labels, grasp_counts, members=None):
        n, s = len(sample_ids), self.size
        counts = np.asarray(grasp_counts, dtype=np.int64)
        sets = self._scene_sets(split, n, members)
        self._sets[split] = sets
        shared = {}
        self._written[split] = np.zeros(n, dtype=bool)
        for task_id, changes_depth in self.tasks:
            key, indices = sets[task_id]
            depth_owner = next(
                (t for t, changes in self.tasks if not changes and sets[t][0] == key), None
            )
            k = len(indices)
            offsets = np.concatenate([[0], np.cumsum(counts[list(indices)])]).astype(np.int64)
            m = int(offsets[-1])
            self._grasp_buffer.setdefault((split, key), [])
            self._offsets[split, key] = offsets
            group = groups[task_id].create_group(split)
            for name in ARRAYS:
                if (key, name) in shared and not (name == DEPTH and changes_depth):
                    group[name] = shared[key, name]
                    continue
                if name == RGB:
                    self._rgb[task_id, split] = self._dataset(
                        group, RGB, (k, s, s, 3), np.uint8, (1, s, s, 3)
                    )
                    continue
                if name == DEPTH:
                    ds = self._dataset(group, DEPTH, (k, s, s), np.float32, (1, s, s))
                    self._depth[task_id, split] = ds
                elif name == MASK:
                    ds = self._mask[split, key] = self._dataset(
                        group, MASK, (k, s, s), np.uint8, (1, s, s)
                    )
                elif name == LABEL:
                    chosen = np.asarray(labels, dtype=np.int64)[list(indices)] if k else []
                    ds = self._dataset(
                        group, LABEL, None, None, data=np.asarray(chosen, dtype=np.int64)
                    )
                elif name == SAMPLE_ID:
                    ds = write_strings(group, SAMPLE_ID, [sample_ids[i] for i in indices])
                elif name == GRASPS:
                    rows = min(m, GRASP_CHUNK_ROWS)
                    ds = self._grasps[split, key] = self._dataset(
                        group, GRASPS, (m, 5), np.float32, (rows, 5)
                    )
                else:
                    ds = self._dataset(group, GRASP_OFFSETS, None, None, data=offsets)
                if name != DEPTH or task_id == depth_owner:
                    shared[key, name] = ds

    def write_sample(self, split, index, chunks, grasps):
        """Store sample ``index`` of ``split`` (its index in the whole split) in every task
        that holds it.

        Parameters
        ----------
        chunks : dict
            ``{(RGB, task_id): bytes, (DEPTH, task_id): bytes, (DEPTH, None): bytes,
            (MASK, None): bytes}`` from :func:`encode_chunk`; ``(RGB, task_id)`` for the tasks
            that hold the sample, ``(DEPTH, task_id)`` only for those that change depth.
        grasps : ndarray, (k, 5) float32
            This sample's grasp rows at the output size.
        """
        grasps = np.asarray(grasps, dtype=np.float32)
        holding = []  # chunks in the order of the file without a scenario: rgb first
        for task_id, changes_depth in self.tasks:
            local = self._local[task_id, split].get(index)
            if local is None:
                continue
            at = (local, 0, 0, 0)
            self._rgb[task_id, split].id.write_direct_chunk(at, chunks[RGB, task_id])
            if changes_depth:
                self._depth[task_id, split].id.write_direct_chunk(at[:3], chunks[DEPTH, task_id])
            key = self._sets[split][task_id][0]
            if key not in (k for k, _ in holding):
                holding.append((key, local))
        for key, local in holding:
            offsets = self._offsets[split, key]
            if len(grasps) != offsets[local + 1] - offsets[local]:
                raise BuildError(
                    f"sample {index} of {split}: {len(grasps)} grasps, expected "
                    f"{offsets[local + 1] - offsets[local]} (source changed during the build?)"
                )
            at = (local, 0, 0)
            owner = next(
                (t for t, c in self.tasks if not c and self._sets[split][t][0] == key), None
            )
            if owner is not None and (DEPTH, None) in chunks:
                self._depth[owner, split].id.write_direct_chunk(at, chunks[DEPTH, None])
            self._mask[split, key].id.write_direct_chunk(at, chunks[MASK, None])
            self._push_grasps((split, key), grasps)
        self._written[split][index] = True

    def _push_grasps(self, split, rows, final=False):
        # Whole chunks only, so each grasp chunk is compressed exactly once. ``split``: the
        # (split, scene set) whose grasp table the rows go to.
        buffer = self._grasp_buffer[split]
        buffer.append(rows)
        pending = sum(len(b) for b in buffer)
        dataset = self._grasps[split]
        if pending < GRASP_CHUNK_ROWS and not final:
            return
        block = np.concatenate(buffer) if buffer else np.zeros((0, 5), np.float32)
        start = self._grasp_rows.get(split, 0)
        whole = len(block) if final else (len(block) // GRASP_CHUNK_ROWS) * GRASP_CHUNK_ROWS
        if whole:
            dataset[start : start + whole] = block[:whole]
        self._grasp_rows[split] = start + whole
        self._grasp_buffer[split] = [block[whole:]]

    def finish(self):
        """Flush the grasp tables, check every sample arrived, close the file."""
        for key in self._grasps:
            self._push_grasps(key, np.zeros((0, 5), np.float32), final=True)
        for split in SPLITS:
            missing = np.flatnonzero(~self._written[split])
            if missing.size:
                raise BuildError(
                    f"{self.path}: {missing.size} samples of {split} were never written"
                )
        self._file.close()

    def abort(self):
        """Close the file without checks (the caller deletes it)."""
        try:
            self._file.close()
        except Exception:  # closing a half-written file must not hide the original error
            pass
