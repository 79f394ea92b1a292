"""Figure 6 of the paper: the validation curves of :func:`.report.validation_curves` drawn to a
PNG (matplotlib optional) and written as CSV. Torch-free."""

import csv
import io
from pathlib import Path
from typing import List, Optional

import numpy as np

from .results import atomic_write

_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*", "h")


def _y_range(curves: List[dict]) -> tuple:
    """A y-range that shows every point, at least 10 points of % tall, within [0, 100]."""
    values = np.asarray([v for c in curves for v in c["mean"]], dtype=np.float64)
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


def plot_curves(curves: List[dict], path, stamp: Optional[str] = None) -> Optional[Path]:
    """Draw Figure 6 to ``path`` (PNG); None when matplotlib is not installed.

    ``curves`` are :func:`.report.validation_curves`'s. Overlapping curves stay apart: each
    has its own marker and a small sideways offset. The title says "mean ± std over N runs"
    (and a band shows the std) only when some curve has N > 1 runs (orders × seeds); a
    ``--quick`` run adds a red SMOKE TEST line above it; the legend names a curve's build
    when the figure holds several; ``stamp`` (the provenance) is written under the axes.
    Every text is drawn as it is: a ``$`` in a label is a dollar sign, not mathtext.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    path = Path(path)
    with plt.rc_context({"text.parse_math": False}):  # labels come from shared files
        fig, ax = plt.subplots(figsize=(7.5, 5), dpi=120, layout="constrained")
        try:
            _draw(ax, curves)
            ax.set_title(f"Validation accuracy after each task ({_spread(curves)})", fontsize=11)
            save_figure(fig, path, curves, stamp)
        finally:
            plt.close(fig)
    return path


def save_figure(fig, path: Path, curves: List[dict], stamp: Optional[str]) -> None:
    """Write ``fig`` as a PNG to ``path`` (a temporary name, then renamed), with a red
    smoke-test banner where any curve comes from ``--quick`` runs (it must not pass for a
    result when the PNG travels alone) and ``stamp`` (the build and code versions) below."""
    if any(c["quick"] for c in curves):
        fig.suptitle(
            "SMOKE TEST (--quick runs): not benchmark results",
            color="red",
            fontsize=10,
            fontweight="bold",
        )
    if stamp:
        fig.supxlabel(stamp, fontsize=6.5, color="0.3")
    atomic_write(
        path,
        lambda tmp: fig.savefig(tmp, format="png", metadata={"Software": None}),
        "figure",
    )


def _draw(ax, curves: List[dict]) -> None:
    """The curves, their std bands, the axes and the legend."""
    n_tasks = max((len(c["mean"]) for c in curves), default=1)
    drawn = [c for c in curves if len(c["mean"]) > 1]
    several_builds = len({c["build"] for c in curves}) > 1
    for curve in curves:
        label = _label(curve, several_builds)
        if len(curve["mean"]) == 1:  # offline: one joint stage, drawn as a reference line
            ax.axhline(curve["mean"][0], color="black", linestyle=":", label=label)
            continue
        rank = next(i for i, c in enumerate(drawn) if c is curve)
        x = np.arange(1, len(curve["mean"]) + 1) + 0.05 * (rank - (len(drawn) - 1) / 2)
        (line,) = ax.plot(
            x,
            curve["mean"],
            "--" if curve["memory"] else "-",
            marker=_MARKERS[rank % len(_MARKERS)],
            markersize=5,
            linewidth=1.4,
            alpha=0.85,
            label=label,
        )
        if curve["runs"] > 1:
            mean, std = np.asarray(curve["mean"]), np.asarray(curve["std"])
            ax.fill_between(x, mean - std, mean + std, color=line.get_color(), alpha=0.12)
    low, high = _y_range(curves)
    margin = 0.03 * (high - low)  # points at 0 % or 100 % stay off the axes' frame
    ax.set_ylim(low - margin, high + margin)
    ax.set_xlabel("task (position in the training order)")
    ax.set_ylabel("validation 1-GA of the current task (%)")
    ax.set_xticks(np.arange(1, n_tasks + 1))
    ax.grid(alpha=0.3)
    if curves:
        ax.legend(fontsize=7, ncol=2)


def _spread(curves: List[dict]) -> str:
    """``mean ± std over 4 runs`` (``2-4 runs`` when curves differ), ``one run`` when none has more."""
    runs = sorted({c["runs"] for c in curves}) or [1]
    if runs[-1] == 1:
        return "one run"
    many = f"{runs[0]}" if len(runs) == 1 else f"{runs[0]}-{runs[-1]}"
    return f"mean ± std over {many} runs, orders × seeds"


#: Characters of a method's label in the legend (the table and the CSV have it whole).
LEGEND_LABEL = 40


def _label(curve: dict, several_builds: bool) -> str:
    """The legend entry: the method's label (cut to :data:`LEGEND_LABEL` characters), its build
    when the figure has several, N, --quick."""
    label = curve["label"]
    name = label if len(label) <= LEGEND_LABEL else label[: LEGEND_LABEL - 1] + "…"
    name += f" [{curve['build']}]" if several_builds else ""
    runs = f" ({curve['runs']} runs)" if curve["runs"] > 1 else ""
    return name + runs + (" (--quick)" if curve["quick"] else "")


def curves_csv(curves: List[dict]) -> str:
    """Figure 6 data as CSV: method, label, build, quick, task position (1-based), mean and std
    in %, runs (N)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["method", "label", "build", "quick", "task", "mean", "std", "runs"])
    for c in curves:
        for i, (m, s) in enumerate(zip(c["mean"], c["std"])):
            writer.writerow(
                [
                    c["method"],
                    c["label"],
                    c["build"],
                    int(c["quick"]),
                    i + 1,
                    "" if not np.isfinite(m) else f"{m:.4f}",
                    "" if not np.isfinite(s) else f"{s:.4f}",
                    c["runs"],
                ]
            )
    return buffer.getvalue()
