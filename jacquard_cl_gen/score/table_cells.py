"""The cells of the report's tables (Table 1 and the tables per scenario): values in % as
mean ± population std over a row's runs, the N column, text made safe for a markdown cell.
Torch-free."""

from typing import Optional, Sequence

import numpy as np


def mean_std(values: Sequence[Optional[float]]):
    """Mean and population std (ddof = 0) in %, None when any value is undefined."""
    if not values or any(v is None for v in values):
        return None, None
    a = 100.0 * np.asarray(values, dtype=np.float64)
    return float(a.mean()), float(a.std())


def cell(pair, runs: int) -> str:
    mean, std = pair
    if mean is None:
        return ""
    # one run has no spread to report (the paper's offline row has none either)
    return f"{mean:.1f}" if runs == 1 else f"{mean:.1f} ± {std:.1f}"


def count_cell(row: dict) -> str:
    """``4 (2 × 2)``: N runs over orders × seeds, saying how many of that grid are missing."""
    grid = len(row["orders"]) * len(row["seeds"])
    missing = "" if grid == row["runs"] else f", {grid - row['runs']} missing"
    return f"{row['runs']} ({len(row['orders'])} × {len(row['seeds'])}{missing})"


def markdown_text(text: str) -> str:
    """A file's text in a table cell: a ``|`` would end the cell."""
    return text.replace("|", "\\|")
