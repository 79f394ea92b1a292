"""Every test in this folder carries the ``e2e`` marker (tests/support/suites.py), so that
``python -m pytest -q -m "not docs and not e2e"`` is the fast unit loop."""

from pathlib import Path

import pytest

from tests.support.suites import mark_folder


@pytest.hookimpl(tryfirst=True)  # before pytest's -m deselects by marker
def pytest_collection_modifyitems(items):
    mark_folder(items, Path(__file__).parent)
