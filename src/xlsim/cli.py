"""The ``xlsim`` command line: argument parsing and printing only.

Every command turns xlsim's own errors into one line on stderr and exit status 2; nothing a user
types produces a traceback (set XLSIM_DEBUG=1 to see one for an internal error).

The import rule (issue 16; tests/test_lazy_imports.py checks it): registering commands costs
nothing. At module level, this file and every command module (EXTRA_COMMAND_MODULES, each with
``register(subparsers)``) import only the standard library and xlsim modules that import nothing
heavy (errors, params, presets). numpy, pandas, matplotlib, dask, openpyxl, XlsxWriter, scipy,
numba, lxml and the engine modules (simulate, cycles, tables, analysis.erv, ...) are imported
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

from .errors import XlsimError

EPILOG = """\
examples:
  xlsim run --cycle udds                         the compact BEV on UDDS, a readable table
  xlsim run --cycle wltc_3b --preset midsize --json
  xlsim run --cycle examples/trip.csv --set mass_kg=1650 --mode cs   a CSV of your own
  xlsim run --cycle udds --per-second seconds.csv   the per-second table (also .parquet, .xlsx)
  xlsim resize --preset compact --set mass_kg=1400
  xlsim run --powertrain icv --preset compact-icv --json   the combustion car (docs/icv.md)
  xlsim compare --bev compact --icv compact-icv     BEV against ICV (paper Table 3)
  xlsim cycles                                   the bundled driving cycles
  xlsim params                                   every parameter with unit, default and range
  xlsim params --powertrain icv                  the ICV's parameters
  xlsim run --cycle udds --calibration epa2022 --set mass_kg=1800   calibrated to EPA tests
"""


def fmt(value, digits: int = 6) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return f"{value:.{digits}g}"
    return str(value)


def print_table(rows: list[tuple], headers: tuple[str, ...], out=None) -> None:
    out = out or sys.stdout
    cells = [tuple(headers)] + [tuple(fmt(c) for c in r) for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    for n, r in enumerate(cells):
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip(), file=out)
        if n == 0:
            print("  ".join("-" * w for w in widths), file=out)


def warn(lines) -> None:
    for line in lines:
        print(f"xlsim: warning: {line}", file=sys.stderr)


# -- shared options ------------------------------------------------------------------------------
def add_vehicle_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="compact",
                   help="vehicle preset: compact (the paper's reference BEV) or midsize "
                        "(default: compact)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter, e.g. --set mass_kg=1400 (repeatable; "
                        "`xlsim params` lists the names)")
    p.add_argument("--motor-map", metavar="CSV", default=None,
                   help="motor efficiency map CSV (torque_Nm rows x speed_rpm columns); its "
                        "maximum-torque curve is read from <stem>_max_torque.csv")
    p.add_argument("--generator-map", metavar="CSV", default=None,
                   help="generator efficiency map CSV (same format as --motor-map)")
    p.add_argument("--battery-table", metavar="CSV|NAME", default=None,
                   help="battery voltage-drop table: compact, midsize or a CSV "
                        "(power_W rows x soc columns); default: the preset's")
    from .calibration.commands import add_calibration_option

    add_calibration_option(p)


def vehicle_from_args(args):
    """(preset, parameters, data) of the vehicle options: the preset, then a --calibration's
    values and maps, then the --set values."""
    from .calibration.commands import calibration_of
    from .params import parse_assignments
    from .presets import get_preset
    from .simulate import VehicleData

    preset = get_preset(args.preset)
    cal = calibration_of(args)
    params = preset.parameters(**{**(cal.overrides() if cal else {}),
                                  **parse_assignments(args.sets)})
    data = VehicleData.load(args.motor_map, args.generator_map,
                            args.battery_table or preset.battery_table)
    return preset, params, cal.apply_to(data) if cal else data


# -- commands -------------------------------------------------------------------------------------
def cmd_run(args) -> int:
    from .cycles import load_cycle
    from .result import SUMMARY
    from .simulate import simulate

    if getattr(args, "powertrain", "bev") == "icv":
        from .icv.commands import cmd_run_icv

        if getattr(args, "calibration", None) is not None:
            from .calibration.commands import calibration_of

            cal = calibration_of(args)
            raise XlsimError(f"the calibration {cal.name!r} is for a {cal.powertrain.upper()}, "
                             f"not for --powertrain icv", where="--calibration")

        return cmd_run_icv(args)
    per_second = getattr(args, "per_second", None)
    if per_second:
        from .export import check_per_second_target

        check_per_second_target(per_second)
    _, params, data = vehicle_from_args(args)
    cycle = load_cycle(args.cycle, speed_unit=args.speed_unit)
    result = simulate(params, cycle, data, args.mode)
    warn(result.warnings)
    if per_second:
        write_per_second_file(result, per_second)
    from .physics import jit

    compiled = jit.in_use() and ("compiled battery path in use (numba, XLSIM_JIT=1; "
                                 "docs/performance.md)")
    if args.json:
        if compiled:
            print(f"xlsim: note: {compiled}", file=sys.stderr)
        print(result.to_json())
        return 0
    print(f"xlsim: {args.preset} vehicle on {cycle.name}, "
          f"{'charge depleting' if args.mode == 'cd' else 'charge sustaining'} mode")
    rows = [(q.symbol or q.key, fmt(result.summary[q.key]), q.unit, q.description)
            for q in SUMMARY if q.key != "cycle"]
    print_table(rows, ("quantity", "value", "unit", "meaning"))
    if compiled:
        print(compiled)
    return 0


def write_per_second_file(result, path) -> None:
    """``--per-second FILE`` of ``run``: the per-second table, then one line on stderr."""
    from .export import write_per_second

    write_per_second(result, path)
    print(f"xlsim: wrote the per-second table ({result.per_second['t_s'].size} s x "
          f"{len(result.per_second_quantities)} columns) to {path}", file=sys.stderr)


def cmd_cycles(args) -> int:
    from .data.bundle import read_cycle_index

    rows = read_cycle_index()  # the bundled index: no numpy while the cycle CSVs are unchanged
    if rows is None:
        from .cycles import cycle_table

        rows = cycle_table()
    if args.json:
        print(json.dumps([dict(zip(("name", "duration_s", "distance_km", "max_speed_kmh",
                                    "description"), r)) for r in rows]))
        return 0
    print_table([(n, d, f"{km:.3f}", f"{v:.1f}", desc) for n, d, km, v, desc in rows],
                 ("name", "duration_s", "distance_km", "top_km/h", "cycle"))
    return 0


def print_parameters(specs, as_json: bool = False) -> int:
    """Print a parameter table (BEV or ICV specs) as a readable table or JSON."""
    if as_json:
        print(json.dumps([{"name": s.name, "unit": s.unit, "default": s.default,
                           "range": s.range_text(), "symbol": s.symbol, "section": s.section,
                           "description": s.description} for s in specs]))
        return 0
    print_table([(s.name, s.unit, "(none)" if s.default is None else s.default, s.range_text(),
                   s.symbol, s.section, s.description) for s in specs],
                ("name", "unit", "default", "valid", "symbol", "paper", "description"))
    return 0


def cmd_params(args) -> int:
    if getattr(args, "powertrain", "bev") == "icv":
        from .icv.params import ICV_PARAMETERS

        return print_parameters(ICV_PARAMETERS, args.json)
    from .params import PARAMETERS

    return print_parameters(PARAMETERS, args.json)


def cmd_resize(args) -> int:
    from .params import parse_assignments
    from .simulate import resize_motor

    preset, changed, data = vehicle_from_args(args)
    baseline = preset.parameters(**parse_assignments(args.baseline_sets)).resolve_road_load()
    changed = changed.resolve_road_load()
    if args.target_s is not None and not (math.isfinite(args.target_s) and args.target_s > 0):
        from .errors import ParameterError

        raise ParameterError(f"expected a positive finite time in s, got {args.target_s}",
                             where="--target-s")
    res = resize_motor(changed, data.motor, baseline=None if args.target_s else baseline,
                       target_t_0_60_s=args.target_s)
    out = res.to_dict()
    if args.cycle:
        from .cycles import load_cycle
        from .simulate import simulate

        cycle = load_cycle(args.cycle)
        key = "ED_el_MJ_per_100km" if args.mode == "cd" else "ED_f_MJ_per_100km"
        for label, p in (("baseline", baseline), ("changed", changed),
                         ("resized", changed.replace(motor_torque_scale=res.torque_scale))):
            out[f"{key}_{label}"] = simulate(p, cycle, data, args.mode).summary[key]
    if args.json:
        from .analysis.output import json_line

        print(json_line(out))
        return 0
    t_base = "given" if args.target_s else f"baseline {preset.name}"
    print(f"0-60 mph target ({t_base}):   {res.target_t_0_60_s:.4f} s")
    print(f"changed vehicle, motor as is:  "
          f"{'never reaches 60 mph' if res.t_0_60_before_s is None else f'{res.t_0_60_before_s:.4f} s'}"
          f"  (motor_torque_scale {res.torque_scale_before:g})")
    print(f"resized motor_torque_scale:    {res.torque_scale:.8f}"
          f"  (peak torque {res.torque_scale * float(data.motor.max_torque_Nm.max()):.1f} N m)")
    print(f"changed vehicle, resized:      {res.t_0_60_after_s:.4f} s"
          f"  (goal seek tolerance {res.tolerance_s:g} s)")
    if args.cycle:
        for label in ("baseline", "changed", "resized"):
            print(f"{key} on {args.cycle}, {label}: {out[f'{key}_{label}']:.4f}")
    return 0


# -- parser ---------------------------------------------------------------------------------------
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
    from . import __version__

    parser = argparse.ArgumentParser(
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
    p.add_argument("--mode", choices=["cd", "cs"], default="cd",
                   help="cd: charge depleting, plug electricity (default); cs: charge sustaining "
                        "(series PHEV), fuel")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--per-second", metavar="FILE", default=None,
                   help="also write the per-second table (one row per second, headers with the "
                        "paper's symbol and unit, e.g. 'F_T (N)'): .csv, .parquet (needs "
                        "pyarrow) or .xlsx by the suffix; BEV and ICV")
    p.add_argument("--powertrain", choices=["bev", "icv"], default="bev",
                   help="bev: battery electric / series PHEV (default); icv: combustion engine "
                        "with gears (presets compact-icv, midsize-icv; docs/icv.md)")
    add_vehicle_options(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("cycles", help="list the bundled driving cycles")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_cycles)

    p = sub.add_parser("params", help="list every parameter with its unit, default and range")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--powertrain", choices=["bev", "icv"], default="bev",
                   help="bev: the BEV / series PHEV parameters (default); icv: the combustion "
                        "vehicle's (`run --powertrain icv --set`, docs/icv.md)")
    p.set_defaults(func=cmd_params)

    p = sub.add_parser(
        "resize", help="find the motor torque scale that restores the baseline 0-60 mph time",
        description="Motor resizing (paper 2.6): the baseline is the preset (with --baseline-set "
                    "changes); the changed vehicle is the preset with --set changes. Prints both "
                    "0-60 mph times and the torque scale that equalises them.")
    add_vehicle_options(p)
    p.add_argument("--baseline-set", dest="baseline_sets", action="append", default=[],
                   metavar="NAME=VALUE", help="change the baseline vehicle (repeatable)")
    p.add_argument("--target-s", type=float, default=None,
                   help="resize to this 0-60 mph time instead of the baseline's")
    p.add_argument("--cycle", default=None,
                   help="also report the energy demand on this cycle before and after resizing")
    p.add_argument("--mode", choices=["cd", "cs"], default="cd", help="mode for --cycle")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_resize)

    # once the command being run has its parser, no other module is imported: none can register
    # the same name (argparse refuses the conflict in the full parser)
    for register in _extra_commands(stop=lambda: command is not None and sub.found):
        register(sub)
    return parser, sub


EXTRA_COMMAND_MODULES = ("xlsim.workbook.commands", "xlsim.analysis.commands",
                         "xlsim.batch_commands", "xlsim.icv.commands",
                         "xlsim.calibration.commands")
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
    argv = sys.argv[1:] if argv is None else list(argv)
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
