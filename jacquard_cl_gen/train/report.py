"""Table 1 and Figure 6 with the reference trainer's methods known by name. Torch-free.

The report itself is :mod:`jacquard_cl_gen.score.report` (it serves every producer's result
file, so it lives beside it); its functions take the methods the table knows as an argument.
Here they are bound to this trainer's :data:`~jacquard_cl_gen.train.catalogue.CATALOGUE`: the
paper's labels (``Fine-tuning``, ``Memory Replay``) and sections, in the paper's order, as
``jcl-gen report`` prints them. This was the report's own module until 0.2.0, so
``from jacquard_cl_gen.train.report import make_report`` keeps working as it did.
"""

from __future__ import annotations

from typing import List, Sequence

from ..score import report as _report
from ..score.report import (  # noqa: F401  (the report's other names, as this module had them)
    COLUMNS,
    SECTION_TITLES,
    SECTIONS,
    SEED_FOLDER,
    csv_table,
    markdown_table,
    read_report_results,
)
from .catalogue import CATALOGUE


def method_label(method: str, results: Sequence[dict] = ()) -> str:
    """:func:`jacquard_cl_gen.score.report.method_label` with the catalogue's methods."""
    return _report.method_label(method, results, CATALOGUE)


def table_rows(results: List[dict]) -> List[dict]:
    """:func:`jacquard_cl_gen.score.report.table_rows` with the catalogue's methods."""
    return _report.table_rows(results, CATALOGUE)


def validation_curves(results: List[dict], metric: str = "one_grasp") -> List[dict]:
    """:func:`jacquard_cl_gen.score.report.validation_curves` with the catalogue's methods."""
    return _report.validation_curves(results, metric, CATALOGUE)


def make_report(paths, out_dir, *, mix_builds: bool = False) -> dict:
    """:func:`jacquard_cl_gen.score.report.make_report` with the catalogue's methods: writes
    ``table1.md``, ``table1.csv``, ``figure6.csv`` and ``figure6.png`` (if matplotlib) into
    ``out_dir`` from the result files under ``paths``."""
    return _report.make_report(paths, out_dir, mix_builds=mix_builds, methods=CATALOGUE)
