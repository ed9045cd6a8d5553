"""The ``xlsim`` command line: argument parsing and printing only.

Every command turns xlsim's own errors into one line on stderr and exit status 2; nothing a user
types produces a traceback (set XLSIM_DEBUG=1 to see one for an internal error).

The import rule (issue 16; tests/test_lazy_imports.py checks it): registering commands costs
nothing. At module level, this file and every command module (EXTRA_COMMAND_MODULES, each with
``register(subparsers)``) import only the standard library and xlsim modules that import nothing
heavy (errors, params, presets, powertrain, cli.shared, cli.options). numpy, pandas, matplotlib,
dask, openpyxl, XlsxWriter, scipy, numba, lxml and the engine modules (simulate, cycles, tables, analysis.erv, ...) are imported
inside the ``cmd_*`` function that needs them, when the command runs. A new command: add its
parser in ``register`` and put its imports in its function. ``main`` builds only the subparser of
the command it runs (``build_parser(command)``; the parsers of the other commands are absorbed by a
stand-in), so ``register`` must only add parsers and arguments, never read another command's.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from typing import Callable, Iterator

# the helpers every command module shares live in cli.shared (no import circle between command
# modules); their names stay importable from here
from .options import add_powertrain_options, add_vehicle_options, vehicle_from_args
from .shared import (fmt, print_parameters, print_table, warn,  # noqa: F401
                     write_per_second_file)
from ..core.errors import XlsimError

EPILOG = """\
examples:
  xlsim run --cycle udds                         the compact BEV on UDDS, a readable table
  xlsim run --cycle wltc_3b --preset midsize --json
  xlsim run --cycle examples/trip.csv --set mass_kg=1650 --mode cs   a CSV of your own
  xlsim run --cycle udds --per-second seconds.csv   the per-second table (also .parquet, .xlsx)
  xlsim resize --preset compact --set mass_kg=1400
  xlsim resize --powertrain icv --set mass_kg=999 --cycle udds   the engine resized
  xlsim run --powertrain icv --preset compact-icv --json   the combustion car (docs/icv.md)
  xlsim compare --bev compact --icv compact-icv     BEV against ICV (paper Table 3)
  xlsim cycles                                   the bundled driving cycles
  xlsim params                                   every parameter with unit, default and range
  xlsim params --powertrain icv                  the ICV's parameters
  xlsim run --cycle udds --calibration epa2022 --set mass_kg=1800   calibrated to EPA tests
"""


# -- commands -------------------------------------------------------------------------------------
def cmd_run(args) -> int:
    from .. import powertrain

    pt = powertrain.get(getattr(args, "powertrain", "bev"))
    powertrain.refuse_inapplicable(pt, powertrain.given_options(args), "run")
    mode = powertrain.check_mode(pt, getattr(args, "mode", None))
    per_second = getattr(args, "per_second", None)
    if per_second:
        from ..io.export import check_per_second_target

        check_per_second_target(per_second)
    from ..core.cycles import load_cycle

    preset, params, data = vehicle_from_args(args, pt)
    cycle = load_cycle(args.cycle, speed_unit=args.speed_unit)
    result = pt.simulate(params, cycle, data, mode)
    warn(result.warnings)
    if per_second:
        write_per_second_file(result, per_second)
    from ..runs import jit

    compiled = pt.has_battery and jit.in_use() and (
        "compiled path in use (numba, XLSIM_JIT=1; docs/performance.md)")
    if args.json:
        if compiled:
            print(f"xlsim: note: {compiled}", file=sys.stderr)
        print(result.to_json())
        return 0
    print(f"xlsim: {pt.describe_run(preset, params, data, cycle, mode)}")
    print_table(pt.summary_rows(result), ("quantity", "value", "unit", "meaning"))
    if compiled:
        print(compiled)
    return 0


def cmd_cycles(args) -> int:
    from ..io.bundle import read_cycle_index

    rows = read_cycle_index()  # the bundled index: no numpy while the cycle CSVs are unchanged
    if rows is None:
        from ..core.cycles import cycle_table

        rows = cycle_table()
    if args.json:
        print(json.dumps([dict(zip(("name", "duration_s", "distance_km", "max_speed_kmh",
                                    "description"), r)) for r in rows]))
        return 0
    print_table([(n, d, f"{km:.3f}", f"{v:.1f}", desc) for n, d, km, v, desc in rows],
                 ("name", "duration_s", "distance_km", "top_km/h", "cycle"))
    return 0


def cmd_params(args) -> int:
    from .. import powertrain

    return print_parameters(powertrain.get(getattr(args, "powertrain", "bev")).parameter_spec(),
                            args.json)


def cmd_resize(args) -> int:
    from .. import powertrain

    pt = powertrain.of_command(args, "resize")
    mode = powertrain.check_mode(pt, args.mode)
    preset, changed, data = vehicle_from_args(args, pt)
    baseline = preset.parameters(**pt.parse_assignments(args.baseline_sets)).resolve_road_load()
    changed = changed.resolve_road_load()
    if args.target_s is not None and not (math.isfinite(args.target_s) and args.target_s > 0):
        from ..core.errors import ParameterError

        raise ParameterError(f"expected a positive finite time in s, got {args.target_s}",
                             where="--target-s")
    res = pt.resize(changed, data, baseline=None if args.target_s else baseline,
                    target_t_0_60_s=args.target_s)
    out = res.to_dict()
    if args.cycle:
        from ..core.cycles import load_cycle

        cycle = load_cycle(args.cycle)
        key = pt.energy_key(mode)
        for label, p in (("baseline", baseline), ("changed", changed),
                         ("resized", changed.replace(**{pt.scale_name: res.torque_scale}))):
            out[f"{key}_{label}"] = pt.simulate(p, cycle, data, mode).summary[key]
    if args.json:
        from ..analysis.output import json_line

        print(json_line(out))
        return 0
    t_base = "given" if args.target_s else f"baseline {preset.name}"
    print(f"0-60 mph target ({t_base}):   {res.target_t_0_60_s:.4f} s")
    before = ("never reaches 60 mph" if res.t_0_60_before_s is None else
              f"{res.t_0_60_before_s:.4f} s")
    print(f"changed vehicle, {pt.machine} as is:".ljust(31)
          + f"{before}  ({pt.scale_name} {res.torque_scale_before:g})")
    peak_Nm = res.torque_scale * float(pt.machine_map(data).max_torque_Nm.max())
    print(f"resized {pt.scale_name}:".ljust(31) + f"{res.torque_scale:.8f}"
          f"  (peak torque {peak_Nm:.1f} N m)")
    print(f"changed vehicle, resized:      {res.t_0_60_after_s:.4f} s"
          f"  (goal seek tolerance {res.tolerance_s:g} s)")
    if args.cycle:
        for label in ("baseline", "changed", "resized"):
            print(f"{key} on {args.cycle}, {label}: {out[f'{key}_{label}']:.4f}")
    return 0


DEPRECATED_ALIASES = {"run-icv": ("run", "--powertrain", "icv")}
"""Former commands and the command line each now stands for: ``xlsim run-icv ARGS`` is
``xlsim run --powertrain icv ARGS`` (``run-icv --list-params`` is ``params --powertrain
icv``); :func:`main` says so on stderr, in one line, and runs that."""


def expand_alias(argv: list[str]) -> list[str]:
    """``argv`` with a deprecated command (:data:`DEPRECATED_ALIASES`) replaced by what it stands
    for, and a one-line notice on stderr; any other ``argv`` unchanged."""
    if not argv or argv[0] not in DEPRECATED_ALIASES:
        return argv
    rest = argv[1:]
    if "--list-params" in rest:
        new = ["params", "--powertrain", "icv"] + (["--json"] if "--json" in rest else [])
    else:
        new = [*DEPRECATED_ALIASES[argv[0]], *rest]
    print(f"xlsim: note: `xlsim {argv[0]}` is deprecated; it runs `xlsim "
          f"{' '.join(new[:3])}`, use that", file=sys.stderr)
    return new


# -- parser ---------------------------------------------------------------------------------------
class _WidthWhenFormatting:
    """Mixin of argparse's help formatters: the terminal's width is asked for when a help text is
    formatted, not when the formatter is made. argparse makes a formatter for every argument it
    adds, and asking for the width imports shutil (with bz2, lzma and fnmatch): about 2 ms of
    every command's start-up (issue 16). The width and the help texts are argparse's own."""

    def __init__(self, prog, indent_increment=2, max_help_position=24, width=None):
        super().__init__(prog, indent_increment, max_help_position, 0 if width is None else width)
        if width is None:
            self._max_help_position_asked = max_help_position
            del self._width, self._max_help_position

    def __getattr__(self, name):
        if name not in ("_width", "_max_help_position") or (
                "_max_help_position_asked" not in self.__dict__):
            raise AttributeError(name)
        import shutil

        width = shutil.get_terminal_size().columns - 2  # as argparse.HelpFormatter computes it
        self._width = width
        self._max_help_position = min(self._max_help_position_asked,
                                      max(width - 20, self._indent_increment * 2))
        return self.__dict__[name]


_FORMATTERS: dict[type, type] = {}


class _Parser(argparse.ArgumentParser):
    """argparse's parser with the help formatter asked for (HelpFormatter by default) asking for
    the terminal's width only when it formats (:class:`_WidthWhenFormatting`); the subparsers
    of the commands are of this class too (argparse makes them of the parent's class)."""

    def __init__(self, *args, formatter_class=argparse.HelpFormatter, **kwargs):
        if formatter_class not in _FORMATTERS:
            _FORMATTERS[formatter_class] = type(formatter_class.__name__,
                                                (_WidthWhenFormatting, formatter_class), {})
        super().__init__(*args, formatter_class=_FORMATTERS[formatter_class], **kwargs)


class _Ignored:
    """Stands in for the parser of a command that is not being run: absorbs every call."""

    def __call__(self, *args, **kwargs):
        return self

    def __getattr__(self, name):
        return self


class _OnlyCommand:
    """The subparsers action, building only the parser of ``command`` (the others cost their
    share of the start-up otherwise); notes whether ``command`` was among those registered."""

    def __init__(self, sub, command: str):
        object.__setattr__(self, "_sub", sub)
        object.__setattr__(self, "_command", command)
        object.__setattr__(self, "found", False)

    def add_parser(self, name, **kwargs):
        if name == self._command or self._command in kwargs.get("aliases", ()):
            object.__setattr__(self, "found", True)
            return self._sub.add_parser(name, **kwargs)
        return _Ignored()

    def __getattr__(self, name):
        return getattr(self._sub, name)

    def __setattr__(self, name, value):
        setattr(self._sub, name, value)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``xlsim`` parser; with ``command``, only that command's subparser is built (the full
    parser when ``command`` is not a registered command, so that argparse lists them all)."""
    if command is not None:
        try:
            parser, sub = _build_parser(command)
            if sub.found:
                return parser
        except Exception:  # noqa: BLE001 - a register() that needs every parser: build them all
            pass
    return _build_parser(None)[0]


def _build_parser(command: str | None):
    from .. import __version__
    from ..powertrain import names as powertrain_names

    parser = _Parser(
        prog="xlsim",
        description="Powertrain energy model for battery electric vehicles and series plug-in "
                    "hybrids (Geyer & Malen 2020): energy demand per 100 km, 0-60 mph time, motor "
                    "resizing, and the same model as a live Excel workbook.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"xlsim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    if command is not None:
        sub = _OnlyCommand(sub, command)

    p = sub.add_parser("run", help="drive a vehicle through a cycle and print the summary",
                       description="Drive a vehicle through a driving cycle second by second "
                                   "(paper 2.1-2.6) and print the summary.")
    p.add_argument("--cycle", default="udds",
                   help="bundled cycle name (see `xlsim cycles`) or a CSV path with time and speed "
                        "columns (default: udds)")
    p.add_argument("--speed-unit", choices=["m/s", "km/h", "mph"], default=None,
                   help="unit of a CSV's speed column when its header does not name it")
    p.add_argument("--mode", choices=["cd", "cs"], default=None,
                   help="cd: charge depleting, plug electricity (default); cs: charge sustaining "
                        "(series PHEV), fuel; BEV only (an ICV has no mode: refused)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--per-second", metavar="FILE", default=None,
                   help="also write the per-second table (one row per second, headers with the "
                        "paper's symbol and unit, e.g. 'F_T (N)'): .csv, .parquet (needs "
                        "pyarrow) or .xlsx by the suffix; BEV and ICV")
    p.add_argument("--powertrain", choices=powertrain_names(), default="bev",
                   help="bev: battery electric / series PHEV (default); icv: combustion engine "
                        "with gears (presets compact-icv, midsize-icv; a BEV preset means its "
                        "pair; docs/icv.md). An option the powertrain does not take (--mode, "
                        "--motor-map, --generator-map, --battery-table, --calibration for the "
                        "ICV; --engine-map for the BEV) is refused")
    add_vehicle_options(p)
    p.add_argument("--engine-map", metavar="CSV", default=None,
                   help="ICV only: engine efficiency map CSV (torque_Nm rows x speed_rpm "
                        "columns); full-load curve in <stem>_max_torque.csv")
    p.set_defaults(func=cmd_run)

    # listed in `xlsim --help` only: main() turns `run-icv ARGS` into `run --powertrain icv ARGS`
    sub.add_parser("run-icv", help="deprecated: the same as run --powertrain icv",
                   add_help=False)

    p = sub.add_parser("cycles", help="list the bundled driving cycles")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_cycles)

    p = sub.add_parser("params", help="list every parameter with its unit, default and range")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--powertrain", choices=powertrain_names(), default="bev",
                   help="bev: the BEV / series PHEV parameters (default); icv: the combustion "
                        "vehicle's (`run --powertrain icv --set`, docs/icv.md)")
    p.set_defaults(func=cmd_params)

    p = sub.add_parser(
        "resize", help="find the motor (ICV: engine) torque scale that restores the baseline "
                       "0-60 mph time",
        description="Motor resizing (paper 2.6): the baseline is the preset (with --baseline-set "
                    "changes); the changed vehicle is the preset with --set changes. Prints both "
                    "0-60 mph times and the torque scale that equalises them. --powertrain icv "
                    "(or an ICV preset) resizes the engine (engine_torque_scale, with gears; "
                    "docs/icv.md).")
    add_vehicle_options(p)
    add_powertrain_options(p, "resize")
    p.add_argument("--baseline-set", dest="baseline_sets", action="append", default=[],
                   metavar="NAME=VALUE", help="change the baseline vehicle (repeatable)")
    p.add_argument("--target-s", type=float, default=None,
                   help="resize to this 0-60 mph time instead of the baseline's")
    p.add_argument("--cycle", default=None,
                   help="also report the energy demand on this cycle before and after resizing")
    p.add_argument("--mode", choices=["cd", "cs"], default=None,
                   help="mode for --cycle: cd (default) or cs; BEV only (the ICV's energy is its "
                        "fuel ED_f: refused)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_resize)

    # once the command being run has its parser, no other module is imported: none can register
    # the same name (argparse refuses the conflict in the full parser)
    for register in _extra_commands(stop=lambda: command is not None and sub.found):
        register(sub)
    return parser, sub


EXTRA_COMMAND_MODULES = ("xlsim.cli.workbook", "xlsim.cli.analysis",
                         "xlsim.cli.batch", "xlsim.cli.icv",
                         "xlsim.cli.calibration")
"""Modules that add commands (workbook, analyses, batch): each defines ``register(subparsers)``."""


def _extra_commands(stop: Callable[[], bool] = lambda: False) -> Iterator[Callable]:
    """The ``register`` functions of EXTRA_COMMAND_MODULES, each module imported when its turn
    comes; none after ``stop()`` is true (the command being run has its parser)."""
    import importlib

    for name in EXTRA_COMMAND_MODULES:
        if stop():
            return
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name and name.startswith(exc.name):
                continue  # that part of xlsim is not installed
            raise
        yield mod.register


BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")


def single_threaded_blas() -> None:
    """Run numpy's BLAS on one thread in a process that has not imported numpy yet, unless the
    user set OPENBLAS_NUM_THREADS or OMP_NUM_THREADS. xlsim multiplies no large matrices (its
    work is elementwise), and OpenBLAS starting one thread per core when numpy is imported cost
    40-60 ms of every command that imports numpy on this 2-core machine (docs/performance.md)."""
    if "numpy" not in sys.modules and not any(v in os.environ for v in BLAS_THREAD_VARIABLES):
        os.environ["OPENBLAS_NUM_THREADS"] = "1"


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``xlsim`` console script; returns the exit status."""
    single_threaded_blas()
    argv = expand_alias(sys.argv[1:] if argv is None else list(argv))
    parser = build_parser(argv[0] if argv and not argv[0].startswith("-") else None)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except XlsimError as exc:
        print(f"xlsim: error: {exc.one_line()}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("xlsim: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except Exception as exc:  # noqa: BLE001 - the last line of defence: never a bare traceback
        if os.environ.get("XLSIM_DEBUG"):
            raise
        print(f"xlsim: internal error: {type(exc).__name__}: {exc} "
              f"(please report it; XLSIM_DEBUG=1 shows the traceback)", file=sys.stderr)
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
