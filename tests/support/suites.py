"""The cross-cutting suites: folders of ``tests/`` whose tests are marked as a whole.

Every other test file mirrors the package (``tests/score/test_recorder.py`` for
``jacquard_cl_gen/score/recorder.py``; tests/README.md). A suite folder's ``conftest.py`` calls
:func:`mark_folder`, so a test file dropped there carries the folder's marker (registered in
pyproject.toml) with nothing else to edit.
"""

from pathlib import Path

import pytest

#: Folder (and marker) name -> what belongs there; the layout test and tests/README.md use this.
SUITES = {
    "e2e": "end to end: the CLI in subprocesses under limits, builds of their own, signals, training",
    "hostile": "hostile-input campaigns through the real CLI: links, special files, shared files",
    "integration": "across packages: every door gives the same number, new methods, real samples, Slurm",
    "project": "the repository as a whole: import graph, test layout, public API, docs examples, wheel",
}


def mark_folder(items, folder: Path) -> None:
    """Give every collected test under ``folder`` the marker named after the folder."""
    folder = folder.resolve()
    marker = getattr(pytest.mark, folder.name)
    for item in items:
        if folder in item.path.resolve().parents:
            item.add_marker(marker)
