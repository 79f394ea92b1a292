"""Anytime curves of online runs (``RunResult.anytime``): accuracy over the tasks seen vs
training samples, one curve per run, task boundaries marked, A_AUC in the legend; drawn to a PNG
(matplotlib optional) and written as CSV. Torch-free."""

import csv
import io
from pathlib import Path
from typing import List, Optional, Sequence

import numpy as np

from . import cl_metrics
from .figure6 import LEGEND_LABEL, save_figure

METRIC = "one_grasp"


def anytime_curves(results: Sequence[dict], labels: dict) -> List[dict]:
    """One curve per result that carries ``anytime``: ``label`` (``labels[method]``, else the
    method; its order and seed added when the method has several runs), ``samples``,
    ``accuracy`` (% over the tasks seen), ``task`` per point, ``boundaries`` (samples where a
    task ends), ``auc`` (A_AUC in %, None where undefined), ``quick``."""
    online = [r for r in results if r.get("anytime")]
    counts: dict = {}
    for r in online:
        counts[r["method"]] = counts.get(r["method"], 0) + 1
    curves = []
    for r in online:
        samples, accuracy = cl_metrics.anytime_curve(r["anytime"], METRIC)
        tasks = [p["task"] for p in r["anytime"]["points"]]
        label = str(labels.get(r["method"], r["method"]))
        label = label if len(label) <= LEGEND_LABEL else label[: LEGEND_LABEL - 1] + "…"
        if counts[r["method"]] > 1:
            seed = (r.get("config") or {}).get("seed")
            label += f" (order {r['order']}" + ("" if seed is None else f", seed {seed}") + ")"
        ends = [int(samples[k]) for k in range(len(tasks) - 1) if tasks[k + 1] != tasks[k]]
        auc = None
        if samples[-1] > 0 and not np.isnan(accuracy).any():
            auc = 100.0 * cl_metrics.anytime_auc(samples, accuracy)
        curves.append(
            {
                "method": r["method"],
                "label": label,
                "order": r["order"],
                "samples": samples.tolist(),
                "accuracy": (100.0 * accuracy).tolist(),
                "task": tasks,
                "boundaries": ends,
                "auc": auc,
                "quick": bool(r.get("quick")),
            }
        )
    return curves


def curves_csv(curves: List[dict]) -> str:
    """The curves as CSV: method, label, order, samples, task, accuracy (%, empty = undefined)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["method", "label", "order", "samples", "task", "accuracy"])
    for c in curves:
        for n, t, a in zip(c["samples"], c["task"], c["accuracy"]):
            writer.writerow(
                [c["method"], c["label"], c["order"], n, t, "" if np.isnan(a) else f"{a:.4f}"]
            )
    return buffer.getvalue()


def plot_anytime(curves: List[dict], path, title: str, stamp: Optional[str] = None):
    """Draw the curves to ``path`` (PNG); None when matplotlib is not installed. Texts are drawn
    as they are (no mathtext: labels come from shared files)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    path = Path(path)
    with plt.rc_context({"text.parse_math": False}):
        fig, ax = plt.subplots(figsize=(7.5, 5), dpi=120, layout="constrained")
        try:
            for rank, c in enumerate(curves):
                auc = "A_AUC n/a" if c["auc"] is None else f"A_AUC {c['auc']:.1f} %"
                (line,) = ax.plot(
                    c["samples"],
                    c["accuracy"],
                    marker=".",
                    linewidth=1.3,
                    label=f"{c['label']} ({auc})",
                )
                for end in c["boundaries"] if rank == 0 else ():
                    ax.axvline(end, color="0.6", linestyle=":", linewidth=0.9)
            ax.set_xlabel("training samples seen (dotted lines: task boundaries)")
            ax.set_ylabel("1-GA over the tasks seen so far (%)")
            ax.set_ylim(-3, 103)
            ax.grid(alpha=0.3)
            if curves:
                ax.legend(fontsize=7)
            ax.set_title(title, fontsize=11)
            save_figure(fig, path, curves, stamp)
        finally:
            plt.close(fig)
    return path
