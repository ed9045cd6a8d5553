"""Test-suite configuration: the longest files run first.

pyproject.toml runs the suite on every core (pytest-xdist, ``-n auto --dist loadfile``: each file
on one worker, so its module fixtures, the LibreOffice parity cases above all, are built once).
The files are handed out in collection order; putting the longest first lets the short ones fill
in around them, instead of a long file starting last and running alone.
"""

from __future__ import annotations

from pathlib import Path

LONGEST_FIRST = ("test_workbook.py", "test_icv_workbook.py", "test_reliability.py",
                 "test_fuzz.py", "test_dask_failures.py", "test_bounds.py", "test_batch.py",
                 "test_recalc.py", "test_audit.py")
"""Test files by their duration, longest first (measured on a 2-core machine); the others follow
in their usual order."""


def pytest_collection_modifyitems(session, config, items):
    rank = {name: k for k, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(Path(str(item.fspath)).name, len(rank)))


SLOW_ENV = "XLSIM_SLOW"
"""``XLSIM_SLOW=1`` runs the tests marked ``slow`` too (they are skipped by default)."""


def pytest_runtest_setup(item):
    import os

    import pytest

    if item.get_closest_marker("slow") and os.environ.get(SLOW_ENV, "") in ("", "0"):
        pytest.skip(f"slow (about a minute): run with {SLOW_ENV}=1")


def slow_beside_libreoffice(test):
    """Mark a formulas-package parity test ``slow`` when LibreOffice is installed: the
    ``formulas`` package is the second evaluator for machines without LibreOffice, whose
    parity cases check the same formulas cell by cell in seconds."""
    import pytest

    from xlsim.workbook.recalc import find_soffice

    return pytest.mark.slow(test) if find_soffice() is not None else test
