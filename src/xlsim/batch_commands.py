"""``xlsim batch``: a CSV of parameter sets through one or more cycles, one CSV row per variant and
cycle (registered by :mod:`xlsim.cli`)."""

from __future__ import annotations

import csv
import math
import re
import sys
import time

from .errors import ParameterError, XlsimError


MAX_PARAMETER_CSV_BYTES = 64 * 1024 * 1024
"""Largest batch parameter table xlsim reads (about a million variants of a few columns; its cells
are held as text while they are validated)."""


def read_parameter_csv(path: str):
    """A parameter CSV as (dict of column -> list of str, line number of each data row).

    The header names parameters; ``#`` lines and blank lines are skipped. Errors are one-line
    :class:`ParameterError` naming ``file:line``.
    """
    import os

    try:
        size = os.stat(path).st_size
    except OSError:
        size = 0  # reported below, when the file is opened
    if size > MAX_PARAMETER_CSV_BYTES:
        raise ParameterError(f"the file is {size / 2**20:.0f} MiB, more than xlsim reads as a "
                             f"parameter table ({MAX_PARAMETER_CSV_BYTES // 2**20} MiB)",
                             where=path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            lines = list(csv.reader(fh))
    except FileNotFoundError:
        raise ParameterError("file not found", where=path) from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ParameterError(f"cannot read the file: {exc}", where=path) from None
    rows = [(i + 1, r) for i, r in enumerate(lines)
            if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise ParameterError("no header row: expected parameter names, e.g. mass_kg,frontal_area_m2",
                             where=path)
    header_line, header = rows[0]
    header = [h.strip() for h in header]
    if any(h == "" for h in header):
        raise ParameterError("empty column name in the header", where=f"{path}:{header_line}")
    dup = {h for h in header if header.count(h) > 1}
    if dup:
        raise ParameterError(f"column {sorted(dup)[0]!r} appears twice", where=f"{path}:{header_line}")
    cols: dict[str, list[str]] = {h: [] for h in header}
    linenos = []
    for lineno, r in rows[1:]:
        if len(r) != len(header):
            raise ParameterError(f"{len(r)} cells, expected {len(header)} (one per header column)",
                                 where=f"{path}:{lineno}")
        for h, cell in zip(header, r):
            cols[h].append(cell)
        linenos.append(lineno)
    return cols, header_line, linenos


LABEL_NAMES = ("name", "id", "label", "variant", "case", "scenario", "group", "tag",
               "description", "note", "notes", "comment", "source")
"""Column names always read as labels (case-insensitive), whatever their cells hold."""

_NUMBER = re.compile(r"^[+-]?(\d+([.,]\d*)?|[.,]\d+)([eE][+-]?\d+)?$")
"""A cell that looks like a number (decimal point or comma): such a column is not a label."""


def split_label_columns(cols: dict, labels=(), where: str = "params.csv") -> tuple[dict, list]:
    """The parameter columns of a batch table and the names of its label columns.

    A column named like a parameter (`xlsim params`) is a parameter. Any other column is a
    *label*, passed through to the output unchanged as text, when its name is one of
    :data:`LABEL_NAMES` or in ``labels`` (``--label``), or when its cells are text (not every
    non-empty cell looks like a number) and its name is not a near miss of a parameter name.
    An unknown column of numbers, or a near miss, is a :class:`ParameterError` with a
    did-you-mean (difflib), naming ``where`` (``file:line`` of the header).
    """
    import difflib

    from .batch import RESULT_KEYS
    from .params import SPECS

    forced = {str(x).strip() for x in labels}
    unknown_forced = forced - set(cols)
    if unknown_forced:
        raise ParameterError(f"--label {sorted(unknown_forced)[0]!r} is not a column of the file",
                             where=where, hint=f"the columns are {', '.join(cols)}")
    params, label_names = {}, []
    for name, cells in cols.items():
        if name in SPECS and name not in forced:
            params[name] = cells
            continue
        if name in SPECS:
            raise ParameterError(f"{name!r} is a parameter, it cannot be a label", where=where)
        if name == "cycle" or name in RESULT_KEYS:
            raise ParameterError(f"column {name!r} has the name of an output column",
                                 where=where, hint="rename it, e.g. to name or id")
        near = difflib.get_close_matches(name, list(SPECS), n=1)
        filled = [c.strip() for c in cells if c.strip()]
        numeric = bool(filled) and all(_NUMBER.match(c) for c in filled)
        is_label = name in forced or name.lower() in LABEL_NAMES or not (
            numeric or difflib.get_close_matches(name, list(SPECS), n=1, cutoff=0.85))
        if not is_label:
            what = "holds numbers" if numeric else "is a near miss of a parameter name"
            raise ParameterError(
                f"unknown parameter column {name!r} ({what})", where=where,
                hint=(f"did you mean {near[0]}? " if near else "`xlsim params` lists the names; ")
                + f"to keep it as a label column, pass --label {name}")
        label_names.append(name)
    return params, label_names


def with_labels(out: dict, cols: dict, order: list, label_names: list, n_cycles: int) -> dict:
    """The batch output with the label columns put back: the input's columns in its order (labels
    as text, repeated for each cycle, variant-major), then ``cycle`` and the results."""
    import numpy as np

    merged = {}
    for name in order:
        if name in label_names:
            merged[name] = np.repeat(np.array(list(cols[name]), dtype=object),
                                     n_cycles)
        elif name in out:
            merged[name] = out[name]
    for name, values in out.items():
        if name not in merged:
            merged[name] = values
    return merged


class _Progress:
    """The batch's progress (:mod:`xlsim.progress`: a bar only on a terminal), then one final
    line on stderr with the number of runs and the time."""

    def __init__(self, total: int, desc: str, enabled: bool | None = None):
        from .progress import progress_bar

        self.total, self.done, self.t0 = total, 0, time.perf_counter()
        self._cm = progress_bar(total, desc, enabled)
        self.bar = self._cm.__enter__()

    def __call__(self, k: int) -> None:
        self.done += k
        self.bar.update(k)

    def close(self, extra: str = "") -> None:
        self._cm.__exit__(None, None, None)
        dt = time.perf_counter() - self.t0
        print(f"xlsim: {self.done} runs in {dt:.2f} s{extra}", file=sys.stderr)


def _fmt(v) -> str:
    from .plaintext import csv_safe_text

    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    if isinstance(v, (int, bool)):
        return str(v)
    return csv_safe_text(str(v))  # text (cycle names, labels) never reads as a formula


def write_csv_atomic(path: str, columns: dict) -> None:
    """Write columns to ``path`` atomically (:func:`xlsim.files.atomic_write`)."""
    from .files import atomic_path

    names = list(columns)
    n = len(next(iter(columns.values()))) if columns else 0
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow([_fmt(name) for name in names])
        cols = [columns[k].tolist() if hasattr(columns[k], "tolist") else list(columns[k])
                for k in names]
        for i in range(n):
            w.writerow([_fmt(c[i]) for c in cols])

def cmd_batch(args) -> int:
    from . import powertrain
    from .batch import BatchParameterError, parameter_table, run_batch, run_batch_dask
    from .presets import get_preset

    powertrain.require("batch", args.preset)  # an ICV preset: refused, naming the powertrain
    get_preset(args.preset)
    if args.chunk_size is not None and args.chunk_size < 1:
        raise XlsimError(f"expected a positive number of variants, got {args.chunk_size}",
                         where="--chunk-size")
    if args.workers is not None and args.workers < 1:
        raise XlsimError(f"expected a positive number of workers, got {args.workers}",
                         where="--workers")
    from .files import check_output_file

    check_output_file(args.output, (".csv",))
    cols, header_line, linenos = read_parameter_csv(args.params)
    import numpy as np

    params, label_names = split_label_columns(cols, getattr(args, "labels", ()) or (),
                                              where=f"{args.params}:{header_line}")
    n_rows = len(linenos)
    placeholder = not params  # labels only: every parameter is the preset's
    table = {k: np.array(v, dtype=object) for k, v in params.items()} if params else \
        {"mass_kg": np.array([""] * n_rows, dtype=object)}
    from .calibration.commands import calibration_of
    from .simulate import default_data

    cal = calibration_of(args)
    base = get_preset(args.preset).parameters(**cal.overrides()) if cal else None
    data = cal.apply_to(default_data(get_preset(args.preset).battery_table)) if cal else None
    try:
        pt = parameter_table(table, args.preset, base=base)
    except BatchParameterError as exc:
        line = header_line if exc.row is None or not linenos else linenos[exc.row]
        col = f" ({exc.column})" if exc.column else ""
        raise ParameterError(exc.message, where=f"{args.params}:{line}{col}",
                             hint=exc.hint) from None
    names = [c.strip() for c in args.cycles.split(",") if c.strip()]
    if not names:
        raise XlsimError("no cycle given", where="--cycles")
    from .cycles import load_cycle

    cycles = [load_cycle(c) for c in names]
    chunk_elements = args.chunk_size * max(c.duration_s for c in cycles) if args.chunk_size \
        else None
    bar = _Progress(pt.n * len(cycles), "xlsim batch",
                    False if getattr(args, "no_progress", False) else None)
    finished = False
    try:
        if args.dask or args.workers:
            out = run_batch_dask(pt, cycles, preset=args.preset, mode=args.mode,
                                 address=args.dask, workers=args.workers,
                                 chunk_size=args.chunk_size, progress=bar, as_frame=False,
                                 data=data)
        else:
            out = run_batch(pt, cycles, preset=args.preset, mode=args.mode,
                            chunk_elements=chunk_elements, progress=bar, as_frame=False,
                            data=data)
        finished = True
    finally:  # the output is named only once it is written: never for a failed run
        bar.close(f", {pt.n} variants x {len(cycles)} cycles" if finished else " (failed)")
    if placeholder:
        out.pop("mass_kg", None)
    out = with_labels(out, cols, list(cols), label_names, len(cycles))
    write_csv_atomic(args.output, out)
    print(f"xlsim: wrote {args.output}", file=sys.stderr)
    _warn_flagged(out)
    return 0


def _warn_flagged(out: dict) -> None:
    """One stderr line per kind of run the user must see (MODEL.md 3 and 6)."""
    import numpy as np

    from .cli_shared import warn

    over = np.asarray(out.get("seconds_over_capability", []), dtype=float)
    t060 = np.asarray(out.get("t_0_60_s", []), dtype=float)
    lines = []
    if np.any(over > 0):
        lines.append(f"{int(np.sum(over > 0))} run(s) cannot follow their cycle "
                     f"(seconds_over_capability > 0)")
    if np.any(np.isnan(t060)):
        lines.append(f"{int(np.sum(np.isnan(t060)))} run(s) never reach 60 mph (t_0_60_s empty)")
    warn(lines)


def register(subparsers) -> None:
    """Add ``xlsim batch`` to the command line's subparsers."""
    p = subparsers.add_parser(
        "batch", help="run a CSV of parameter sets through cycles, vectorised",
        description="Run every parameter set (one CSV row per variant; columns named like "
                    "`xlsim params`, missing ones and empty cells take the preset's values) "
                    "through each cycle. Writes one row per variant and cycle, variant-major in "
                    "input order: the input's columns, `cycle`, then the keys of "
                    "`xlsim run --json`. Label columns (to tell the variants apart) pass through "
                    f"unchanged as text: a column named {', '.join(LABEL_NAMES)}; any other "
                    "column of text whose name is not close to a parameter's; and any column "
                    "given with --label. An unknown column of numbers is an error with a "
                    "did-you-mean.")
    p.add_argument("params", help="CSV of parameter sets, header = parameter names (and label "
                                  "columns)")
    p.add_argument("--label", dest="labels", action="append", default=[], metavar="COLUMN",
                   help="keep this column as a label, passed through as text (repeatable; "
                        "needed only for a column of numbers, e.g. a numeric run number)")
    p.add_argument("--cycles", default="udds",
                   help="comma-separated bundled cycle names or CSV paths (default: udds)")
    p.add_argument("--preset", default="compact",
                   help="preset for the missing values and the battery table (default: compact)")
    p.add_argument("--mode", choices=["cd", "cs"], default="cd",
                   help="cd: charge depleting (default); cs: charge sustaining")
    from .calibration.commands import add_calibration_option

    add_calibration_option(p)
    p.add_argument("-o", "--output", required=True, help="output CSV (written atomically)")
    p.add_argument("--dask", metavar="SCHEDULER_ADDRESS", default=None,
                   help="run on a dask.distributed scheduler (needs xlsim[dask])")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="run on a local dask cluster of N worker processes")
    p.add_argument("--no-progress", action="store_true",
                   help="never show a progress bar (by default one appears on a terminal, not in "
                        "a pipe, after 1 s; XLSIM_PROGRESS=0 or 1 switches it everywhere)")
    p.add_argument("--chunk-size", type=int, default=None, metavar="K",
                   help="variants per chunk (default: about 256k variant-seconds per chunk; with "
                        "dask: about four chunks per worker)")
    p.set_defaults(func=cmd_batch)
