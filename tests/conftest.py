"""Test-suite configuration: expensive shared fixtures kept on one worker, longest work first,
and the ``slow`` marker.

pyproject.toml runs the suite on every core (pytest-xdist, ``-n auto --dist loadgroup
--no-loadscope-reorder``): tests are handed out one by one, except that the tests sharing a module
fixture (the LibreOffice parity cases above all) form one group that runs on one worker, so the
fixture is built once. The longest groups and files are handed out first (in the order below:
``--no-loadscope-reorder`` keeps it; xdist would otherwise put the groups with the most tests
first), so that the short tests fill in around them instead of a long one starting last and
running alone.
"""

from __future__ import annotations

from pathlib import Path

import pytest

SHARED_SCOPES = ("module", "package", "session")
"""Fixtures of these scopes are built once per worker: the tests of a file that use one of its
module fixtures (workbooks written, LibreOffice runs: seconds to minutes) are a group
(``xdist_group``), run by one worker, so each is built once."""

LONGEST_FIRST = ("test_icv_workbook.py", "test_live_sheet.py", "test_workbook.py",
                 "test_reliability.py", "test_fuzz.py", "test_uno.py", "test_package.py",
                 "test_excel.py", "test_readme_commands.py", "test_bounds.py",
                 "test_dask_failures.py", "test_audit_speed.py")
"""Test files by their duration, longest first (CPU time measured on the 2-core machine, December
2026; test_dask_failures waits on its clusters more than it computes); the others follow in their
usual order."""


LONGEST_GROUPS_FIRST = ("test_live_sheet:live", "test_icv_workbook:icv_cases",
                        "test_workbook:lo_cases")
"""The longest groups, longest first (the LibreOffice parity cases: about 95, 55-80 and 50 s of
wall time in the full suite, LibreOffice's included): handed out first, one to each worker, the
third to whichever is free first."""


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(session, config, items):
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        defs = getattr(info, "name2fixturedefs", {}) or {}
        for name in getattr(item, "fixturenames", ()):
            fixture = defs.get(name)
            if (fixture and fixture[-1].scope in SHARED_SCOPES and item.module is not None
                    and getattr(fixture[-1].func, "__module__", None) == item.module.__name__):
                item.add_marker(pytest.mark.xdist_group(f"{Path(str(item.fspath)).stem}:{name}"))
                break
    rank = {name: k for k, name in enumerate(LONGEST_FIRST)}
    first = {name: k for k, name in enumerate(LONGEST_GROUPS_FIRST)}

    def order(item):
        mark = item.get_closest_marker("xdist_group")
        group = mark.args[0] if mark else None
        return (first.get(group, len(first)), rank.get(Path(str(item.fspath)).name, len(rank)),
                0 if mark else 1)
    items.sort(key=order)


SLOW_ENV = "XLSIM_SLOW"
"""``XLSIM_SLOW=1`` runs the tests marked ``slow`` too (they are skipped by default)."""


def pytest_runtest_setup(item):
    import os

    if item.get_closest_marker("slow") and os.environ.get(SLOW_ENV, "") in ("", "0"):
        pytest.skip(f"slow (about a minute): run with {SLOW_ENV}=1")


def slow_beside_libreoffice(test):
    """Mark a formulas-package parity test ``slow`` when LibreOffice is installed: the
    ``formulas`` package is the second evaluator for machines without LibreOffice, whose
    parity cases check the same formulas cell by cell in seconds."""
    from xlsim.workbook.recalc import find_soffice

    return pytest.mark.slow(test) if find_soffice() is not None else test
