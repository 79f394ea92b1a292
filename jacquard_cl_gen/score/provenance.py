"""Where a result comes from: the build check of ``jcl-gen report`` and the stamp of its outputs.

Torch-free. A result file records its build (``build``: name, version, recipe sha256,
image size, width scale, classes), the task list of its order, the tool version and the
protocol (profile, network size, epochs per task). Runs of different builds measure different
things; :func:`check_same_build` refuses to put them in one table, naming what differs. A
build is what was built, not which of its tasks a run trained: the runs of one sweep with
``--tasks K`` over several orders (``[T0, T1, T2]`` and ``[T0, T1, T4]``) are one build.
"""

from __future__ import annotations

from typing import Dict, List, Sequence

from ..errors import ResultError

#: The provenance stamped on Table 1 (markdown and CSV) and Figure 6, in this order.
STAMP_FIELDS = ("build", "recipe_sha256", "tool_version", "profile", "size", "epochs")


def _build(result: dict) -> dict:
    build = result.get("build")
    return build if isinstance(build, dict) else {}


def build_identity(result: dict) -> Dict[str, object]:
    """What was built, which must agree between results in one table: build name and version,
    recipe sha256, image size, width scale and classes (None where a file, e.g. one of format
    version 1, does not say). Not the task list: a run's order picks tasks of the build."""
    build = _build(result)
    name = build.get("build")
    version = build.get("build_version")
    classes = build.get("classes")
    return {
        "build name": None if name is None else f"{name} {version}".strip() if version else name,
        "recipe sha256": build.get("recipe_sha256"),
        "image size": build.get("image_size"),
        "width scale": build.get("width_scale"),
        "classes": None if classes is None else ", ".join(map(str, classes)),
    }


def build_key(result: dict) -> tuple:
    """:func:`build_identity` as a hashable key: equal keys, one build."""
    return tuple(build_identity(result).values())


def build_label(result: dict) -> str:
    """A build as Table 1's rows name it: ``jacquard-cl-tiny 2.0.0 08441f8f9012`` (name,
    version, the recipe sha256's first 12 digits); ``?`` for what a file does not record,
    ``(not recorded)`` when it records neither (format version 1)."""
    identity = build_identity(result)
    name, sha = identity["build name"], identity["recipe sha256"]
    if name is None and sha is None:
        return "(not recorded)"
    return f"{name or '?'} {sha[:12] if sha else '?'}"


def check_same_build(results: Sequence[dict]) -> None:
    """Refuse results of different builds in one line that names the files and what differs.

    Raises
    ------
    ResultError
        ``a.json and b.json come from different builds (recipe sha256 1f2e… vs 9a0b…;
        image size 64 vs 224); report them apart, or pass --mix-builds``.
    """
    if not results:
        return
    first = results[0]
    reference = build_identity(first)
    for other in results[1:]:
        identity = build_identity(other)
        differs = [
            f"{key} {_short(key, reference[key])} vs {_short(key, identity[key])}"
            for key in reference
            if reference[key] != identity[key]
        ]
        if differs:
            raise ResultError(
                f"{first.get('_path', first['method'])} and "
                f"{other.get('_path', other['method'])} come from different builds "
                f"({'; '.join(differs)}); report them apart, or pass --mix-builds "
                f"to put them in one table"
            )


def _short(key: str, value) -> str:
    if value is None:
        return "(not recorded)"
    if key == "recipe sha256":
        return str(value)[:12]
    return str(value) if key != "classes" else f"[{value}]"


def provenance(results: Sequence[dict]) -> Dict[str, List]:
    """Distinct values of :data:`STAMP_FIELDS` over ``results``, each sorted (as strings)."""
    values: Dict[str, set] = {field: set() for field in STAMP_FIELDS}
    for r in results:
        build = _build(r)
        config = r.get("config") if isinstance(r.get("config"), dict) else {}
        name = build.get("build")
        if name:
            version = build.get("build_version")
            values["build"].add(f"{name} {version}" if version else str(name))
        if build.get("recipe_sha256"):
            values["recipe_sha256"].add(str(build["recipe_sha256"]))
        if r.get("tool_version"):
            values["tool_version"].add(str(r["tool_version"]))
        if r.get("profile"):
            values["profile"].add(str(r["profile"]) + (" (--quick)" if r.get("quick") else ""))
        if r.get("size") is not None:
            values["size"].add(str(r["size"]))
        epochs = r.get("epochs_per_task", config.get("epochs"))
        if epochs is not None:
            values["epochs"].add(str(epochs))
    return {field: sorted(v) for field, v in values.items()}


def stamp_line(stamp: Dict[str, List]) -> str:
    """One line: ``build jacquard-cl-tiny 2.0.0 · recipe sha256 1f2e3d4c5b6a · jcl-gen 0.4.0 ·
    profile paper · size 32 px · 1 epochs/task`` (``/`` between several values; ``?`` unknown)."""

    def join(field, short=None):
        items = stamp.get(field) or ["?"]
        return " / ".join(v[:short] if short and v != "?" else v for v in items)

    return (
        f"build {join('build')} · recipe sha256 {join('recipe_sha256', 12)} · "
        f"jcl-gen {join('tool_version')} · profile {join('profile')} · "
        f"size {join('size')} px · {join('epochs')} epochs/task"
    )
