"""Every test in this folder carries the ``project`` marker (tests/support/suites.py)."""

from pathlib import Path

import pytest

from tests.support.suites import mark_folder


@pytest.hookimpl(tryfirst=True)  # before pytest's -m deselects by marker
def pytest_collection_modifyitems(items):
    mark_folder(items, Path(__file__).parent)
