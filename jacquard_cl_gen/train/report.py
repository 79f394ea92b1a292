"""Table 1 and Figure 6 of the paper from result JSONs. Torch-free; matplotlib optional.

Pure functions: :func:`table_rows` (numbers), :func:`markdown_table` and
:func:`csv_table` (text), :func:`validation_curves` (Figure 6 data),
:func:`plot_curves` (PNG); :func:`make_report` writes all of them.
"""
import csv
import io
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from .catalogue import CATALOGUE
from .config import METHODS_WITH_MEMORY, METHODS_WITHOUT_MEMORY, TrainError
from .results import METRIC_NAMES, atomic_write, cl_summary, collect_results

# Table 1's labels and sections, from the method catalogue
LABELS = {entry.name: entry.label for entry in CATALOGUE}
SECTIONS = (("without memory", METHODS_WITHOUT_MEMORY), ("with memory", METHODS_WITH_MEMORY))
# column -> (metric in the result JSON, summary key)
COLUMNS = {"A1": ("one_grasp", "final_A"), "A10": ("ten_grasp", "final_A"),
           "Ac": ("class", "final_A"), "BF1": ("one_grasp", "final_BF"),
           "BF10": ("ten_grasp", "final_BF"), "BFc": ("class", "final_BF")}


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
        key = (r["method"], r["order"])
        if key in seen:
            raise TrainError(f"{r.get('_path', r['method'])}: a second result for method "
                             f"{r['method']} order {r['order']}; report one run per order")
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
    for section, methods in SECTIONS:
        for method in methods:
            runs = sorted(groups.get(method, []), key=lambda r: r["order"])
            if not runs:
                continue
            row = {"section": section, "method": method, "label": LABELS[method],
                   "orders": [r["order"] for r in runs], "quick": any(r.get("quick") for r in runs)}
            # recomputed from the matrices: the table never trusts stored summaries
            summaries = [{m: cl_summary(r["matrices"][m]) for m in METRIC_NAMES} for r in runs]
            for column, (metric, key) in COLUMNS.items():
                row[column] = _mean_std([s[metric][key] for s in summaries])
            rows.append(row)
    return rows


def _cell(pair, n_orders: int) -> str:
    mean, std = pair
    if mean is None:
        return ""
    # one order has no spread to report (the paper's offline row has none either)
    return f"{mean:.1f}" if n_orders == 1 else f"{mean:.1f} ± {std:.1f}"


def markdown_table(rows: List[dict]) -> str:
    """Table 1 as markdown: a header per section, values ``mean ± std`` in % (the mean alone for a single order)."""
    lines = []
    for section, _ in SECTIONS:
        part = [r for r in rows if r["section"] == section]
        if not part:
            continue
        title = f"Methods {section}"
        lines.append(f"| {title} | orders | " + " | ".join(f"{c} (%)" for c in COLUMNS) + " |")
        lines.append("| --- | ---: | " + " | ".join("---:" for _ in COLUMNS) + " |")
        for r in part:
            lines.append(f"| {r['label']} | {len(r['orders'])} | "
                         + " | ".join(_cell(r[c], len(r["orders"])) for c in COLUMNS) + " |")
        lines.append("")
    if any(r["quick"] for r in rows):
        lines.append("Rows from `--quick` runs are smoke tests, not benchmark results.")
        lines.append("")
    return "\n".join(lines)


def csv_table(rows: List[dict]) -> str:
    """Table 1 as CSV: one row per method, mean and std columns in % (empty = undefined)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    header = ["section", "method", "label", "orders", "quick"]
    for c in COLUMNS:
        header += [f"{c}_mean", f"{c}_std"]
    writer.writerow(header)
    for r in rows:
        line = [r["section"], r["method"], r["label"], len(r["orders"]), int(r["quick"])]
        for c in COLUMNS:
            line += ["" if v is None else f"{v:.4f}" for v in r[c]]
        writer.writerow(line)
    return buffer.getvalue()


def validation_curves(results: List[dict], metric: str = "one_grasp") -> Dict[str, dict]:
    """Figure 6 data: per method, the selected checkpoint's current-task validation accuracy
    after each task, in %, averaged over orders.

    Returns
    -------
    dict
        method → ``{"mean": [...], "std": [...], "orders": n}``; lists have one
        entry per task position (a single entry for offline).
    """
    curves = {}
    groups = _by_method(results)
    for _, methods in SECTIONS:
        for method in methods:
            runs = groups.get(method)
            if not runs:
                continue
            lengths = {len(r["validation"][metric]) for r in runs}
            if len(lengths) != 1:
                raise TrainError(f"method {method}: runs have different numbers of tasks "
                                 f"({sorted(lengths)}); report comparable runs only")
            a = 100.0 * np.asarray([r["validation"][metric] for r in runs], dtype=np.float64)
            curves[method] = {"mean": a.mean(axis=0).tolist(), "std": a.std(axis=0).tolist(),
                              "orders": len(runs), "quick": any(r.get("quick") for r in runs)}
    return curves


def plot_curves(curves: Dict[str, dict], path) -> Optional[Path]:
    """Draw Figure 6 to ``path`` (PNG); None when matplotlib is not installed."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    path = Path(path)
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    n_tasks = max((len(c["mean"]) for c in curves.values()), default=1)
    for method, curve in curves.items():
        style = "--" if method in METHODS_WITH_MEMORY else "-"
        if len(curve["mean"]) == 1:  # offline: one joint stage, drawn as a reference line
            ax.axhline(curve["mean"][0], color="black", linestyle=":", label=_label(method, curve))
            continue
        x = np.arange(1, len(curve["mean"]) + 1)
        ax.plot(x, curve["mean"], style, marker="o", markersize=3, label=_label(method, curve))
    ax.set_xlabel("task (position in the training order)")
    ax.set_ylabel("validation 1-GA of the current task (%)")
    ax.set_xticks(np.arange(1, n_tasks + 1))
    ax.set_title("Validation accuracy after each task (mean over orders)")
    if any(c.get("quick") for c in curves.values()):
        # a --quick curve must not pass for a result when the PNG travels without its table
        ax.set_title("SMOKE TEST (--quick runs): not benchmark results", color="red",
                     fontsize=9, loc="left", pad=18)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", metadata={"Software": None}),
                     "figure")
    finally:
        plt.close(fig)
    return path


def _label(method: str, curve: dict) -> str:
    return LABELS[method] + (" (--quick)" if curve.get("quick") else "")


def _write_text(path: Path, text: str) -> Path:
    return atomic_write(path, lambda tmp: tmp.write_text(text), "report")


def make_report(paths, out_dir) -> dict:
    """Write ``table1.md``, ``table1.csv``, ``figure6.csv`` and ``figure6.png`` (if matplotlib).

    Returns
    -------
    dict
        ``rows``, ``curves``, ``files`` (list of written paths), ``note`` (why
        no PNG, or None).
    """
    results = collect_results(paths)
    rows = table_rows(results)
    curves = validation_curves(results)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TrainError(f"{out}: cannot create the report folder ({exc.strerror or exc})") from None
    files = [_write_text(out / "table1.md", markdown_table(rows)),
             _write_text(out / "table1.csv", csv_table(rows)),
             _write_text(out / "figure6.csv", curves_csv(curves))]
    png = plot_curves(curves, out / "figure6.png")
    note = None if png else "matplotlib is not installed: figure6.png skipped (data in figure6.csv)"
    if png:
        files.append(png)
    return {"rows": rows, "curves": curves, "files": files, "note": note}


def curves_csv(curves: Dict[str, dict]) -> str:
    """Figure 6 data as CSV: method, task position (1-based), mean and std in %, orders."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["method", "task", "mean", "std", "orders"])
    for method, c in curves.items():
        for i, (m, s) in enumerate(zip(c["mean"], c["std"])):
            writer.writerow([method, i + 1, f"{m:.4f}", f"{s:.4f}", c["orders"]])
    return buffer.getvalue()
