"""The command line imports what a command needs when it runs (issue 16; cli.py's import rule).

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
import contextlib, io, json, sys
from xlsim.cli import main
out, err = io.StringIO(), io.StringIO()
with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
    try:
        rc = main(sys.argv[1:])
    except SystemExit as exc:
        rc = exc.code
heavy = %r
print(json.dumps({"rc": rc, "out": out.getvalue(), "err": err.getvalue(),
                  "loaded": sorted(m for m in heavy if m in sys.modules)}))
""" % (HEAVY,)


def _loaded(*argv, env_extra=None):
    env = dict(os.environ, PYTHONPATH=str(SRC))
    env.pop("XLSIM_JIT", None)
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
    from xlsim.cycles import BUNDLED_CYCLES, load_cycle

    assert [r["name"] for r in rows] == list(BUNDLED_CYCLES)
    udds = load_cycle("udds")
    assert rows[0]["duration_s"] == udds.duration_s
    assert rows[0]["distance_km"] == udds.distance_km


def test_run_json_imports_numpy_only():
    res = _loaded("run", "--cycle", "udds", "--json")
    assert res["rc"] == 0 and json.loads(res["out"])["cycle"] == "udds"
    assert res["loaded"] == ["numpy"]
    assert res["err"] == ""


def test_importtime_of_run_has_no_heavy_module():
    env = dict(os.environ, PYTHONPATH=str(SRC))
    env.pop("XLSIM_JIT", None)
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "xlsim", "run", "--cycle",
                           "udds", "--json"], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0
    imported = {line.split("|")[-1].strip() for line in proc.stderr.splitlines()
                if line.startswith("import time:")}
    assert "numpy" in imported and "xlsim.simulate" in imported
    assert not imported & (set(HEAVY) - {"numpy"})
    assert not {"xlsim.analysis.erv", "xlsim.analysis.sweep", "xlsim.workbook.audit",
                "xlsim.batch", "pandas"} & imported


def test_run_says_when_the_compiled_path_is_in_use():
    pytest.importorskip("numba")
    on = _loaded("run", "--cycle", "udds", "--json", env_extra={"XLSIM_JIT": "1"})
    assert "compiled battery path in use" in on["err"]
    assert "numba" in on["loaded"]
    assert json.loads(on["out"])["cycle"] == "udds"  # stdout stays one JSON object
    table = _loaded("run", "--cycle", "udds", env_extra={"XLSIM_JIT": "1"})
    assert table["out"].rstrip().splitlines()[-1].startswith("compiled battery path in use")
    off = _loaded("run", "--cycle", "udds")
    assert "compiled" not in off["out"] + off["err"]


def test_a_command_alone_parses_as_in_the_full_parser():
    """main() builds only the subparser of the command it runs: each is the full parser's."""
    import argparse

    from xlsim.cli import build_parser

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
