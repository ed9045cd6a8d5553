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
