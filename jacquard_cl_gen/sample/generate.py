"""Writing a whole synthetic release: temp folder, process pool, rename, summary.

The release is written into ``.<name>.tmp-<pid>-<random>`` beside the target (a new folder, marked
as the generator's with a ``.jcl-sample`` file) and renamed at the end. ``--force`` replaces only a
folder holding that mark: a user's own release that looks the same is refused.
SIGINT, SIGTERM and SIGHUP unwind the same way (:class:`~jacquard_cl_gen.signals.StopSignals`):
the pool's workers ignore them (the parent stops them: pending scenes cancelled, running ones
finished, every worker joined), and the temporary folder is removed. A temporary left by a
run that was killed (``kill -9``) is removed by the next run into the same folder once its
process no longer exists.
"""

import multiprocessing
import os
import re
import secrets
import shutil
import stat
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from ..errors import BuildError
from ..fileio import file_kind, pid_alive
from ..progress import echo, progress
from ..signals import StopSignals, ignore_in_worker, starting_workers
from . import catalog, metadata, scene


@dataclass(frozen=True)
class SampleSummary:
    """What :func:`write_sample` wrote.

    Attributes
    ----------
    path : Path
        The release folder.
    objects, scenes, grasps : int
        Objects (image folders), scenes and grasp lines in total.
    per_category : dict
        ``category key -> (scenes, grasp lines)``.
    bytes : int
        Size of all files on disk.
    seconds : float
        Wall-clock time of the generation.
    """

    path: Path
    objects: int
    scenes: int
    grasps: int
    per_category: dict
    bytes: int
    seconds: float

    def line(self) -> str:
        """One-line human summary."""
        return (
            f"wrote {self.scenes} scenes of {self.objects} objects, {self.grasps} grasp lines, "
            f"{self.bytes / 1e6:.1f} MB in {self.seconds:.1f} s to {self.path}"
        )


def _init_worker():
    ignore_in_worker()  # a group signal is for the parent, which stops the pool
    import cv2

    cv2.setNumThreads(1)  # one process per core already


def _write_one(spec, root):
    return spec.index, scene.write_object(spec, Path(root))


def _tree_bytes(root: Path) -> int:
    return sum(f.stat().st_size for f in root.rglob("*") if f.is_file())


def _check_target(out: Path, force: bool):
    """Refuse a target that is not a folder (a link is refused too: the rename would replace the
    link, not what it points to), and with ``force`` a folder that is not a release we wrote."""
    try:
        mode = os.lstat(out).st_mode
    except FileNotFoundError:
        return
    except OSError as exc:
        raise BuildError(
            f"{out}: cannot use it as the sample folder ({exc.strerror or exc})"
        ) from None
    if not stat.S_ISDIR(mode):
        raise BuildError(
            f"{out}: is {file_kind(mode)}, not a folder; the sample is written only into "
            f"a new or empty folder, or over an earlier sample with --force"
        )
    entries = list(out.iterdir())
    if entries and not force:
        raise BuildError(f"{out}: folder exists and is not empty (use --force to replace it)")
    if entries and not _is_sample(out):
        raise BuildError(
            f"{out}: folder is not a sample written by jcl-gen sample (no {MARKER} mark, or "
            f"files other than metadata.csv and Jacquard_Dataset_<n> folders); --force only "
            f"replaces an earlier sample"
        )


_PART = re.compile(r"^Jacquard_Dataset_[0-9]+$")
#: The generator's mark in every release it writes: ``--force`` and the cleanup of temporaries
#: remove only folders holding it, never a release of the user's that looks the same.
MARKER = ".jcl-sample"
MARK_TEXT = "written by jcl-gen sample; jcl-gen sample --force replaces this folder\n"


def _mark(folder: Path) -> None:
    """Write the generator's mark into a folder it has just created."""
    fd = os.open(folder / MARKER, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o644)
    with os.fdopen(fd, "w", encoding="utf-8") as handle:
        handle.write(MARK_TEXT)


def _is_sample(folder: Path) -> bool:
    """Whether ``folder`` (not a link) is a release we wrote: our mark, ``metadata.csv`` and
    ``Jacquard_Dataset_<n>`` folders, nothing else."""
    try:
        if not stat.S_ISDIR(os.lstat(folder).st_mode):
            return False
        mark = os.lstat(folder / MARKER)
        entries = list(os.scandir(folder))
    except OSError:
        return False
    if not stat.S_ISREG(mark.st_mode) or mark.st_size != len(MARK_TEXT):
        return False
    return all(
        e.name in (MARKER, "metadata.csv")
        or (_PART.match(e.name) and e.is_dir(follow_symlinks=False))
        for e in entries
    )


def _holds_mark(folder: Path) -> bool:
    """Whether ``folder`` holds the generator's mark (a regular file, not a link)."""
    try:
        return stat.S_ISREG(os.lstat(folder / MARKER).st_mode)
    except OSError:
        return False


_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.(?:tmp|old)-(?P<pid>[0-9]+)(?:-[0-9a-f]+)?$")


def _remove_stale(out: Path) -> list:
    """Remove ``.<name>.tmp-<pid>`` / ``.<name>.old-<pid>`` folders beside ``out`` left by runs
    that were killed (their process no longer exists); only folders holding our mark."""
    removed = []
    for entry in sorted(out.parent.iterdir()):
        found = _TEMPORARY.match(entry.name)
        if not found or found.group("name") != out.name:
            continue
        pid = int(found.group("pid"))
        if pid == os.getpid() or pid_alive(pid) or entry.is_symlink() or not entry.is_dir():
            continue
        if not _holds_mark(entry):  # not a temporary of ours (a folder a user named so): stays
            continue
        shutil.rmtree(entry, ignore_errors=True)
        removed.append(entry)
    return removed


def _new_name(out: Path, kind: str) -> Path:
    """``.<name>.<kind>-<pid>-<random>`` beside ``out``: a name nobody could plant anything at."""
    return out.parent / f".{out.name}.{kind}-{os.getpid()}-{secrets.token_hex(6)}"


def _new_folder(out: Path) -> Path:
    """Create the sample's temporary folder beside ``out`` (``mkdir`` is exclusive: nothing at
    the name is followed or removed), marked as ours."""
    for _ in range(8):
        temp = _new_name(out, "tmp")
        try:
            temp.mkdir()
        except FileExistsError:
            continue
        except OSError as exc:
            raise BuildError(
                f"{temp}: cannot create the sample's temporary folder ({exc.strerror or exc})"
            ) from None
        try:
            _mark(temp)
        except BaseException:
            shutil.rmtree(temp, ignore_errors=True)
            raise
        return temp
    raise BuildError(f"{out}: cannot create a temporary folder beside it (every name taken)")


def write_sample(
    out_dir,
    scale: str = "tiny",
    seed: int = 0,
    workers=None,
    *,
    force: bool = False,
    objects_per_category=None,
) -> SampleSummary:
    """Write a synthetic release in the exact Jacquard layout, plus ``metadata.csv``.

    Parameters
    ----------
    out_dir : str or Path
        The release folder to create. Written to a temporary sibling folder
        and renamed at the end, so it is never left half written.
    scale : {"tiny", "demo"}
        ``tiny``: 2 objects per benchmark category, 1 per distractor category;
        ``demo``: 32 and 8. Five scenes per object.
    seed : int
        Same seed, same bytes, whatever ``workers``.
    workers : int, optional
        Processes; default the CPU count. 1 runs in this process.
    force : bool
        Replace an existing non-empty ``out_dir``.
    objects_per_category : int, optional
        Override of the benchmark categories' object count (for tests).

    Returns
    -------
    SampleSummary

    Raises
    ------
    BuildError
        ``out_dir`` exists and is not empty (without ``force``), or is a file.
    """
    if scale not in catalog.SCALES:
        raise BuildError(f"sample scale {scale!r}: expected one of {', '.join(catalog.SCALES)}")
    started = time.perf_counter()
    out = Path(out_dir)
    _check_target(out, force)
    out.parent.mkdir(parents=True, exist_ok=True)
    objects = catalog.plan_objects(scale, int(seed), objects_per_category)
    for path in _remove_stale(out):
        echo(f"removed {path}: left by a sample run that was killed")
    with StopSignals() as stop:
        temp = _new_folder(out)
        try:
            counts = _write_objects(objects, temp, workers, stop)
            text = metadata.format_metadata(metadata.metadata_rows(objects, scale, int(seed)))
            (temp / "metadata.csv").write_text(text, encoding="utf-8", newline="")
            stop.check()
            with stop.deferred():
                _replace(temp, out)
        except BaseException:
            shutil.rmtree(temp, ignore_errors=True)  # created by the mkdir above: ours
            raise
    per_category = {}
    for spec in objects:
        scenes, lines = per_category.get(spec.category.key, (0, 0))
        per_category[spec.category.key] = (
            scenes + len(counts[spec.index]),
            lines + sum(counts[spec.index]),
        )
    return SampleSummary(
        path=out,
        objects=len(objects),
        scenes=sum(s for s, _ in per_category.values()),
        grasps=sum(g for _, g in per_category.values()),
        per_category=per_category,
        bytes=_tree_bytes(out),
        seconds=time.perf_counter() - started,
    )


def _write_objects(objects, root: Path, workers, stop):
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if workers < 1:
        raise BuildError(f"--workers {workers}: must be at least 1")
    counts = {}
    bar = progress(total=len(objects) * catalog.SCENES_PER_OBJECT, desc="sample", unit="scene")
    try:
        if workers == 1 or len(objects) == 1:
            for spec in objects:
                counts[spec.index] = scene.write_object(spec, root)
                bar.update(catalog.SCENES_PER_OBJECT)
                stop.check()
        else:
            context = multiprocessing.get_context("spawn")
            pool = ProcessPoolExecutor(
                max_workers=min(workers, len(objects)), mp_context=context, initializer=_init_worker
            )
            try:
                with (
                    starting_workers()
                ):  # submit starts the workers: they never take a group signal
                    futures = [pool.submit(_write_one, spec, str(root)) for spec in objects]
                for future in as_completed(futures):
                    index, scene_counts = future.result()
                    counts[index] = scene_counts
                    bar.update(catalog.SCENES_PER_OBJECT)
                    stop.check()
            finally:
                # on an error or a signal too: nothing new starts, every worker is joined
                pool.shutdown(wait=True, cancel_futures=True)
    finally:
        bar.close()
    return counts


def _replace(temp: Path, out: Path):
    """Move the finished ``temp`` folder to ``out``, replacing what is there."""
    if os.path.lexists(out):
        if not _is_sample(out):  # checked at the start; the folder may have changed since
            _check_target(out, True)
        old = _new_name(out, "old")
        out.rename(old)  # onto a new name: rename never replaces a non-empty folder nor a file
        temp.rename(out)
        shutil.rmtree(old)  # the release we checked and moved aside: ours
    else:
        temp.rename(out)


def generate_sample(
    out_dir,
    scale: str = "tiny",
    seed: int = 0,
    workers=None,
    *,
    force: bool = False,
    objects_per_category=None,
) -> Path:
    """Write a synthetic Jacquard release (see :func:`write_sample`); returns its folder."""
    return write_sample(
        out_dir, scale, seed, workers, force=force, objects_per_category=objects_per_category
    ).path
