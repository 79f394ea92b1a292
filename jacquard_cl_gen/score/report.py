"""Table 1 and Figure 6 of the paper from result JSONs. Torch-free; matplotlib optional.

Pure functions: :func:`table_rows` (numbers), :func:`markdown_table` and
:func:`csv_table` (text), :func:`validation_curves` (Figure 6 data),
:func:`~.figure6.plot_curves` (PNG, in :mod:`.figure6`); :func:`make_report` writes all of them.
Table 1 is the paper's domain-incremental benchmark: results of other scenarios get tables of
their own (:mod:`.scenario_report`), online runs their anytime curves (:mod:`.anytime_plot`).

Any result file enters: the trainer's, the recorder's (``jacquard_cl_gen.score.recorder``),
``jcl-gen record``'s, Avalanche's. The methods the table knows by name (``methods``: the
reference trainer's catalogue, :data:`jacquard_cl_gen.train.catalogue.CATALOGUE`, for
``jcl-gen report``) are labelled and placed in their order; any other method is named by the
file's ``label`` and placed by its ``memory`` flag (``other methods`` when unknown).

A row of Table 1 is one method on one build, smoke tests (``--quick``) apart: its values are
the mean ± population std over its N runs, every order and seed (``config.seed``) there is, one
run per (order, seed). Results of different builds are refused
(:func:`provenance.check_same_build`) unless mixing is asked for; then a method gets a row per
build, each labelled by its build. Every output is stamped with the build, recipe sha256, tool
version, profile, size and epochs it comes from.
"""

import csv
import io
import re
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..errors import ResultError
from .figure6 import curves_csv, plot_curves
from .provenance import build_key, build_label, check_same_build, provenance, stamp_line
from .result_fields import DEFAULT_SCENARIO, check_result_fields
from .results import METRIC_NAMES, atomic_write, cl_summary, collect_results, scenario_type
from .table_cells import cell, count_cell, markdown_text, mean_std

#: Table 1's sections, in its order. A method the table knows (``methods``) is placed by its
#: ``memory``; any other (a user's own, recorded by the recorder or Avalanche) by its result files.
SECTIONS = ("without memory", "with memory", "other")
SECTION_TITLES = {
    "without memory": "Methods without memory",
    "with memory": "Methods with memory",
    "other": "Other methods",
}
#: The folders a sweep with several seeds writes (``jcl-gen sweep --seeds 0,1``), read with theirs.
SEED_FOLDER = re.compile(r"seed[0-9]{1,18}")
# column -> (metric in the result JSON, summary key)
COLUMNS = {
    "A1": ("one_grasp", "final_A"),
    "A10": ("ten_grasp", "final_A"),
    "Ac": ("class_accuracy", "final_A"),
    "BF1": ("one_grasp", "final_BF"),
    "BF10": ("ten_grasp", "final_BF"),
    "BFc": ("class_accuracy", "final_BF"),
}


def method_label(method: str, results: Sequence[dict] = (), methods: Sequence = ()) -> str:
    """The label of a method the table knows (``methods``: objects with ``name`` and ``label``,
    e.g. the trainer's catalogue), else the results' own ``label`` (else the name)."""
    for known in methods:
        if known.name == method:
            return known.label
    labels = [r.get("label") for r in results if isinstance(r.get("label"), str) and r.get("label")]
    return labels[0] if labels else method


def _section(method: str, runs: Sequence[dict], methods: Sequence) -> str:
    for known in methods:
        if known.name == method:
            return "with memory" if known.memory else "without memory"
    memory = {r.get("memory") for r in runs}
    if memory == {True}:
        return "with memory"
    if memory == {False}:
        return "without memory"
    return "other"


def _seed(result: dict) -> Optional[int]:
    """The run's seed (``config.seed``: the trainer's, Avalanche's; None where not recorded)."""
    config = result.get("config")
    return config.get("seed") if isinstance(config, dict) else None


def _order(result: dict):
    """The run's order: its index, or for an order the build does not have, its task list."""
    return result["order"] if result["order"] is not None else tuple(result.get("tasks") or ())


def _sort_key(value):
    """Orders and seeds sorted: indices first, then task lists; None (not recorded) last."""
    return (value is None, isinstance(value, tuple), value if value is not None else 0)


def _order_words(order) -> str:
    return f"order {order}" if not isinstance(order, tuple) else f"order [{', '.join(order)}]"


#: A row of Table 1: (section, method, its runs), all of one build and one kind (quick or not).
Group = Tuple[str, str, List[dict]]


def _groups(results: Sequence[dict], methods: Sequence = ()) -> List[Group]:
    """The rows of Table 1 in the paper's order: per section its methods (those of ``methods``
    first, in its order, then others by name), per method one row for each build (by label)
    and kind.

    Raises
    ------
    ResultError
        Two results of one method, build and kind for the same order and seed.
    """
    runs: Dict[tuple, List[dict]] = {}
    first: Dict[tuple, str] = {}
    for r in results:
        key = (r["method"], build_key(r), bool(r.get("quick")))
        run = key + (_order(r), _seed(r))
        where = r.get("_path", r["method"])
        if run in first:
            seed = _seed(r)
            raise ResultError(
                f"{where}: a second result for method {r['method']} {_order_words(_order(r))} "
                f"seed {'(not recorded)' if seed is None else seed} (the first: {first[run]}); "
                f"report one run per order and seed"
            )
        first[run] = where
        runs.setdefault(key, []).append(r)
    groups = [
        (_section(method, group, methods), method, sorted(group, key=_run_key))
        for (method, _, _), group in runs.items()
    ]
    rank = {known.name: i for i, known in enumerate(methods)}
    groups.sort(
        key=lambda g: (
            SECTIONS.index(g[0]),
            rank.get(g[1], len(rank)),
            g[1],
            build_label(g[2][0]),
            bool(g[2][0].get("quick")),
        )
    )
    return groups


def _run_key(result: dict):
    return (_sort_key(_order(result)), _sort_key(_seed(result)), result.get("_path", ""))


def _distinct(values) -> list:
    return sorted(set(values), key=_sort_key)


def table_rows(results: List[dict], methods: Sequence = ()) -> List[dict]:
    """One row per method, build and kind present, in the paper's order.

    ``methods``: the methods the table knows by name, in its order (objects with ``name``,
    ``label`` and ``memory``, e.g. :data:`jacquard_cl_gen.train.catalogue.CATALOGUE`).

    Returns
    -------
    list of dict
        ``section``, ``method``, ``label``, ``build`` (:func:`~.provenance.build_label`),
        ``quick`` (the row's runs are ``--quick`` smoke tests), ``runs`` (N), ``orders`` and
        ``seeds`` (the distinct orders and seeds of its runs; an order the build does not
        have is its task list, a seed not recorded None), ``provenance``, and for each of
        :data:`COLUMNS` a ``(mean, std)`` pair in % over the N runs (``(None, None)`` where
        undefined, e.g. BF of offline).
    """
    rows = []
    for section, method, runs in _groups(results, methods):
        row = {
            "section": section,
            "method": method,
            "label": method_label(method, runs, methods),
            "build": build_label(runs[0]),
            "quick": bool(runs[0].get("quick")),
            "runs": len(runs),
            "orders": _distinct(_order(r) for r in runs),
            "seeds": _distinct(_seed(r) for r in runs),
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
            row[column] = mean_std(
                [None if s[metric] is None else s[metric][key] for s in summaries]
            )
        rows.append(row)
    return rows


def markdown_table(rows: List[dict], stamp: Optional[str] = None) -> str:
    """Table 1 as markdown: a header per section, values ``mean ± std`` in % over each row's N
    runs (the mean alone for N = 1), N as orders × seeds, then the row's build and whether it is
    a smoke test; ``stamp`` (:func:`~.provenance.stamp_line`) first, in italics."""
    lines = [f"_{markdown_text(stamp)}_", ""] if stamp else []
    for section in SECTIONS:
        part = [r for r in rows if r["section"] == section]
        if not part:
            continue
        title = SECTION_TITLES[section]
        lines.append(
            f"| {title} | N (orders × seeds) | "
            + " | ".join(f"{c} (%)" for c in COLUMNS)
            + " | build | smoke test |"
        )
        lines.append("| --- | ---: | " + " | ".join("---:" for _ in COLUMNS) + " | --- | --- |")
        for r in part:
            lines.append(
                f"| {markdown_text(r['label'])} | {count_cell(r)} | "
                + " | ".join(cell(r[c], r["runs"]) for c in COLUMNS)
                + f" | {markdown_text(r['build'])} | {'yes' if r['quick'] else 'no'} |"
            )
        lines.append("")
    lines.append(
        "N: the runs of a row, its orders × seeds; values: their mean ± population std, "
        "the mean alone for N = 1."
    )
    lines.append("")
    if any(r["quick"] for r in rows):
        lines.append("Rows from `--quick` runs are smoke tests, not benchmark results.")
        lines.append("")
    return "\n".join(lines)


def csv_table(rows: List[dict]) -> str:
    """Table 1 as CSV: one row per method, build and kind; ``runs``, ``orders`` and ``seeds``
    (N and its distinct orders and seeds), mean and std columns in % (empty = undefined), then
    the row's provenance (:data:`~.provenance.STAMP_FIELDS`; several values joined by ``;``)."""
    from .provenance import STAMP_FIELDS

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    header = ["section", "method", "label", "quick", "runs", "orders", "seeds"]
    for c in COLUMNS:
        header += [f"{c}_mean", f"{c}_std"]
    writer.writerow(header + list(STAMP_FIELDS))
    for r in rows:
        line = [r["section"], r["method"], r["label"], int(r["quick"])]
        line += [r["runs"], len(r["orders"]), len(r["seeds"])]
        for c in COLUMNS:
            line += ["" if v is None else f"{v:.4f}" for v in r[c]]
        stamp = r.get("provenance", {})
        line += [";".join(map(str, stamp.get(f, []))) for f in STAMP_FIELDS]
        writer.writerow(line)
    return buffer.getvalue()


def validation_curves(
    results: List[dict], metric: str = "one_grasp", methods: Sequence = ()
) -> List[dict]:
    """Figure 6 data, one curve per row of Table 1 (``methods`` as for :func:`table_rows`):
    the selected checkpoint's current-task validation accuracy after each task, in %, averaged
    over the row's runs (NaN where a run recorded none).

    Returns
    -------
    list of dict
        ``method``, ``label``, ``build``, ``quick``, ``memory``, ``runs`` (N), ``mean`` and
        ``std``; the lists have one entry per task position (one for offline / joint runs).
    """
    curves = []
    for section, method, runs in _groups(results, methods):
        lengths = {len(r["validation"][metric]) for r in runs}
        if len(lengths) != 1:
            raise ResultError(
                f"method {method}: runs have different numbers of tasks "
                f"({sorted(lengths)}); report comparable runs only"
            )
        a = 100.0 * np.asarray(
            [[np.nan if v is None else v for v in r["validation"][metric]] for r in runs],
            dtype=np.float64,
        )
        with np.errstate(invalid="ignore"):
            mean, std = a.mean(axis=0), a.std(axis=0)
        curves.append(
            {
                "method": method,
                "label": method_label(method, runs, methods),
                "build": build_label(runs[0]),
                "quick": bool(runs[0].get("quick")),
                "memory": section == "with memory",
                "runs": len(runs),
                "mean": mean.tolist(),
                "std": std.tolist(),
            }
        )
    return curves


def _with_seed_folders(paths) -> list:
    """``paths``, each folder followed by its ``seed<S>/`` folders (a sweep with several seeds
    writes there), by seed; a link is not followed, as nothing outside a folder is read."""
    expanded = []
    for path in map(Path, paths):
        expanded.append(path)
        if path.is_dir():
            seeds = [
                q
                for q in path.iterdir()
                if SEED_FOLDER.fullmatch(q.name) and q.is_dir() and not q.is_symlink()
            ]
            expanded += sorted(seeds, key=lambda q: int(q.name[4:]))
    return list(dict.fromkeys(expanded))  # results/ and results/seed0 given: read once


def read_report_results(paths) -> List[dict]:
    """The result files under ``paths`` and their ``seed<S>/`` folders
    (:func:`~jacquard_cl_gen.score.results.collect_results`), each with the fields the report
    prints or compares checked (:func:`~jacquard_cl_gen.score.result_fields.check_result_fields`).

    Raises
    ------
    ResultError
        One line naming the file and the first field of the wrong type or size.
    """
    results = collect_results(_with_seed_folders(paths))
    for r in results:
        check_result_fields(r, r["_path"])
    return results


def _write_text(path: Path, text: str) -> Path:
    return atomic_write(path, lambda tmp: tmp.write_text(text), "report")


def make_report(paths, out_dir, *, mix_builds: bool = False, methods: Sequence = ()) -> dict:
    """Write the report of the results under ``paths``, one part per scenario.

    The paper's domain-incremental results (those without a ``scenario``, or with one of that
    type) give ``table1.md``, ``table1.csv``, ``figure6.csv`` and ``figure6.png`` (if
    matplotlib); every other scenario ``<scenario>.md`` and ``<scenario>.csv``
    (:mod:`.scenario_report`: its metrics, stamped with the scenario). Results of online runs
    (``anytime``) add ``<scenario>-anytime.png`` (if matplotlib) and ``<scenario>-anytime.csv``.
    Scenarios are never averaged together.

    Parameters
    ----------
    paths : sequence of path
        Result files or folders of them (any producer: trainer, recorder, record, Avalanche);
        a folder's ``seed<S>/`` folders too (a sweep's with several seeds): the runs of every
        seed enter the same rows.
    out_dir : path
    mix_builds : bool
        Put results of different builds (name and version, recipe sha256, image size, width
        scale, classes) of one scenario into one table, a row per method and build; refused
        otherwise, naming what differs.
    methods : sequence
        The methods Table 1 knows by name, in its order: objects with ``name``, ``label`` and
        ``memory`` (``jcl-gen report`` passes the trainer's
        :data:`~jacquard_cl_gen.train.catalogue.CATALOGUE`). Others are named by their files'
        ``label`` and placed by their ``memory`` flag.

    Returns
    -------
    dict
        ``rows``, ``curves``, ``stamp`` (Table 1's; empty / None without domain-incremental
        results), ``scenarios`` (scenario -> ``rows``, ``stamp``), ``tables`` (the markdown
        files, in order), ``files`` (every written path), ``note`` (why no PNG, or None).
    """
    from . import scenario_report

    groups: Dict[str, List[dict]] = {}
    for r in read_report_results(paths):
        groups.setdefault(scenario_type(r.get("scenario")), []).append(r)
    if not mix_builds:
        for group in groups.values():
            check_same_build(group)
    kinds = sorted(groups, key=lambda kind: (kind != DEFAULT_SCENARIO, kind))
    # every table's rows before anything is written: a refused result leaves no folder behind
    rows = {
        kind: table_rows(groups[kind], methods)
        if kind == DEFAULT_SCENARIO
        else scenario_report.scenario_rows(
            _groups(groups[kind], methods), lambda m, runs: method_label(m, runs, methods)
        )
        for kind in kinds
    }
    curves = validation_curves(groups.get(DEFAULT_SCENARIO, []), methods=methods)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ResultError(
            f"{out}: cannot create the report folder ({exc.strerror or exc})"
        ) from None
    report: dict = {"rows": [], "curves": [], "stamp": None, "scenarios": {}, "tables": []}
    files: List[Path] = []
    notes: List[str] = []
    for kind in kinds:
        results = groups[kind]
        stamp = stamp_line(provenance(results))
        if kind == DEFAULT_SCENARIO:
            if not _paper_report(rows[kind], curves, out, stamp, report, files):
                notes.append("figure6.png skipped (data in figure6.csv)")
        else:
            table = scenario_report.markdown_table(
                rows[kind], kind, results[0].get("scenario"), stamp
            )
            files.append(_write_text(out / f"{kind}.md", table))
            report["tables"].append(files[-1])
            files.append(
                _write_text(out / f"{kind}.csv", scenario_report.csv_table(rows[kind], kind))
            )
            report["scenarios"][kind] = {"rows": rows[kind], "stamp": stamp}
        if not _anytime_report(results, kind, out, stamp, methods, files):
            notes.append(f"{kind}-anytime.png skipped (data in {kind}-anytime.csv)")
    report["files"] = files
    report["note"] = f"matplotlib is not installed: {'; '.join(notes)}" if notes else None
    return report


def _paper_report(
    rows: List[dict], curves: List[dict], out: Path, stamp: str, report: dict, files: list
) -> bool:
    """Table 1 and Figure 6 of the domain-incremental results; False when no PNG was drawn."""
    files += [
        _write_text(out / "table1.md", markdown_table(rows, stamp)),
        _write_text(out / "table1.csv", csv_table(rows)),
        _write_text(out / "figure6.csv", curves_csv(curves)),
    ]
    report["tables"].append(files[-3])
    report.update(rows=rows, curves=curves, stamp=stamp)
    png = plot_curves(curves, out / "figure6.png", stamp)
    if png:
        files.append(png)
    return bool(png)


def _anytime_report(results, kind: str, out: Path, stamp: str, methods, files: list) -> bool:
    """The anytime curves of a scenario's online runs, if any; False when no PNG was drawn."""
    from .anytime_plot import anytime_curves, curves_csv as anytime_csv, plot_anytime

    labels = {r["method"]: method_label(r["method"], [r], methods) for r in results}
    curves = anytime_curves(results, labels)
    if not curves:
        return True
    files.append(_write_text(out / f"{kind}-anytime.csv", anytime_csv(curves)))
    png = plot_anytime(curves, out / f"{kind}-anytime.png", f"Anytime accuracy: {kind}", stamp)
    if png:
        files.append(png)
    return bool(png)
