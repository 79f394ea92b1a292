"""The report of a scenario beyond the paper's (``docs/scenarios.md``): one table per scenario,
its columns the scenario's metrics (``docs/metrics.md``). Torch-free.

Results are grouped by their ``scenario`` (:func:`.results.scenario_type`); the paper's
domain-incremental results keep Table 1 (:mod:`.report`), every other scenario gets
``<scenario>.md`` / ``<scenario>.csv``: per method (Table 1's grouping, which
:func:`.report.make_report` hands over) the mean ± population std over its runs of

- ``ACC1``, ``ACC10``, ``ACCc``: accuracy averaged over the tasks seen, after the last task (then
  every task is seen: the paper's A), for 1-GA, 10-GA and class accuracy;
- ``BWT1``, ``BWTc``: Lopez-Paz & Ranzato's backward transfer (negative = forgetting);
- ``F1``, ``Fc``: Chaudhry's forgetting (positive = forgetting);
- ``FWT1``: forward transfer, for runs that carry a ``reference`` row (column shown when any does);
- ``A_AUC1``: the anytime 1-GA's area under the curve of online runs (shown when any has one);

then a table of each task's final 1-GA and class accuracy, by task id. A caption says what the
class accuracy is over in this scenario (the classes seen so far, the task's own, all).
"""

import csv
import io
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from . import cl_metrics
from .table_cells import count_cell, markdown_text, mean_std
from .provenance import build_label, provenance

#: column -> (metric, what it is), in table order
COLUMNS = {
    "ACC1": ("one_grasp", "acc"),
    "ACC10": ("ten_grasp", "acc"),
    "ACCc": ("class_accuracy", "acc"),
    "BWT1": ("one_grasp", "bwt"),
    "BWTc": ("class_accuracy", "bwt"),
    "F1": ("one_grasp", "forgetting"),
    "Fc": ("class_accuracy", "forgetting"),
    "FWT1": ("one_grasp", "fwt"),
    "A_AUC1": ("one_grasp", "auc"),
}
#: columns shown only when some row has a value (they need a reference row / an online run)
OPTIONAL_COLUMNS = ("FWT1", "A_AUC1")
CLASS_HEAD_WORDS = {
    "seen": "over the classes seen so far",
    "per-task": "within each task's own classes (task id given)",
    "all": "over all classes",
}


def run_metrics(result: dict, metric: str) -> Dict[str, Optional[float]]:
    """``acc``, ``bwt``, ``forgetting``, ``fwt``, ``auc`` of one run's ``metric`` (fractions;
    None where undefined: a null matrix, a one-row run, no reference, not online)."""
    out: Dict[str, Optional[float]] = dict.fromkeys(("acc", "bwt", "forgetting", "fwt", "auc"))
    matrix = result["matrices"].get(metric)
    if matrix is None:
        return out
    a = np.asarray(matrix, dtype=np.float64)
    out["acc"] = float(cl_metrics.seen_average_accuracy(a)[-1])
    complete = a.shape[0] == a.shape[1] >= 2
    if complete:
        out["bwt"] = cl_metrics.lopez_paz_bwt(a)
        out["forgetting"] = cl_metrics.forgetting(a)
    reference = (result.get("reference") or {}).get(metric)
    if complete and reference is not None:
        out["fwt"] = cl_metrics.forward_transfer(a, reference)
    out["auc"] = anytime_auc(result, metric)
    return out


def anytime_auc(result: dict, metric: str) -> Optional[float]:
    """A_AUC of a run's anytime curve for ``metric`` (None: not online, not measured, or no
    training sample seen)."""
    anytime = result.get("anytime")
    if not anytime:
        return None
    samples, accuracy = cl_metrics.anytime_curve(anytime, metric)
    if samples[-1] <= 0 or np.isnan(accuracy).any():
        return None
    return cl_metrics.anytime_auc(samples, accuracy)


def _final_per_task(runs: Sequence[dict], metric: str) -> Dict[str, tuple]:
    """task id -> (mean, std) in % of the last row's accuracy on it, over the runs."""
    values: Dict[str, list] = {}
    for r in runs:
        matrix = r["matrices"].get(metric)
        for j, task in enumerate(r.get("tasks") or ()):
            values.setdefault(task, []).append(None if matrix is None else matrix[-1][j])
    return {task: mean_std(v) for task, v in values.items()}


def scenario_rows(groups: Sequence[tuple], label: Callable[[str, list], str]) -> List[dict]:
    """One row per group of runs, with :data:`COLUMNS` as ``(mean, std)`` in % and
    ``per_task``: metric -> task id -> ``(mean, std)``.

    Parameters
    ----------
    groups : sequence of (section, method, runs)
        Table 1's grouping (one method on one build, of one kind), in its order.
    label : callable
        ``label(method, runs)``: how the table names the method.
    """
    rows = []
    for section, method, runs in groups:
        scores = {m: [run_metrics(r, m) for r in runs] for m in {m for m, _ in COLUMNS.values()}}
        row = {
            "section": section,
            "method": method,
            "label": label(method, runs),
            "build": build_label(runs[0]),
            "quick": bool(runs[0].get("quick")),
            "runs": len(runs),
            "orders": sorted({str(r["order"]) for r in runs}),
            "seeds": sorted({str((r.get("config") or {}).get("seed")) for r in runs}),
            "tasks": list(runs[0].get("tasks") or ()),
            "provenance": provenance(runs),
            "per_task": {m: _final_per_task(runs, m) for m in ("one_grasp", "class_accuracy")},
        }
        for column, (metric, key) in COLUMNS.items():
            row[column] = mean_std([s[key] for s in scores[metric]])
        rows.append(row)
    return rows


def shown_columns(rows: List[dict]) -> List[str]:
    """:data:`COLUMNS`, less the optional ones no row has a value for."""
    return [
        c for c in COLUMNS if c not in OPTIONAL_COLUMNS or any(r[c][0] is not None for r in rows)
    ]


def _signed(pair, runs: int) -> str:
    mean, std = pair
    if mean is None:
        return ""
    return f"{mean:+.1f}" if runs == 1 else f"{mean:+.1f} ± {std:.1f}"


def _value(column: str, pair, runs: int) -> str:
    if column.startswith(("BWT", "FWT")):  # signs are the point of these two
        return _signed(pair, runs)
    mean, std = pair
    if mean is None:
        return ""
    return f"{mean:.1f}" if runs == 1 else f"{mean:.1f} ± {std:.1f}"


def caption(scenario: Optional[dict], kind: str) -> str:
    """The scenario's title line: its type, class head and task labels."""
    head = (scenario or {}).get("class_head")
    labels = (scenario or {}).get("task_labels") or {}
    given = [part for part in ("train", "test") if labels.get(part)]
    words = f"task labels at {' and '.join(given)}" if given else "no task labels"
    return f"Scenario: {kind} (class head: {head or 'not recorded'}; {words})"


def markdown_table(
    rows: List[dict], kind: str, scenario: Optional[dict], stamp: Optional[str] = None
) -> str:
    """The scenario's table as markdown: the caption, the stamp in italics, the metrics table,
    each task's final accuracy, and what the columns mean."""
    lines = [f"## {markdown_text(caption(scenario, kind))}", ""]
    if stamp:
        lines += [f"_{markdown_text(stamp)}_", ""]
    columns = shown_columns(rows)
    lines.append(
        "| method | N | " + " | ".join(f"{c} (%)" for c in columns) + " | build | smoke test |"
    )
    lines.append("| --- | ---: | " + " | ".join("---:" for _ in columns) + " | --- | --- |")
    for r in rows:
        lines.append(
            f"| {markdown_text(r['label'])} | {count_cell(r)} | "
            + " | ".join(_value(c, r[c], r["runs"]) for c in columns)
            + f" | {markdown_text(r['build'])} | {'yes' if r['quick'] else 'no'} |"
        )
    lines += ["", *_per_task_table(rows), ""]
    head = CLASS_HEAD_WORDS.get(str((scenario or {}).get("class_head")), "as the run scored it")
    lines.append(
        "ACC: accuracy averaged over the tasks seen, after the last task (every task then: the "
        "paper's A); BWT: backward transfer, Lopez-Paz & Ranzato (negative = forgetting); F: "
        "forgetting, Chaudhry et al. (positive = forgetting); FWT: forward transfer against the "
        "untrained model; A_AUC: area under the anytime accuracy curve (online runs); "
        f"1: 1-GA, 10: 10-GA, c: class accuracy, {head}. Values: mean ± population std over "
        "the N runs (orders × seeds)."
    )
    lines.append("")
    if any(r["quick"] for r in rows):
        lines += ["Rows from `--quick` runs are smoke tests, not benchmark results.", ""]
    return "\n".join(lines)


def _per_task_table(rows: List[dict]) -> List[str]:
    """Each task's 1-GA / class accuracy after the last task, by task id (first row's order)."""
    tasks = list(dict.fromkeys(t for r in rows for t in r["tasks"]))
    if not tasks:
        return []
    lines = [
        "Accuracy on each task after the last task, 1-GA / class accuracy (%):",
        "",
        "| method | " + " | ".join(markdown_text(t) for t in tasks) + " |",
        "| --- | " + " | ".join("---:" for _ in tasks) + " |",
    ]
    for r in rows:
        cells = []
        for t in tasks:
            one = r["per_task"]["one_grasp"].get(t, (None, None))[0]
            cls = r["per_task"]["class_accuracy"].get(t, (None, None))[0]
            cells.append(" / ".join("-" if v is None else f"{v:.1f}" for v in (one, cls)))
        lines.append(f"| {markdown_text(r['label'])} | " + " | ".join(cells) + " |")
    return lines


def csv_table(rows: List[dict], kind: str) -> str:
    """The scenario's table as CSV: scenario, method, label, quick, runs, then mean and std in %
    of every :data:`COLUMNS` entry (empty = undefined) and the row's build."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    header = ["scenario", "method", "label", "quick", "runs"]
    for c in COLUMNS:
        header += [f"{c}_mean", f"{c}_std"]
    writer.writerow(header + ["build"])
    for r in rows:
        line = [kind, r["method"], r["label"], int(r["quick"]), r["runs"]]
        for c in COLUMNS:
            line += ["" if v is None else f"{v:.4f}" for v in r[c]]
        writer.writerow(line + [r["build"]])
    return buffer.getvalue()
