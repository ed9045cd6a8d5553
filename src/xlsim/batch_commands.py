"""``xlsim batch``: a CSV of parameter sets through one or more cycles, one CSV row per variant and
cycle (registered by :mod:`xlsim.cli`)."""

from __future__ import annotations

import csv
import math
import sys
import time

from .errors import ParameterError, XlsimError


def read_parameter_csv(path: str):
    """A parameter CSV as (dict of column -> list of str, line number of each data row).

    The header names parameters; ``#`` lines and blank lines are skipped. Errors are one-line
    :class:`ParameterError` naming ``file:line``.
    """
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


class _Progress:
    """tqdm on stderr when available and stderr is a terminal; else a final line only."""

    def __init__(self, total: int, desc: str):
        self.total, self.done, self.t0 = total, 0, time.perf_counter()
        self.bar = None
        if sys.stderr.isatty():
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, desc=desc, unit="run", file=sys.stderr,
                                dynamic_ncols=True)
            except ImportError:
                self.bar = None
            self._simple = self.bar is None
        else:
            self._simple = False
        self._last = 0.0

    def __call__(self, k: int) -> None:
        self.done += k
        if self.bar is not None:
            self.bar.update(k)
        elif self._simple:
            now = time.perf_counter()
            if now - self._last > 0.2 or self.done >= self.total:
                self._last = now
                width = 30
                filled = int(width * self.done / max(self.total, 1))
                print(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total}",
                      end="", file=sys.stderr, flush=True)

    def close(self, extra: str = "") -> None:
        if self.bar is not None:
            self.bar.close()
        elif self._simple:
            print(file=sys.stderr)
        dt = time.perf_counter() - self.t0
        print(f"xlsim: {self.done} runs in {dt:.2f} s{extra}", file=sys.stderr)


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def write_csv_atomic(path: str, columns: dict) -> None:
    """Write columns to ``path`` atomically (:func:`xlsim.files.atomic_write`)."""
    from .files import atomic_path

    names = list(columns)
    n = len(next(iter(columns.values()))) if columns else 0
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(names)
        cols = [columns[k].tolist() if hasattr(columns[k], "tolist") else list(columns[k])
                for k in names]
        for i in range(n):
            w.writerow([_fmt(c[i]) for c in cols])

def cmd_batch(args) -> int:
    from .batch import BatchParameterError, parameter_table, run_batch, run_batch_dask
    from .presets import get_preset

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

    from .params import check_names

    try:
        check_names(cols)
    except ParameterError as exc:
        raise ParameterError(f"unknown parameter column {exc.where!r}",
                             where=f"{args.params}:{header_line}", hint=exc.hint) from None
    table = {k: np.array(v, dtype=object) for k, v in cols.items()}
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
    bar = _Progress(pt.n * len(cycles), "xlsim batch")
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
    finally:
        bar.close(f", {pt.n} variants x {len(cycles)} cycles -> {args.output}")
    write_csv_atomic(args.output, out)
    _warn_flagged(out)
    return 0


def _warn_flagged(out: dict) -> None:
    """One stderr line per kind of run the user must see (MODEL.md 3 and 6)."""
    import numpy as np

    from .cli import warn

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
                    "`xlsim run --json`.")
    p.add_argument("params", help="CSV of parameter sets, header = parameter names")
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
    p.add_argument("--chunk-size", type=int, default=None, metavar="K",
                   help="variants per chunk (default: about 256k variant-seconds per chunk; with "
                        "dask: about four chunks per worker)")
    p.set_defaults(func=cmd_batch)
