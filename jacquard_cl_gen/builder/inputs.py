"""Build inputs: where the sources are, which scenes are candidates, the selection."""

from __future__ import annotations

import os
import warnings
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from ..errors import BuildError, JacquardWarning
from .manifest import bytes_record
from ..progress import echo, progress

#: environment variables read when neither the command line nor the recipe names the sources
ROOT_ENV, METADATA_ENV, CACHE_ENV = "JACQUARD_ROOT", "SHAPENET_METADATA", "JCL_CACHE"
#: The cached synthetic samples (``{scale}``: demo or tiny). The suffix is the generator's output
#: version: bumped whenever ``jcl-gen sample`` writes other bytes (v2: exact pixels, TIFFs without
#: predictor), so a cache left by an older jacquard-cl-gen is never mistaken for today's sample.
SAMPLE_FOLDER = "sample-{scale}-seed0-v2"
#: what ``build(sample=True)`` / a bare ``--sample`` means
DEFAULT_SAMPLE_SCALE = "demo"


@dataclass(frozen=True)
class Sources:
    """Where a build reads from: the Jacquard root and the category metadata file(s).

    ``metadata`` is None when the recipe names every category by its object ids alone and no
    metadata was given (see :func:`needs_metadata`).
    """

    root: Path
    metadata: Path | None


def sample_cache(scale: str = DEFAULT_SAMPLE_SCALE) -> Path:
    """Folder of a cached synthetic sample: under ``$JCL_CACHE`` or ``~/.cache/jacquard-cl-gen``."""
    base = os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "jacquard-cl-gen"
    return Path(base) / SAMPLE_FOLDER.format(scale=scale)


def sample_scale(sample) -> str | None:
    """The sample scale a ``sample`` argument asks for: None (no sample), "demo" or "tiny"."""
    if sample is None or sample is False:
        return None
    if sample is True:
        return DEFAULT_SAMPLE_SCALE
    from ..sample.catalog import SCALES

    if sample not in SCALES:
        raise BuildError(f"--sample {sample}: expected one of {', '.join(SCALES)}")
    return str(sample)


def ensure_sample(workers=None, scale: str = DEFAULT_SAMPLE_SCALE) -> Sources:
    """A synthetic sample (seed 0; ``demo`` or ``tiny``), generated into the cache when missing."""
    folder = sample_cache(scale)
    if not (folder / "metadata.csv").is_file():
        from ..sample import generate_sample

        echo(f"generating the synthetic {scale} sample in {folder} (once)")
        folder.parent.mkdir(parents=True, exist_ok=True)
        generate_sample(folder, scale=scale, seed=0, workers=workers)
    return Sources(folder, folder / "metadata.csv")


def _from_recipe(recipe, value):
    if value is None or value == "":
        return None
    path = Path(value).expanduser()
    return path if path.is_absolute() else Path(recipe.path).parent / path


def needs_metadata(recipe) -> bool:
    """Whether a build of ``recipe`` needs category metadata.

    It does not when every category lists its ``objects`` and no synsets or labels: the
    object ids then say everything (the Jacquard sample archive has no ShapeNet labels).
    """
    specs = getattr(recipe, "categories", None)
    return not specs or any(spec.needs_metadata for spec in specs)


def resolve_sources(
    recipe, jacquard_root=None, metadata=None, sample=False, workers=None
) -> Sources:
    """Root and metadata by precedence: argument > recipe ``source.*`` > environment.

    The metadata may be missing when :func:`needs_metadata` says so.

    Raises
    ------
    BuildError
        Nothing names the root or the metadata, or the named path does not exist.
    """
    scale = sample_scale(sample)
    if scale is not None:
        if jacquard_root is not None or metadata is not None:
            raise BuildError(
                "--sample builds from the synthetic sample; drop --jacquard-root/--metadata"
            )
        return ensure_sample(workers, scale)
    source = getattr(recipe, "source", None)
    found = {}
    for key, given, env, option in (
        ("root", jacquard_root, ROOT_ENV, "--jacquard-root"),
        ("metadata", metadata, METADATA_ENV, "--metadata"),
    ):
        path = Path(given).expanduser() if given is not None else None
        where = option
        if path is None and source is not None:
            path, where = (
                _from_recipe(recipe, getattr(source, key, None)),
                f"{recipe.path}: source.{key}",
            )
        if path is None and os.environ.get(env):
            path, where = Path(os.environ[env]).expanduser(), f"${env}"
        if path is None and key == "metadata" and not needs_metadata(recipe):
            found[key] = None
            continue
        if path is None:
            raise BuildError(
                f"no Jacquard {key} given: use {option}, recipe key source.{key} or ${env}"
            )
        if not path.exists():
            raise BuildError(f"{path}: {key} does not exist (from {where})")
        found[key] = path
    if not found["root"].is_dir():
        raise BuildError(f"{found['root']}: Jacquard root is not a folder")
    return Sources(found["root"], found["metadata"])


@dataclass(frozen=True)
class Candidates:
    """Scenes that may be selected.

    Attributes
    ----------
    scenes : dict[str, Scene]
        sample id -> scene, for every scanned scene.
    rows : list of (sample_id, object_id, label)
        Labelled scenes with at least one grasp, sorted by sample id.
    grasp_counts : dict[str, int]
        sample id -> number of grasp lines (candidates only).
    files : dict[str, dict]
        ``{path relative to the root: {"bytes", "sha256"}}`` of every grasps.txt read.
    class_names : list of str
        Category names in label order.
    excluded : dict
        ``{"no_grasps": [sample ids], "ambiguous": {object_id: [names]}, "unlabelled": int}``.
    """

    scenes: dict
    rows: list
    grasp_counts: dict
    files: dict
    class_names: list
    excluded: dict


def find_candidates(recipe, sources: Sources) -> Candidates:
    """Scan the root, assign categories, read every candidate's grasps; report what is left out."""
    from ..source import (
        read_file_bytes,
        read_grasps,
        read_object_labels,
        resolve_categories,
        scan,
        top_categories,
    )

    scenes = scan(sources.root)
    if not scenes:
        raise BuildError(f"{sources.root}: no Jacquard scenes found (no *_grasps.txt at any depth)")
    labels = read_object_labels(sources.metadata) if sources.metadata is not None else {}
    object_ids = sorted({s.object_id for s in scenes})
    specs = recipe.categories
    if not specs:
        counts = Counter(s.object_id for s in scenes)
        specs = top_categories(recipe.top, labels, dict(counts))
    assignment = resolve_categories(specs, labels, object_ids)
    if not assignment.label and sources.metadata is None:
        raise BuildError(
            f"{sources.root}: {len(object_ids)} objects found, none of them listed in the "
            f"recipe's categories (objects: ...); wrong --jacquard-root for this recipe?"
        )
    if not assignment.label:  # say which file is wrong, not only "found 0 scenes" per category
        known = sum(1 for o in object_ids if o in labels)
        what = (
            "lists none of them (wrong metadata file for this root?)"
            if not known
            else f"lists {known} of them, none in a recipe category "
            f"({', '.join(s.name for s in specs)})"
        )
        raise BuildError(
            f"{sources.metadata}: {len(object_ids)} objects found under {sources.root}; "
            f"the metadata {what}"
        )
    if assignment.ambiguous or assignment.unlabelled:
        echo(
            f"categories: {len(assignment.ambiguous)} ambiguous objects left out, "
            f"{len(assignment.unlabelled)} objects without metadata"
        )
    rows, counts, empty, files = [], {}, [], {}
    labelled = [
        s for s in sorted(scenes, key=lambda s: s.sample_id) if s.object_id in assignment.label
    ]
    for scene in progress(labelled, desc="grasps", unit="scene"):
        raw = read_file_bytes(scene.grasps, "grasps file")  # read once: parsed and hashed
        n = len(read_grasps(scene.grasps, data=raw))
        files[relative_name(scene.grasps, sources.root)] = bytes_record(raw)
        if n == 0:
            empty.append(scene.sample_id)
            continue
        counts[scene.sample_id] = n
        rows.append((scene.sample_id, scene.object_id, assignment.label[scene.object_id]))
    if empty:
        listed = ", ".join(empty[:10]) + (", ..." if len(empty) > 10 else "")
        warnings.warn(
            f"{len(empty)} scenes have no grasp and are left out: {listed}",
            JacquardWarning,
            stacklevel=2,
        )
    excluded = {
        "no_grasps": empty,
        "ambiguous": {k: list(v) for k, v in sorted(assignment.ambiguous.items())},
        "unlabelled": len(assignment.unlabelled),
    }
    return Candidates(
        {s.sample_id: s for s in scenes}, rows, counts, files, [s.name for s in specs], excluded
    )


def select_and_split(recipe, candidates: Candidates) -> dict:
    """``{split: [(sample_id, label), ...]}`` in sample-id order, every split present."""
    from . import select
    from .store import SPLITS

    spec = recipe.select
    chosen = select.select_scenes(
        candidates.rows, spec.per_category, spec.seed, candidates.class_names, spec.exactly
    )
    if not spec.exactly:
        echo(_selection_line(spec, chosen, candidates.class_names))
    if recipe.splits.proportional:
        counts = select.split_totals(recipe.splits, len(chosen))
        shares = " / ".join(
            f"{float(v):g}" for v in (recipe.splits.train, recipe.splits.val, recipe.splits.test)
        )
        echo(
            f"splits: {shares} of the {len(chosen)} scenes selected: "
            + ", ".join(f"{name} {n}" for name, n in zip(SPLITS, counts))
        )
    splits = select.make_splits(chosen, recipe.splits)
    label = {row[0]: row[2] for row in candidates.rows}
    out = {}
    for split in SPLITS:
        ids = sorted(str(s if isinstance(s, str) else s[0]) for s in splits.get(split, ()))
        out[split] = [(sample_id, label[sample_id]) for sample_id in ids]
    return out


def _selection_line(spec, chosen, class_names) -> str:
    """What ``per_category: all`` or ``{at_most: N}`` took: one line, naming short categories."""
    per_class = Counter(label for _, _, label in chosen)
    counts = [per_class[label] for label in range(len(class_names))]
    if spec.per_category is None:
        fewest = min(range(len(counts)), key=lambda label: (counts[label], label))
        spread = (
            f"{counts[0]} each"
            if len(set(counts)) == 1
            else f"{min(counts)} to {max(counts)} per category, fewest in '{class_names[fewest]}'"
        )
        return f"select: every scene of each category: {len(chosen)} ({spread})"
    short = [(class_names[c], n) for c, n in enumerate(counts) if n < spec.per_category]
    if not short:
        return f"select: {spec.per_category} scenes of each category, {len(chosen)} in all"
    listed = ", ".join(f"'{name}' {n}" for name, n in short[:5]) + (
        ", ..." if len(short) > 5 else ""
    )
    return (
        f"select: at most {spec.per_category} scenes per category; fewer in {len(short)} of "
        f"{len(counts)} categories, all taken ({listed}): {len(chosen)} scenes in all"
    )


def relative_name(path, root) -> str:
    """``path`` relative to ``root`` in POSIX form, or its bare name when it lies outside the root."""
    path, root = Path(path), Path(root)
    if not path.is_relative_to(root):  # only then pay for resolving links and '..'
        path, root = path.resolve(), root.resolve()
    return path.relative_to(root).as_posix() if path.is_relative_to(root) else path.name
