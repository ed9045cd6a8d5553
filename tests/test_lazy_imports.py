"""The command line imports what a command needs when it runs (issue 16; cli/app.py's import rule).

Each case runs the command in a fresh interpreter and lists the heavy modules it left in
sys.modules."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
HEAVY = ("numpy", "pandas", "matplotlib", "dask", "distributed", "openpyxl", "xlsxwriter", "scipy",
         "numba", "lxml", "formulas", "tqdm")

PROBE = """
import contextlib, io, json, os, sys
from xlsim.cli.app import main
out, err = io.StringIO(), io.StringIO()
with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
    try:
        rc = main(sys.argv[1:])
    except SystemExit as exc:
        rc = exc.code
heavy = %r
print(json.dumps({"rc": rc, "out": out.getvalue(), "err": err.getvalue(),
                  "loaded": sorted(m for m in heavy if m in sys.modules),
                  "modules": sorted(sys.modules),
                  "xlsim": sorted(m for m in sys.modules if m.startswith("xlsim")),
                  "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS")}))
""" % (HEAVY,)


def _loaded(*argv, env_extra=None):
    env = dict(os.environ, PYTHONPATH=str(SRC))
    env.pop("XLSIM_JIT", None)
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        env.pop(name, None)
    env.update(env_extra or {})
    proc = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("argv", [["--help"], ["params"], ["params", "--json"], ["cycles"],
                                  ["cycles", "--json"], ["run", "--help"], ["erv", "--help"],
                                  ["audit", "--help"], ["batch", "--help"], ["sweep", "--help"]])
def test_listing_and_help_import_nothing_heavy(argv):
    res = _loaded(*argv)
    assert res["rc"] == 0
    assert res["loaded"] == [], f"xlsim {' '.join(argv)} imported {res['loaded']}"


def test_cycles_lists_every_bundled_cycle_without_numpy():
    res = _loaded("cycles", "--json")
    rows = json.loads(res["out"])
    from xlsim.core.cycles import BUNDLED_CYCLES, load_cycle

    assert [r["name"] for r in rows] == list(BUNDLED_CYCLES)
    udds = load_cycle("udds")
    assert rows[0]["duration_s"] == udds.duration_s
    assert rows[0]["distance_km"] == udds.distance_km


def test_run_json_imports_numpy_only():
    res = _loaded("run", "--cycle", "udds", "--json")
    assert res["rc"] == 0 and json.loads(res["out"])["cycle"] == "udds"
    assert res["loaded"] == ["numpy"]
    assert res["err"] == ""


def test_run_json_imports_no_other_command_module():
    """The parser of ``run`` is cli/app.py's own: no command module is imported to build it, and
    neither the analyses, the workbook layer nor the batch engine to run it."""
    res = _loaded("run", "--cycle", "udds", "--json")
    assert res["rc"] == 0
    assert not {"xlsim.cli.workbook", "xlsim.cli.analysis", "xlsim.cli.batch",
                "xlsim.cli.icv", "xlsim.workbook", "xlsim.analysis", "xlsim.runs.batch",
                "xlsim.icv"} & set(res["xlsim"])


@pytest.mark.parametrize("argv", [["erv", "--decompose"], ["erv", "--json"],
                                  ["erv", "--decompose", "--modes", "cd", "--cycles",
                                   "udds,us_combined"]])
def test_erv_terminal_and_json_import_no_pandas(argv):
    res = _loaded(*argv)
    assert res["rc"] == 0, res["err"]
    assert res["loaded"] == ["numpy"], f"xlsim {' '.join(argv)} imported {res['loaded']}"
    assert "xlsim.cli.batch" not in res["xlsim"]  # the parser stops at erv's module


def test_erv_tables_without_pandas_are_the_dataframes_tables():
    """The pandas-free terminal output of ``erv --decompose`` prints exactly the DataFrames of
    the public API (``xlsim.analysis.erv``) formatted by ``format_table``; its JSON holds their
    records."""
    pytest.importorskip("pandas")
    from xlsim.analysis.erv import erv, records, table1, table2
    from xlsim.analysis.output import format_table

    cycles = "udds,hwfet,us_combined,us06"
    res = _loaded("erv", "--decompose", "--cycles", cycles)
    a = erv("compact", cycles=cycles.split(","))
    for frame in (a.vehicle[["quantity", "value", "unit"]], table1(a.rows), table2(a.rows)):
        assert format_table(frame) in res["out"]
    assert len(table2(a.rows)) == 2 * 2 * 4  # modes x resizing x cycles
    as_json = json.loads(_loaded("erv", "--json", "-", "--cycles", cycles)["out"])
    assert as_json["rows"] == records(a.rows)
    assert as_json["vehicle"] == records(a.vehicle)


def test_cli_runs_blas_on_one_thread_unless_told_otherwise():
    """xlsim's commands start numpy with one BLAS thread (docs/performance.md) unless the user
    set OPENBLAS_NUM_THREADS or OMP_NUM_THREADS; a process that imported numpy before is left
    alone (the setting could no longer take effect)."""
    assert _loaded("run", "--json")["blas_threads"] == "1"
    assert _loaded("run", "--json", env_extra={"OPENBLAS_NUM_THREADS": "2"})["blas_threads"] == "2"
    assert _loaded("run", "--json", env_extra={"OMP_NUM_THREADS": "2"})["blas_threads"] is None
    env = dict(os.environ, PYTHONPATH=str(SRC))
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        env.pop(name, None)
    code = ("import numpy, os, contextlib, io; from xlsim.cli.app import main\n"
            "with contextlib.redirect_stdout(io.StringIO()): main(['run', '--json'])\n"
            "print(os.environ.get('OPENBLAS_NUM_THREADS'))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=120)
    assert proc.stdout.strip() == "None", proc.stderr


def test_importtime_of_run_has_no_heavy_module():
    env = dict(os.environ, PYTHONPATH=str(SRC))
    env.pop("XLSIM_JIT", None)
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "xlsim", "run", "--cycle",
                           "udds", "--json"], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0
    imported = {line.split("|")[-1].strip() for line in proc.stderr.splitlines()
                if line.startswith("import time:")}
    assert "numpy" in imported and "xlsim.runs.simulate" in imported
    assert not imported & (set(HEAVY) - {"numpy"})
    assert not {"xlsim.analysis.erv", "xlsim.analysis.sweep", "xlsim.workbook.audit",
                "xlsim.runs.batch", "pandas"} & imported


def test_run_says_when_the_compiled_path_is_in_use():
    pytest.importorskip("numba")
    on = _loaded("run", "--cycle", "udds", "--json", env_extra={"XLSIM_JIT": "1"})
    assert "compiled path in use" in on["err"]
    assert "numba" in on["loaded"]
    assert json.loads(on["out"])["cycle"] == "udds"  # stdout stays one JSON object
    table = _loaded("run", "--cycle", "udds", env_extra={"XLSIM_JIT": "1"})
    assert table["out"].rstrip().splitlines()[-1].startswith("compiled path in use")
    off = _loaded("run", "--cycle", "udds")
    assert "compiled" not in off["out"] + off["err"]


def test_a_command_alone_parses_as_in_the_full_parser():
    """main() builds only the subparser of the command it runs: each is the full parser's."""
    import argparse

    from xlsim.cli.app import build_parser

    def commands(parser):
        return next(a for a in parser._actions
                    if isinstance(a, argparse._SubParsersAction)).choices

    full = commands(build_parser())
    assert {"run", "cycles", "params", "resize", "new", "compute", "audit", "erv", "sweep",
            "batch"} <= set(full)
    for name, sub in full.items():
        alone = commands(build_parser(name))
        assert list(alone) == [name]
        assert alone[name].format_help() == sub.format_help()
        assert alone[name].get_default("func") is sub.get_default("func")
    assert set(commands(build_parser("no-such-command"))) == set(full)


def test_run_json_imports_no_module_it_does_not_use():
    """``run --json`` asks argparse for the terminal's width only when a help text is formatted
    (shutil imports bz2, lzma and fnmatch), and imports csv and array only for a CSV of the
    user's; its records are defined without generated code (xlsim.core.records: no dataclass exec
    for the parameter table, the maps, the 0-60 run, ...)."""
    res = _loaded("run", "--cycle", "udds", "--json")
    assert res["rc"] == 0
    assert not {"shutil", "bz2", "lzma", "fnmatch", "csv", "array"} & set(res["modules"])
    assert "xlsim.core.records" in res["xlsim"]


def test_help_formatter_asks_the_width_as_argparse_does(monkeypatch):
    """The formatters of xlsim's parsers (cli._Parser) get the width and help position that
    argparse's own get from the terminal, and format every command's help as argparse's own
    parser class does."""
    import argparse

    from xlsim.cli import app as cli

    for columns in ("30", "57", "80", "132", "300"):
        monkeypatch.setenv("COLUMNS", columns)
        for kind in (argparse.HelpFormatter, argparse.RawDescriptionHelpFormatter):
            ours = cli._Parser(prog="x", formatter_class=kind)._get_formatter()
            theirs = kind(prog="x")
            assert isinstance(ours, kind)
            assert (ours._width, ours._max_help_position) == (
                theirs._width, theirs._max_help_position)
        ours = {n: p.format_help() for n, p in _commands(cli.build_parser()).items()}
        monkeypatch.setattr(cli, "_Parser", argparse.ArgumentParser)
        assert ours == {n: p.format_help() for n, p in _commands(cli.build_parser()).items()}
        monkeypatch.undo()


def _commands(parser):
    import argparse

    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {"": parser, **sub.choices}


def test_audit_imports_neither_openpyxl_nor_xlsxwriter():
    """Before LibreOffice starts and after it ends, the audit imports neither openpyxl (its
    lookup-pair check parses "A1" references itself) nor XlsxWriter (the engine's expected cells
    come from the writer module, which imports XlsxWriter only to write a workbook)."""
    code = """
import sys
from xlsim import powertrain
from xlsim.workbook import audit
from xlsim.workbook import layout as L
from xlsim.workbook.recalc import Difference
book = powertrain.get("bev").workbook()
ci, cf = L.CALC_COL_OF["m_j"], L.CALC_COL_OF["m_fn"]
a, b = L.cell(4, ci), L.cell(4, cf)
d = [Difference(L.CALC, a, 3, 2, "value"), Difference(L.CALC, b, 0.0, 1.0, "value")]
kept = audit.drop_equivalent_lookups(d, {(L.CALC, a): 3, (L.CALC, b): 0.0},
                                     {(L.CALC, a): 2, (L.CALC, b): 1.0})
print(len(kept), sorted(m for m in ("openpyxl", "xlsxwriter") if m in sys.modules))
"""
    env = dict(os.environ, PYTHONPATH=str(SRC))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["0", "[]"]  # (3, 0.0) and (2, 1.0) name the same point
