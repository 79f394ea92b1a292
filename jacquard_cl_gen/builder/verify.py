"""``jcl-gen verify``: re-hash a build against a manifest and explain every difference.

What is compared (``docs/benchmark.md``, "What verify covers"):

- **structure and attributes**: every group, dataset, link and attribute of the file against
  the manifest's ``objects`` (root attributes such as ``width_scale``, ``recipe``, ``classes``,
  ``orders``, ``format_version``; task ``description`` and ``ops``; ``/tasks`` ``task_ids``).
  Anything in the file that the manifest does not list is reported, and so is anything missing.
- **arrays**: the content hash of every dataset (per-split arrays and ``/classes``), and that
  hard-linked copies are equal; a mismatch names the samples that differ.
- **output files**: the sha256 of the ``.h5`` (a difference alone, with everything above equal,
  is a note: another HDF5 or zlib version lays out the same arrays differently), and the files
  made from the manifest (``selection.csv``, ``croissant.json``), byte for byte.
- with ``--sources``: every source file the build read; the metadata file under the root or
  where ``--metadata`` says.
"""

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__, buildfile
from ..errors import BuildFileError, VerifyError
from .manifest import MANIFEST_NAME, hash_dataset, library_versions, object_records
from .manifest_file import load_manifest  # noqa: F401  (verify.load_manifest: used by tests and callers)
from .verify_files import verify_outputs, verify_sources

#: root attributes that say who made the file, not what it holds: a difference is a note
PROVENANCE_ATTRS = ("tool_version",)


def printable(line: str) -> str:
    """``line`` with undecodable bytes of the file (h5py's surrogates) as ``\\x..`` escapes."""
    return line.encode("utf-8", "backslashreplace").decode("utf-8")


@dataclass
class VerifyReport:
    """Outcome of :func:`verify`: ``ok`` only when nothing mismatched.

    Attributes
    ----------
    mismatches, notes : list of str
        One line each.
    diagnosis : list of str
        Against a reference manifest that the build does not match: the tasks that differ and
        the tool and library versions of both builds, with what they suggest.
    differing : dict
        ``{task id or "/": set of what differs}`` (``"/"``: the root of the file).
    """

    h5_path: Path
    manifest_path: Path
    checked_arrays: int = 0
    checked_objects: int = 0
    checked_sources: int = 0
    mismatches: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    diagnosis: list = field(default_factory=list)
    differing: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.mismatches

    def fail(self, line, paths=(), what=None):
        """Record a mismatch and which tasks (from the ``tasks/<id>/...`` paths) it touches."""
        self.mismatches.append(printable(line))
        for path in paths:
            parts = path.strip("/").split("/")
            task = parts[1] if parts[0] == "tasks" and len(parts) > 1 else "/"
            self.differing.setdefault(task, set()).add(what or parts[-1] or "/")


def _locate(target, manifest):
    """The ``.h5`` that ``load`` reads for ``target`` (the one in the folder), its manifest path and data."""
    target = Path(target)
    if not target.exists():
        raise VerifyError(f"{target}: no such build folder or file")
    with buildfile.errors_as(VerifyError):
        h5_path = buildfile.find(target)
    manifest_path = Path(manifest) if manifest else h5_path.with_name(MANIFEST_NAME)
    data = load_manifest(manifest_path)
    if h5_path.name not in data["outputs"]:
        listed = ", ".join(n for n in sorted(data["outputs"]) if n.endswith(".h5")) or "no .h5"
        raise VerifyError(
            f"{manifest_path}: lists {listed} as the build, but {h5_path} is the build "
            "file `load` reads: not this build's manifest"
        )
    return h5_path, manifest_path, data


# -- structure and attributes ---------------------------------------------------------------


def _type_name(code) -> str:
    try:
        return np.dtype(code).name
    except TypeError:
        return str(code)


def _show(record) -> str:
    if record.get("type") in ("str", "bytes"):
        if "value" in record:
            text = json.dumps(record["value"], ensure_ascii=False)
            return text if len(text) <= 60 else text[:57] + '..."'
        return (
            f"a text of {record.get('chars')} characters (sha256 {str(record.get('sha256'))[:12]})"
        )
    if "value" in record:
        return f"{record['value']} ({_type_name(record.get('type'))})"
    if "shape" in record:
        return (
            f"a {_type_name(record.get('type'))} array of shape {record['shape']} "
            f"(sha256 {str(record.get('sha256'))[:12]})"
        )
    return str(record.get("type", "?"))


def _difference(actual, expected) -> str:
    """``is X, manifest Y``; for two long texts, where they first differ."""
    a, e = actual.get("value"), expected.get("value")
    if (
        isinstance(a, str)
        and isinstance(e, str)
        and actual["type"] == expected["type"]
        and max(len(a), len(e)) > 60
    ):
        i = next((k for k, (x, y) in enumerate(zip(a, e)) if x != y), min(len(a), len(e)))
        lo = max(0, i - 15)
        return (
            f"differs from character {i}: ...{json.dumps(a[lo : i + 25], ensure_ascii=False)}..., "
            f"manifest ...{json.dumps(e[lo : i + 25], ensure_ascii=False)}..."
        )
    return f"is {_show(actual)}, manifest {_show(expected)}"


def _kind(record) -> str:
    kind = record.get("kind", "?")
    if "same_as" in record:
        return f"{kind} (hard link to {record['same_as']})"
    if "target" in record:
        return (
            f"{kind} to {record.get('file', '')}{':' if 'file' in record else ''}{record['target']}"
        )
    return kind


def _shape_key(record) -> tuple:
    return record.get("kind"), record.get("same_as"), record.get("file"), record.get("target")


def _text_difference(actual: str, expected: str) -> str:
    """The first line where two texts differ (for the recipe, whose text the manifest holds)."""
    a, e = actual.splitlines(), expected.splitlines()
    i = next((k for k, (x, y) in enumerate(zip(a, e)) if x != y), min(len(a), len(e)))
    show = lambda lines: json.dumps(
        lines[i].strip() if i < len(lines) else "(end of text)", ensure_ascii=False
    )[:70]
    return f"differs at line {i + 1}: {show(a)}, manifest {show(e)}"


def _verify_objects(actual, expected, report, texts=None) -> bool:
    """Compare the file's objects and attributes with the manifest's; True when all equal.

    ``texts``: ``{(path, key): (text in the file, text in the manifest)}`` for long texts
    recorded by hash whose full text is known (the recipe), to show where they differ.
    """
    ok, cut = True, []
    for path in sorted(set(actual) | set(expected)):
        if any(path.startswith(prefix) for prefix in cut):
            continue
        a, e = actual.get(path), expected.get(path)
        below = sum(
            1 for p in (actual if e is None else expected) if p.startswith(path.rstrip("/") + "/")
        )
        under = f", with {below} objects under it" if below else ""
        if e is None or a is None or _shape_key(a) != _shape_key(e):
            if e is None:
                line = f"{path}: in the build but not in the manifest ({_kind(a)}{under})"
            elif a is None:
                line = f"{path}: missing from the build ({_kind(e)} in the manifest{under})"
            else:
                line = f"{path}: is a {_kind(a)}, manifest has a {_kind(e)}"
            report.fail(line, [path])
            cut.append(path.rstrip("/") + "/")
            ok = False
            continue
        report.checked_objects += 1
        attrs_a, attrs_e = a.get("attrs", {}), e.get("attrs", {})
        for key in sorted(set(attrs_a) | set(attrs_e)):
            where = f"{path}: attribute {key}"
            if key not in attrs_e:
                report.fail(
                    f"{where} in the build but not in the manifest ({_show(attrs_a[key])})",
                    [path],
                    f"attribute {key}",
                )
                ok = False
            elif key not in attrs_a:
                report.fail(
                    f"{where} missing from the build (manifest: {_show(attrs_e[key])})",
                    [path],
                    f"attribute {key}",
                )
                ok = False
            elif attrs_a[key] != attrs_e[key]:
                known = (texts or {}).get((path, key))
                line = f"{where} " + (
                    _text_difference(*known)
                    if known and "value" not in attrs_e[key]
                    else _difference(attrs_a[key], attrs_e[key])
                )
                if path == "/" and key in PROVENANCE_ATTRS:
                    report.notes.append(printable(line + " (who built it, not what it holds)"))
                else:
                    report.fail(line, [path], f"attribute {key}")
                    ok = False
    return ok


# -- arrays -------------------------------------------------------------------------------------


def _explain(path, expected, actual, sample_ids) -> str:
    """One line: which samples of ``path`` differ and a lower bound of the largest difference."""
    recorded = expected.get("sha256")
    if not (
        isinstance(recorded, str) and len(recorded) == 64
    ):  # a null or cut hash: the manifest is bad
        return f"{path}: the manifest records no valid sha256 ({recorded!r}): damaged or hand-edited manifest"
    if "samples" not in expected:
        return f"{path}: content differs from the manifest's (sha256 of the whole array)"
    exp, act = expected.get("samples", {}), actual.get("samples", {})
    digests_e, digests_a = exp.get("sha256", []), act.get("sha256", [])
    if len(digests_e) != len(digests_a):
        return f"{path}: {len(digests_a)} samples, manifest has {len(digests_e)}"
    differ = [i for i, (a, b) in enumerate(zip(digests_e, digests_a)) if a != b]
    if not differ:
        hint = (
            "check grasp_offsets"
            if path.endswith(f"/{buildfile.GRASPS}")
            else "the whole-array hash differs"
        )
        return f"{path}: content hash differs although no single sample does ({hint})"
    names = [
        (sample_ids[i] if i < len(sample_ids) else f"#{i}")
        + (" unreadable" if digests_a[i] == "unreadable" else "")
        for i in differ[:5]
    ]
    line = (
        f"{path}: {len(differ)} of {len(digests_e)} samples differ ({', '.join(names)}"
        + (", ..." if len(differ) > 5 else "")
        + ")"
    )
    if "mean" not in exp:
        return line
    bound, compared = 0.0, False
    for key in ("min", "max", "mean"):
        for i in differ:
            e, a = (
                exp.get(key, [None] * len(digests_e))[i],
                act.get(key, [None] * len(digests_e))[i],
            )
            if e is not None and a is not None:
                bound, compared = max(bound, abs(a - e)), True
    if compared and bound == 0:
        return line + "; values equal in min/max/mean: a small difference"
    if compared:
        line += f"; max abs difference >= {bound:.6g} (from per-sample min/max/mean)"
    return line


def _verify_arrays(handle, data, actual_objects, report) -> bool:
    ok = True
    present = {p.lstrip("/") for p, r in actual_objects.items() if r.get("kind") == "dataset"}
    for path, expected in sorted(data["arrays"].items()):
        names = [path] + list(expected.get("links", []))
        available = [n for n in names if n in present]
        if not available:  # reported by the structure check
            continue
        first = available[0]
        dataset = handle[first]
        split_path = first.rsplit("/", 1)[0]
        offsets_path = f"{split_path}/{buildfile.GRASP_OFFSETS}"
        offsets = None
        if first.endswith(f"/{buildfile.GRASPS}") and offsets_path in handle:
            offsets = handle[offsets_path][()]
        try:
            actual = hash_dataset(dataset, offsets, per_sample="samples" in expected)
        except (OSError, TypeError, ValueError) as exc:
            report.fail(
                f"{first}: cannot be read ({buildfile.one_line(exc)})",
                names,
                path.rsplit("/", 1)[-1],
            )
            ok = False
            continue
        report.checked_arrays += 1
        stats = actual.get("samples", {})
        if any(
            v is not None and not math.isfinite(v)
            for key in ("min", "max")
            for v in stats.get(key, [])
        ):
            report.fail(f"{first}: holds NaN or infinite values (the loaders refuse them)", names)
            ok = False
        for name in available[1:]:
            if handle[name].id != dataset.id:
                copy = hash_dataset(handle[name], offsets, per_sample=False)
                if copy["sha256"] != actual["sha256"]:
                    report.fail(f"{name}: differs from {first} it should equal", [name])
                    ok = False
        if (actual["dtype"], actual["shape"]) != (expected["dtype"], expected["shape"]):
            report.fail(
                f"{first}: dtype/shape {actual['dtype']} {actual['shape']}, manifest "
                f"{expected['dtype']} {expected['shape']}",
                names,
            )
            ok = False
        elif actual["sha256"] != expected["sha256"]:
            ids_path = f"{split_path}/{buildfile.SAMPLE_ID}"
            try:
                ids = buildfile.read_strings(handle[ids_path]) if ids_path in handle else []
            except BuildFileError:
                ids = []
            report.fail(_explain(first, expected, actual, ids), names)
            ok = False
    return ok


def _check_readers(handle, report) -> None:
    """What the loaders refuse (``buildfile``), for a file whose manifest agrees with it: a manifest
    regenerated after an edit records the edit, so the layout rules are checked on their own."""
    try:
        handle_info, seen = buildfile.check_layout(handle), set()
        for task_id in handle_info.task_ids:
            for split in buildfile.SPLITS:
                arrays = buildfile.read_split(handle, handle_info, task_id, split)
                # every value, whether or not the manifest holds per-sample statistics
                buildfile.check_values(arrays, seen=seen)
    except BuildFileError as exc:
        report.fail(f"not a valid build: {exc}")


# -- against a published manifest: what differs and what the versions suggest -------------------


def _versions(data) -> tuple:
    tool = data.get("tool", {}) if isinstance(data.get("tool"), dict) else {}
    libraries = data.get("libraries", {}) if isinstance(data.get("libraries"), dict) else {}
    return str(tool.get("version", "?")), {str(k): str(v) for k, v in libraries.items()}


def _diagnose(report, reference, own) -> None:
    """Lines for a build that does not match a reference manifest."""
    tasks = sorted(t for t in report.differing if t != "/")
    if tasks:
        what = sorted(set().union(*(report.differing[t] for t in tasks)))
        report.diagnosis.append(f"tasks that differ: {', '.join(tasks)} ({', '.join(what)})")
    if "/" in report.differing:
        report.diagnosis.append(
            f"the file root differs too: {', '.join(sorted(report.differing['/']))}"
        )
    if own is None:
        mine_tool, mine_libs, whose = (
            __version__,
            {k: str(v) for k, v in library_versions().items()},
            "installed here",
        )
    else:
        (mine_tool, mine_libs), whose = _versions(own), "this build"
    ref_tool, ref_libs = _versions(reference)
    changed = [
        f"{k} {mine_libs.get(k, '-')} ({whose}) vs {ref_libs.get(k, '-')} (reference)"
        for k in sorted(set(mine_libs) | set(ref_libs))
        if mine_libs.get(k) != ref_libs.get(k)
    ]
    if mine_tool != ref_tool:
        report.diagnosis.append(
            f"jacquard-cl-gen {mine_tool} ({whose}) vs {ref_tool} (reference): builds of different tool "
            f"versions may legitimately differ; rebuild with jacquard-cl-gen {ref_tool} to compare"
        )
    else:
        report.diagnosis.append(
            f"the same jacquard-cl-gen {mine_tool} made both: stored arrays must not depend on the machine or "
            f"on library versions, so this is a bug: please report it with both manifests"
        )
    report.diagnosis.append(
        "library versions differ: " + "; ".join(changed)
        if changed
        else "library versions are the same in both ("
        + ", ".join(f"{k} {v}" for k, v in sorted(ref_libs.items()))
        + ")"
    )


def verify(target, manifest=None, sources=None, metadata=None) -> VerifyReport:
    """Re-hash a build (and optionally its sources) against a manifest.

    Parameters
    ----------
    target : path
        A build folder (holding ``manifest.json`` and the ``.h5`` it lists) or an ``.h5`` file.
    manifest : path, optional
        A reference manifest to check against instead of the build's own.
    sources : path, optional
        A Jacquard root: re-hash every source file the manifest lists.
    metadata : path, optional
        The category metadata file the build read, wherever it lies (as ``build --metadata``);
        without it, ``sources`` looks for it under the root. Given alone, only it is checked.

    Returns
    -------
    VerifyReport
        ``ok`` is True only when every object and attribute, every array, the output files
        (except a ``.h5`` whose bytes alone differ: a note) and the source files match.
    """
    h5_path, manifest_path, data = _locate(target, manifest)
    report = VerifyReport(h5_path, manifest_path)
    with buildfile.errors_as(VerifyError):
        handle = buildfile.open_file(h5_path)
    try:
        with handle:
            # links and storage that read bytes from elsewhere: refused before any array is read
            with buildfile.errors_as(VerifyError):
                buildfile.check_storage(handle)
            actual_objects = object_records(handle)
            texts = {}
            recipe_text = (data.get("recipe") or {}).get("text")
            if isinstance(recipe_text, str) and isinstance(handle.attrs.get("recipe"), str):
                texts["/", "recipe"] = (handle.attrs["recipe"], recipe_text)
            objects_ok = _verify_objects(actual_objects, data["objects"], report, texts)
            arrays_ok = _verify_arrays(handle, data, actual_objects, report)
            if report.ok:
                _check_readers(handle, report)
    except (
        buildfile.H5_ERRORS
    ) as exc:  # a flipped byte in an object header: h5py's KeyError, OSError
        raise VerifyError(
            f"{h5_path}: damaged HDF5 file, its structure cannot be read "
            f"({type(exc).__name__}: {buildfile.one_line(exc)})"
        ) from None
    verify_outputs(h5_path, data, objects_ok and arrays_ok, report)
    if sources is not None or metadata is not None:
        recorded = data.get("sources", {})
        if metadata is not None and not recorded.get("metadata"):
            report.notes.append(f"{metadata}: the build read no metadata file; not compared")
        verify_sources(
            None if sources is None else Path(sources),
            recorded,
            report,
            None if metadata is None else Path(metadata),
        )
    own_path = h5_path.parent / MANIFEST_NAME
    reference = not own_path.exists() or own_path.resolve() != Path(manifest_path).resolve()
    if reference and not report.ok:
        try:
            own = load_manifest(own_path) if own_path.is_file() else None
        except VerifyError:
            own = None
        _diagnose(report, data, own)
    for lines in (
        report.mismatches,
        report.notes,
        report.diagnosis,
    ):  # names from the file or manifest
        lines[:] = [printable(line) for line in lines]
    return report
