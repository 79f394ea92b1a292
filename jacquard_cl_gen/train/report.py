"""Table 1 and Figure 6 of the paper from result JSONs. Torch-free; matplotlib optional.

Pure functions: :func:`table_rows` (numbers), :func:`markdown_table` and
:func:`csv_table` (text), :func:`validation_curves` (Figure 6 data),
:func:`~.figure6.plot_curves` (PNG, in :mod:`.figure6`); :func:`make_report` writes all of them.

Any result file enters: the trainer's, the recorder's (``jacquard_cl_gen.score.recorder``),
``jcl-gen record``'s, Avalanche's. A method that is not one of the paper's is named by
the file's ``label`` and placed by its ``memory`` flag (``other methods`` when unknown).
Results of different builds are refused (:func:`provenance.check_same_build`) unless
mixing is asked for; every output is stamped with the build, recipe sha256, tool
version, profile, size and epochs it comes from.
"""

import csv
import io
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from .catalogue import CATALOGUE
from .config import METHODS_WITH_MEMORY, METHODS_WITHOUT_MEMORY, TrainError
from .figure6 import curves_csv, plot_curves
from .provenance import check_same_build, provenance, stamp_line
from ..score.results import METRIC_NAMES, atomic_write, cl_summary, collect_results

# Table 1's labels and sections, from the method catalogue; methods outside it (a user's own,
# recorded by the recorder or Avalanche) are labelled and placed from their result files
LABELS = {entry.name: entry.label for entry in CATALOGUE}
SECTIONS = (
    ("without memory", METHODS_WITHOUT_MEMORY),
    ("with memory", METHODS_WITH_MEMORY),
    ("other", ()),
)
SECTION_TITLES = {
    "without memory": "Methods without memory",
    "with memory": "Methods with memory",
    "other": "Other methods",
}
# column -> (metric in the result JSON, summary key)
COLUMNS = {
    "A1": ("one_grasp", "final_A"),
    "A10": ("ten_grasp", "final_A"),
    "Ac": ("class_accuracy", "final_A"),
    "BF1": ("one_grasp", "final_BF"),
    "BF10": ("ten_grasp", "final_BF"),
    "BFc": ("class_accuracy", "final_BF"),
}


def method_label(method: str, results: Sequence[dict] = ()) -> str:
    """The paper's name of a built-in method, else the results' own ``label`` (else the name)."""
    if method in LABELS:
        return LABELS[method]
    labels = [r.get("label") for r in results if isinstance(r.get("label"), str) and r.get("label")]
    return labels[0] if labels else method


def _section(method: str, runs: Sequence[dict]) -> str:
    for section, methods in SECTIONS:
        if method in methods:
            return section
    memory = {r.get("memory") for r in runs}
    if memory == {True}:
        return "with memory"
    if memory == {False}:
        return "without memory"
    return "other"


def _methods_in_order(groups: Dict[str, List[dict]]):
    """(section, method) in the paper's order; other methods after the paper's, by name."""
    placed = []
    for section, methods in SECTIONS:
        placed += [(section, m) for m in methods if m in groups]
        placed += [
            (section, m)
            for m in sorted(groups)
            if m not in LABELS and _section(m, groups[m]) == section
        ]
    return placed


def _mean_std(values: Sequence[Optional[float]]):
    """Mean and population std (ddof = 0) in %, None when any value is undefined."""
    if not values or any(v is None for v in values):
        return None, None
    a = 100.0 * np.asarray(values, dtype=np.float64)
    return float(a.mean()), float(a.std())


def _by_method(results: List[dict]) -> Dict[str, List[dict]]:
    groups: Dict[str, List[dict]] = {}
    seen = set()
    for r in results:
        key = (r["method"], r["order"], tuple(r.get("tasks") or ()))
        if key in seen:
            raise TrainError(
                f"{r.get('_path', r['method'])}: a second result for method "
                f"{r['method']} order {r['order']}; report one run per order"
            )
        seen.add(key)
        groups.setdefault(r["method"], []).append(r)
    return groups


def table_rows(results: List[dict]) -> List[dict]:
    """One row per method present, in the paper's order.

    Returns
    -------
    list of dict
        ``section``, ``method``, ``label``, ``orders`` (list of order indices),
        ``quick`` (any quick run), and for each of :data:`COLUMNS` a
        ``(mean, std)`` pair in % (``(None, None)`` where undefined, e.g. BF of offline).
    """
    groups = _by_method(results)
    rows = []
    for section, method in _methods_in_order(groups):
        runs = sorted(groups[method], key=_order_key)
        row = {
            "section": section,
            "method": method,
            "label": method_label(method, runs),
            "orders": [r["order"] for r in runs],
            "quick": any(r.get("quick") for r in runs),
            "provenance": provenance(runs),
        }
        # recomputed from the matrices: the table never trusts stored summaries
        summaries = [
            {
                m: None if r["matrices"].get(m) is None else cl_summary(r["matrices"][m])
                for m in METRIC_NAMES
            }
            for r in runs
        ]
        for column, (metric, key) in COLUMNS.items():
            row[column] = _mean_std(
                [None if s[metric] is None else s[metric][key] for s in summaries]
            )
        rows.append(row)
    return rows


def _order_key(result: dict):
    return (-1 if result["order"] is None else result["order"], result.get("_path", ""))


def _cell(pair, n_orders: int) -> str:
    mean, std = pair
    if mean is None:
        return ""
    # one order has no spread to report (the paper's offline row has none either)
    return f"{mean:.1f}" if n_orders == 1 else f"{mean:.1f} ± {std:.1f}"


def markdown_table(rows: List[dict], stamp: Optional[str] = None) -> str:
    """Table 1 as markdown: a header per section, values ``mean ± std`` in % (the mean alone
    for a single order); ``stamp`` (:func:`~.provenance.stamp_line`) first, in italics."""
    lines = [f"_{stamp}_", ""] if stamp else []
    for section, _ in SECTIONS:
        part = [r for r in rows if r["section"] == section]
        if not part:
            continue
        title = SECTION_TITLES[section]
        lines.append(f"| {title} | orders | " + " | ".join(f"{c} (%)" for c in COLUMNS) + " |")
        lines.append("| --- | ---: | " + " | ".join("---:" for _ in COLUMNS) + " |")
        for r in part:
            lines.append(
                f"| {r['label']} | {len(r['orders'])} | "
                + " | ".join(_cell(r[c], len(r["orders"])) for c in COLUMNS)
                + " |"
            )
        lines.append("")
    if any(r["quick"] for r in rows):
        lines.append("Rows from `--quick` runs are smoke tests, not benchmark results.")
        lines.append("")
    return "\n".join(lines)


def csv_table(rows: List[dict]) -> str:
    """Table 1 as CSV: one row per method, mean and std columns in % (empty = undefined), then
    the row's provenance (:data:`~.provenance.STAMP_FIELDS`; several values joined by ``;``)."""
    from .provenance import STAMP_FIELDS

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    header = ["section", "method", "label", "orders", "quick"]
    for c in COLUMNS:
        header += [f"{c}_mean", f"{c}_std"]
    writer.writerow(header + list(STAMP_FIELDS))
    for r in rows:
        line = [r["section"], r["method"], r["label"], len(r["orders"]), int(r["quick"])]
        for c in COLUMNS:
            line += ["" if v is None else f"{v:.4f}" for v in r[c]]
        stamp = r.get("provenance", {})
        line += [";".join(map(str, stamp.get(f, []))) for f in STAMP_FIELDS]
        writer.writerow(line)
    return buffer.getvalue()


def validation_curves(results: List[dict], metric: str = "one_grasp") -> Dict[str, dict]:
    """Figure 6 data: per method, the selected checkpoint's current-task validation accuracy
    after each task, in %, averaged over orders (NaN where a run recorded none).

    Returns
    -------
    dict
        method → ``{"mean": [...], "std": [...], "orders": n, "quick", "label", "memory"}``;
        lists have one entry per task position (a single entry for offline / joint runs).
    """
    curves = {}
    groups = _by_method(results)
    for section, method in _methods_in_order(groups):
        runs = groups[method]
        lengths = {len(r["validation"][metric]) for r in runs}
        if len(lengths) != 1:
            raise TrainError(
                f"method {method}: runs have different numbers of tasks "
                f"({sorted(lengths)}); report comparable runs only"
            )
        a = 100.0 * np.asarray(
            [[np.nan if v is None else v for v in r["validation"][metric]] for r in runs],
            dtype=np.float64,
        )
        with np.errstate(invalid="ignore"):
            mean, std = a.mean(axis=0), a.std(axis=0)
        curves[method] = {
            "mean": mean.tolist(),
            "std": std.tolist(),
            "orders": len(runs),
            "quick": any(r.get("quick") for r in runs),
            "label": method_label(method, runs),
            "memory": section == "with memory",
        }
    return curves


def _write_text(path: Path, text: str) -> Path:
    return atomic_write(path, lambda tmp: tmp.write_text(text), "report")


def make_report(paths, out_dir, *, mix_builds: bool = False) -> dict:
    """Write ``table1.md``, ``table1.csv``, ``figure6.csv`` and ``figure6.png`` (if matplotlib).

    Parameters
    ----------
    paths : sequence of path
        Result files or folders of them (any producer: trainer, recorder, record, Avalanche).
    out_dir : path
    mix_builds : bool
        Put results of different builds (name, recipe sha256, image size, task list,
        matrix shape) into one table; refused otherwise, naming what differs.

    Returns
    -------
    dict
        ``rows``, ``curves``, ``files`` (list of written paths), ``note`` (why
        no PNG, or None), ``stamp`` (the provenance line).
    """
    results = collect_results(paths)
    if not mix_builds:
        check_same_build(results)
    stamp = stamp_line(provenance(results))
    rows = table_rows(results)
    curves = validation_curves(results)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TrainError(
            f"{out}: cannot create the report folder ({exc.strerror or exc})"
        ) from None
    files = [
        _write_text(out / "table1.md", markdown_table(rows, stamp)),
        _write_text(out / "table1.csv", csv_table(rows)),
        _write_text(out / "figure6.csv", curves_csv(curves)),
    ]
    png = plot_curves(curves, out / "figure6.png", stamp)
    note = None if png else "matplotlib is not installed: figure6.png skipped (data in figure6.csv)"
    if png:
        files.append(png)
    return {"rows": rows, "curves": curves, "files": files, "note": note, "stamp": stamp}
