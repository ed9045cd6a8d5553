"""Test-suite configuration: expensive shared fixtures kept on one worker, longest work first,
and the ``slow`` marker.

pyproject.toml runs the suite on every core (pytest-xdist, ``-n auto --dist loadgroup
--no-loadscope-reorder``): tests are handed out one by one, except that the tests sharing a module
fixture (the LibreOffice parity cases above all) form one group that runs on one worker, so the
fixture is built once. The longest groups and files are handed out first (in the order below:
``--no-loadscope-reorder`` keeps it; xdist would otherwise put the groups with the most tests
first), so that the short tests fill in around them instead of a long one starting last and
running alone. numba's kernels are compiled once, by a child of the controller, before any worker
needs them (:func:`pytest_configure`), not once per worker.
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


# -- numba's kernels compiled once, before the workers need them --------------------------------
WARM_KERNELS = r"""
import numpy as np
from xlsim.physics import battery as bat
from xlsim.runs.batch import summaries
from xlsim.runs.simulate import default_data
for mode in ("cd", "cs"):
    summaries({"mass_kg": [1500.0, 1600.0]}, "udds", mode=mode, jit=True)
bat.simulate_battery(np.ones(5), default_data().battery, 363.0, 60.0, 0.95, 0.1, compiled=True)
from xlsim.core.cycles import load_cycle
from xlsim.core.params import Parameters
from xlsim.runs import fused
fused.summary_run(Parameters(), load_cycle("udds").speed_mps, None, default_data())
"""
"""Compiles the fused loops (the batch's and the single run's) and the compiled battery (about
10 s of CPU) into numba's cache
(``cache=True``: ``__pycache__`` beside the sources, shared by every process of the suite)."""
WARM_LOCK_ENV = "XLSIM_TEST_KERNEL_LOCK"
"""The lock file held while :data:`WARM_KERNELS` runs (set for the workers)."""


JIT_ON_IGNORED = None
"""The value of ``XLSIM_JIT`` taken out of the environment when it asked for the compiled path
(see :func:`pytest_configure`), shown in the report header."""


def _single_runs_on_their_default_path():
    """``XLSIM_JIT=1`` in the environment would switch every single run of the suite to the
    compiled path, and the tests of the numpy path that compare bit for bit (one gear against a
    never-chosen second gear, the CLI's silent stderr, ...) would then test something else. The
    suite tests both paths explicitly (tests/test_jit.py, tests/test_fused.py: equal to 1e-12),
    so the variable is taken out; ``XLSIM_JIT=0`` (numba absent or off) stays meaningful."""
    import os

    global JIT_ON_IGNORED
    if os.environ.get("XLSIM_JIT", "").strip() == "1":
        JIT_ON_IGNORED = os.environ.pop("XLSIM_JIT")


def pytest_report_header(config):
    if JIT_ON_IGNORED is not None:
        return ("XLSIM_JIT=1 in the environment ignored: single runs take their default path; "
                "the compiled path is tested explicitly (tests/test_jit.py, tests/test_fused.py)")
    return None


def pytest_configure(config):
    """With pytest-xdist, each worker would compile numba's kernels for itself when its first
    batch test runs (from a fresh clone the cache is empty; each compiles about 6 s of CPU).
    Instead the controller compiles them once, in a child process started before the workers
    (while they start and collect, then run the LibreOffice fixtures handed out first), holding
    an exclusive lock on a file until it exits; a worker's first kernel waits for that lock,
    then loads the kernels from numba's cache. Nothing changes what is compiled or run."""
    import os

    _single_runs_on_their_default_path()

    if hasattr(config, "workerinput"):  # a worker: wait for the controller's compile
        path = os.environ.get(WARM_LOCK_ENV)
        if path:
            _wait_for_kernels(path)
        return
    if not getattr(config.option, "numprocesses", None) or getattr(config.option, "dist",
                                                                    "no") == "no":
        return
    import importlib.util

    if (importlib.util.find_spec("numba") is None
            or os.environ.get("XLSIM_JIT", "").strip() == "0"):
        return
    import fcntl
    import subprocess
    import sys
    import tempfile

    fd, path = tempfile.mkstemp(prefix="xlsim-kernels-", suffix=".lock")
    fcntl.flock(fd, fcntl.LOCK_EX)  # held by the child (the same open file) until it exits
    child = None
    try:
        child = subprocess.Popen([sys.executable, "-c", WARM_KERNELS], pass_fds=(fd,),
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
    os.environ[WARM_LOCK_ENV] = path

    def cleanup():
        if child is not None:
            child.wait()  # long done (the workers waited for it)
        if os.path.exists(path):
            os.unlink(path)

    config.add_cleanup(cleanup)


def _wait_for_kernels(path):
    """``xlsim.runs.jit._compile`` (the first step of every kernel) first waits until the
    controller's compile has ended (the lock released), once."""
    from xlsim.runs import jit

    first = jit._compile

    def after_the_warm_compile():
        import fcntl

        jit._compile = first
        try:
            with open(path) as fh:
                fcntl.flock(fh, fcntl.LOCK_SH)
        except OSError:
            pass  # no lock file: compile here
        return first()

    jit._compile = after_the_warm_compile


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
