"""Figure 6 of the paper: the validation curves of :func:`.report.validation_curves` drawn to a
PNG (matplotlib optional) and written as CSV. Torch-free."""

import csv
import io
from pathlib import Path
from typing import Dict, Optional

import numpy as np

from ..score.results import atomic_write

_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*", "h")


def _y_range(curves: Dict[str, dict]) -> tuple:
    """A y-range that shows every point, at least 10 points of % tall, within [0, 100]."""
    values = np.asarray([v for c in curves.values() for v in c["mean"]], dtype=np.float64)
    values = values[np.isfinite(values)]
    if not values.size:
        return 0.0, 100.0
    low, high = float(values.min()), float(values.max())
    pad = max(2.0, 0.08 * (high - low))
    low, high = max(0.0, low - pad), min(100.0, high + pad)
    if high - low < 10.0:  # flat or all-zero curves: a readable band, not ±0.04 %
        middle = min(max((low + high) / 2, 5.0), 95.0)
        low, high = middle - 5.0, middle + 5.0
    return low, high


def plot_curves(curves: Dict[str, dict], path, stamp: Optional[str] = None) -> Optional[Path]:
    """Draw Figure 6 to ``path`` (PNG); None when matplotlib is not installed.

    Overlapping curves stay apart: each method has its own marker and a small sideways
    offset. The title says "mean ± std over N orders" (and a band shows the std) only
    when some method has N > 1 orders; a ``--quick`` run adds a red SMOKE TEST line above
    it; ``stamp`` (the provenance) is written under the axes.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    path = Path(path)
    fig, ax = plt.subplots(figsize=(7.5, 5), dpi=120, layout="constrained")
    n_tasks = max((len(c["mean"]) for c in curves.values()), default=1)
    drawn = [m for m, c in curves.items() if len(c["mean"]) > 1]
    many = max((c["orders"] for c in curves.values()), default=1) > 1
    for method, curve in curves.items():
        label = _label(method, curve)
        if len(curve["mean"]) == 1:  # offline: one joint stage, drawn as a reference line
            ax.axhline(curve["mean"][0], color="black", linestyle=":", label=label)
            continue
        rank = drawn.index(method)
        x = np.arange(1, len(curve["mean"]) + 1) + 0.05 * (rank - (len(drawn) - 1) / 2)
        (line,) = ax.plot(
            x,
            curve["mean"],
            "--" if curve.get("memory") else "-",
            marker=_MARKERS[rank % len(_MARKERS)],
            markersize=5,
            linewidth=1.4,
            alpha=0.85,
            label=label,
        )
        if curve["orders"] > 1:
            mean, std = np.asarray(curve["mean"]), np.asarray(curve["std"])
            ax.fill_between(x, mean - std, mean + std, color=line.get_color(), alpha=0.12)
    low, high = _y_range(curves)
    margin = 0.03 * (high - low)  # points at 0 % or 100 % stay off the axes' frame
    ax.set_ylim(low - margin, high + margin)
    ax.set_xlabel("task (position in the training order)")
    ax.set_ylabel("validation 1-GA of the current task (%)")
    ax.set_xticks(np.arange(1, n_tasks + 1))
    orders = sorted({c["orders"] for c in curves.values()})
    spread = (
        (
            f"mean ± std over {orders[0]} orders"
            if len(orders) == 1
            else f"mean ± std over {orders[0]}-{orders[-1]} orders"
        )
        if many
        else "one order"
    )
    ax.set_title(f"Validation accuracy after each task ({spread})", fontsize=11)
    if any(c.get("quick") for c in curves.values()):
        # a --quick curve must not pass for a result when the PNG travels without its table
        fig.suptitle(
            "SMOKE TEST (--quick runs): not benchmark results",
            color="red",
            fontsize=10,
            fontweight="bold",
        )
    if stamp:
        fig.supxlabel(stamp, fontsize=6.5, color="0.3")
    ax.grid(alpha=0.3)
    if curves:
        ax.legend(fontsize=7, ncol=2)
    try:
        atomic_write(
            path, lambda tmp: fig.savefig(tmp, format="png", metadata={"Software": None}), "figure"
        )
    finally:
        plt.close(fig)
    return path


def _label(method: str, curve: dict) -> str:
    name = curve.get("label") or method
    orders = f" ({curve['orders']} orders)" if curve["orders"] > 1 else ""
    return name + orders + (" (--quick)" if curve.get("quick") else "")


def curves_csv(curves: Dict[str, dict]) -> str:
    """Figure 6 data as CSV: method, task position (1-based), mean and std in %, orders."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["method", "label", "task", "mean", "std", "orders"])
    for method, c in curves.items():
        for i, (m, s) in enumerate(zip(c["mean"], c["std"])):
            writer.writerow(
                [
                    method,
                    c.get("label", method),
                    i + 1,
                    "" if not np.isfinite(m) else f"{m:.4f}",
                    "" if not np.isfinite(s) else f"{s:.4f}",
                    c["orders"],
                ]
            )
    return buffer.getvalue()
