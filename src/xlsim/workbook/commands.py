"""Workbook commands of the command line: ``xlsim new``, ``xlsim compute``, ``xlsim audit``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

AUDIT_HELP = """\
xlsim audit MODEL.xlsx         recompute MODEL's formulas independently (LibreOffice when
                               installed, else the formulas package; cached values removed first)
                               and compare every cell with its cached value and with the engine
xlsim audit A.xlsx B.xlsx      compare two workbooks cell by cell: values within --rel-tol,
                               formulas as text
xlsim audit --map MAP.json ORIGINAL.xlsx
                               read a foreign workbook's inputs through a mapping file, run the
                               engine on them and compare the mapped outputs. MAP.json:
                               {"preset": "compact", "mode": "cd", "cycle": "udds",
                                "inputs": {"mass_kg": "Inputs!C5", ...},
                                "outputs": {"ED_el_MJ_per_100km": "Results!D9", ...},
                                "rel_tol": 1e-6}
exit status: 0 no differences, 1 differences found, 2 bad input
"""


def register(sub) -> None:
    p = sub.add_parser(
        "new", help="write a ready model workbook (live formulas with cached values)",
        description="Write a model workbook: Inputs, Cycles, MotorMap, GeneratorMap, Battery, and "
                    "the computed sheets Calc (one row per second), Accel and Results as live "
                    "formulas, each with the engine's value cached.")
    p.add_argument("path", help="the workbook to write (.xlsx)")
    p.add_argument("--preset", default="compact", help="compact or midsize (default: compact)")
    p.add_argument("--cycle", default="udds",
                   help="the cycle chosen on Inputs: a bundled name or a CSV (added to Cycles)")
    p.add_argument("--speed-unit", choices=["m/s", "km/h", "mph"], default=None,
                   help="speed unit of a --cycle CSV whose header does not name it")
    p.add_argument("--mode", choices=["cd", "cs"], default="cd", help="cd or cs (default cd)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   help="change a parameter of the preset (repeatable)")
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    p.set_defaults(func=cmd_new)

    p = sub.add_parser(
        "compute", help="recompute a model workbook from its Inputs (and resize the motor)",
        description="Read Inputs, Cycles, the maps and the battery table, validate, resize the "
                    "motor when Inputs asks for it (baseline_mass_kg or target_t_0_60_s), "
                    "recompute and rewrite the workbook atomically, keeping a backup "
                    "<name>.backup.xlsx. A workbook holding things xlsim would not write again "
                    "(your own sheets, charts, macros) is not rewritten: use -o.")
    p.add_argument("path", help="the model workbook (.xlsx)")
    p.add_argument("-o", "--output", default=None,
                   help="write the computed workbook here instead of replacing PATH")
    p.add_argument("--no-backup", action="store_true", help="do not keep <name>.backup.xlsx")
    p.add_argument("--no-resize", action="store_true",
                   help="ignore the resizing inputs (keep motor_torque_scale)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_compute)

    p = sub.add_parser("audit", help="verify a workbook cell by cell",
                       description="Verify workbooks cell by cell.", epilog=AUDIT_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("workbooks", nargs="+", metavar="WORKBOOK", help="one or two workbooks")
    p.add_argument("--map", default=None, metavar="MAP.json",
                   help="audit a foreign workbook through a mapping file")
    p.add_argument("--rel-tol", type=float, default=None,
                   help="relative tolerance (default 1e-9; for --map, the file's or 1e-6)")
    p.add_argument("--evaluator", choices=["auto", "libreoffice", "formulas"], default="auto",
                   help="independent evaluator for a single workbook (default: auto)")
    p.add_argument("--limit", type=int, default=50, help="differences to print per comparison")
    p.set_defaults(func=cmd_audit)


def cmd_new(args) -> int:
    from ..cli import warn
    from ..params import parse_assignments
    from .compute import new_workbook

    report = new_workbook(args.path, args.preset, _cycle_arg(args), args.mode, force=args.force,
                          overrides=parse_assignments(args.sets))
    warn(report.warnings)
    s = report.result.summary
    print(f"wrote {report.output}: {args.preset} on {report.model.cycle_name} "
          f"({report.model.cycle.duration_s} rows in Calc); ED_el = "
          f"{_f(s['ED_el_kWh_per_100km'])} kWh/100 km, t_0-60 = {_f(s['t_0_60_s'])} s")
    print("edit Inputs in Excel or LibreOffice (it recalculates), or run: xlsim compute "
          f"{report.output}")
    return 0


def _cycle_arg(args):
    if args.speed_unit and Path(args.cycle).suffix.lower() == ".csv":
        from ..cycles import load_cycle

        return load_cycle(args.cycle, speed_unit=args.speed_unit)
    return args.cycle


def _f(x, digits=4):
    return "n/a" if x is None else f"{x:.{digits}g}"


def cmd_compute(args) -> int:
    import json

    from ..cli import warn
    from .compute import compute_workbook

    report = compute_workbook(args.path, args.output, backup=not args.no_backup,
                              resize=not args.no_resize)
    warn(report.warnings)
    if args.json:
        out = dict(report.result.summary)
        if report.resizing:
            out["resizing"] = report.resizing.to_dict()
        print(json.dumps(out))
        return 0
    s = report.result.summary
    print(f"computed {report.output}: {report.model.cycle_name}, mode {report.model.mode}, "
          f"{report.model.cycle.duration_s} rows in Calc")
    key = "ED_el_kWh_per_100km" if report.model.mode == "cd" else "ED_f_MJ_per_100km"
    unit = "kWh/100 km" if report.model.mode == "cd" else "MJ/100 km"
    print(f"  {key.split('_')[0]}_{key.split('_')[1]} = {_f(s[key], 6)} {unit}, "
          f"t_0-60 = {_f(s['t_0_60_s'], 6)} s, range = {_f(s['range_km'], 5)} km")
    r = report.resizing
    if r:
        print(f"  motor resized: motor_torque_scale {r.torque_scale_before:.8g} -> "
              f"{r.torque_scale:.8g}; t_0-60 {_f(r.t_0_60_before_s, 6)} s -> "
              f"{_f(r.t_0_60_after_s, 6)} s (target {r.target_t_0_60_s:.6g} s, tolerance "
              f"{r.tolerance_s:g} s)")
    if report.backup:
        print(f"  previous version kept as {report.backup}")
    return 0


def cmd_audit(args) -> int:
    import math

    from ..errors import WorkbookError
    from .audit import DEFAULT_REL_TOL, audit_mapped, audit_model, compare_workbooks

    if args.rel_tol is not None and not (math.isfinite(args.rel_tol) and args.rel_tol >= 0):
        raise WorkbookError(f"expected a finite tolerance >= 0, got {args.rel_tol}",
                            where="--rel-tol")

    if args.map:
        if len(args.workbooks) != 1:
            raise WorkbookError("--map takes exactly one workbook", where="audit")
        report = audit_mapped(args.map, args.workbooks[0],
                              **({"rel_tol": args.rel_tol} if args.rel_tol else {}))
    elif len(args.workbooks) == 1:
        report = audit_model(args.workbooks[0], args.evaluator,
                             args.rel_tol or DEFAULT_REL_TOL)
    elif len(args.workbooks) == 2:
        report = compare_workbooks(*args.workbooks, rel_tol=args.rel_tol or DEFAULT_REL_TOL)
    else:
        raise WorkbookError("expected one or two workbooks", where="audit")
    for line in report.lines(args.limit):
        print(line)
    for note in report.notes:
        print(f"note: {note}", file=sys.stderr)
    print(report.summary())
    return 1 if report.total else 0
