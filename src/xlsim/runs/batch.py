"""Batch runs: many vehicle variants through one or more cycles, vectorised across variants.

A *parameter table* has one row per variant and one column per engine parameter (any subset of
:data:`xlsim.core.params.PARAMETERS`; the rest take the preset's values). It may be a pandas DataFrame,
a dict of array-likes or a list of dicts. :func:`run_batch` drives every variant through every
cycle and returns one row per (variant, cycle), variant-major in input order (variant 0 on each
cycle in the order given, then variant 1, ...), with the variant's parameter columns, a ``cycle``
column and the summary columns named exactly like the keys of ``xlsim run --json``
(:data:`xlsim.core.result.SUMMARY_KEYS`).

How it is computed: by the single run's own functions, on columns of variants (issue 13, one
kernel; MODEL.md 1-6). The batch writes no equation of the model:

* a chunk of rows alike in road-load use and gear count is a parameter set whose values are
  (n, 1) columns (:class:`_Variants`; a value the same in every row stays a float, so e.g. the
  motor speed is computed once per cycle when no variant changes the tire or the gears);
  :func:`xlsim.runs.simulate.per_second` computes paper 2.1-2.4 of all its rows against the cycle's
  seconds (1, N), gears included (:func:`xlsim.runs.simulate.choose_gears` on (n_gears, n, N));
* the battery (paper 2.5) of all rows: :func:`xlsim.physics.battery.battery_totals`, the
  fixed-point iteration of :func:`~xlsim.physics.battery.simulate_battery` with each row stopping
  at its own convergence, or, with numba installed (the ``xlsim[fast]`` extra; not turned off by
  ``XLSIM_JIT=0`` or ``xlsim.runs.jit.enable(False)``), the compiled second-by-second loop
  :func:`~xlsim.physics.battery.sequential_battery`; with numba, rows of one gear instead go
  through the fused compiled loop of paper 2.1-2.5, :func:`xlsim.runs.fused.totals` (the same
  physics functions, compiled for one second's floats);
* the summary: :func:`xlsim.runs.simulate.summary_columns`; the 0-60 runs:
  :func:`xlsim.runs.simulate.acceleration_for`; resizing:
  :func:`xlsim.physics.performance.goal_seek_rows`;
* variants are processed in chunks bounding the memory (:data:`DEFAULT_CHUNK_ELEMENTS`, on the
  numpy path :data:`NUMPY_CHUNK_ELEMENTS`);
  :func:`iter_batch`, :func:`run_batch_to` and :func:`iter_batch_dask` stream a table of any size
  (read, checked, run and written chunk by chunk, docs/batch.md).

The results equal single runs to about 1e-15 relative (tests/test_batch.py checks 1e-12 on random
variants). Values that ``simulate`` reports as None (range in charge sustaining mode, t_0_60_s when
60 mph is never reached, per-100-km values of a cycle without distance) are NaN in the table and
empty cells in CSV output. The per-second traces and the user warnings of single runs are not kept.

Missing values (None, NaN or an empty string) in a table cell mean "the preset's value".

``step_rule`` (MODEL.md 0) is a column of words (``paper``, ``midpoint``; stored as codes in a
:class:`ParameterTable` and written back as words): the variants of each rule run together on the
cycle's speeds for that rule. Rows whose results would not be finite (MODEL.md 10) are run by the
single-run engine, which refuses them naming the row and the parameter.

Gears: rows with gears 2 .. 4 (``transmission_ratio_2`` ..., docs/gears.md) run like single
runs; a table may mix rows with different numbers of gears.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..core.cycles import cycle_arrays
from ..core.errors import ParameterError, PerformanceError, XlsimError
from ..core.params import (EXTRA_GEAR_NAMES, GEAR_EFFICIENCY_NAMES, GEAR_RATIO_NAMES, NAMES,
                           ROAD_LOAD_NAMES, SPECS, Parameters, RoadLoadMixin, ParameterMethods,
                           check_bev_gears)
from ..physics import battery as bat
from . import fused as _fused
from . import jit as _jit
from ..physics.maps import MachineMap
from ..physics.performance import (DEFAULT_RESIZE_TOLERANCE_S, GoalSeekError, goal_seek_rows,
                                   grip_force_N)
from ..core.result import SUMMARY_KEYS
from .simulate import VehicleData, acceleration_for, per_second, summary_columns

RESULT_KEYS: tuple[str, ...] = tuple(k for k in SUMMARY_KEYS if k != "cycle")
"""Summary columns of a batch result (the keys of ``xlsim run --json`` less ``cycle``)."""

INT_KEYS = ("recharges", "seconds_over_capability")

DEFAULT_CHUNK_ELEMENTS = 1 << 18
"""Variants x seconds per chunk on the compiled path (262,144: about 2 MB per array; measured
fastest on the benchmark machine, see docs/performance.md)."""

FUSED_CHUNK_ELEMENTS = 1 << 21
"""Variants x seconds per chunk on the compiled path when every row has one gear (2,097,152:
1,530 variants of UDDS). The fused loop (:func:`xlsim.runs.fused.totals`) sums along time
itself, so a chunk holds only (n,) columns: bigger chunks only cut the per-chunk work of the
summary (measured: 53 chunks of 10,000 x UDDS cost about 0.035 s more than 7)."""

NUMPY_CHUNK_ELEMENTS = 1 << 15
"""Variants x seconds per chunk on the numpy path (32,768: 23 variants of UDDS, about 256 kB per
array, so that the arrays alive at once mostly stay in a core's L2 cache; measured fastest among 8
to 1,024 variants per chunk, with :func:`keep_freed_memory`, see docs/performance.md)."""

MALLOC_ENV = "XLSIM_MALLOC"
"""Environment variable: "default" leaves the C allocator's settings alone (see
:func:`keep_freed_memory`)."""

_MALLOC_KEPT: bool | None = None


def keep_freed_memory() -> bool:
    """Let glibc's allocator keep freed memory for reuse instead of handing it back to the kernel
    (``mallopt``: trim threshold 256 MB, mmap threshold 64 MB), once per process. True if set.

    Why: a chunk makes some hundred temporary arrays of a few hundred kB each; with glibc's
    default thresholds the heap top is trimmed after each is freed, so the next temporary is
    served by fresh pages from the kernel: a page fault per 4 kB, measured as 40-45 % of the
    batch's CPU time (docs/performance.md). Memory freed stays with the process for reuse (its
    resident size does not shrink after a batch; the peak is unchanged). Not on other C
    libraries or platforms, nor with ``XLSIM_MALLOC=default``: then False, nothing changed.
    """
    global _MALLOC_KEPT
    if _MALLOC_KEPT is None:
        _MALLOC_KEPT = False
        import os
        import sys

        if sys.platform.startswith("linux") and os.environ.get(MALLOC_ENV, "") != "default":
            try:
                import ctypes

                libc = ctypes.CDLL(None)
                mallopt = getattr(libc, "mallopt", None)
                if mallopt is not None and getattr(libc, "gnu_get_libc_version", None):
                    M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's malloc.h
                    _MALLOC_KEPT = bool(mallopt(M_TRIM_THRESHOLD, 256 << 20)) and bool(
                        mallopt(M_MMAP_THRESHOLD, 64 << 20))
            except (OSError, AttributeError):  # pragma: no cover - depends on the platform
                _MALLOC_KEPT = False
    return _MALLOC_KEPT

MAX_BATTERY_ITERATIONS = 60
"""Same limit as :func:`xlsim.physics.battery.simulate_battery`."""


class BatchParameterError(ParameterError):
    """A bad value in a parameter table; ``row`` (0-based position) and ``column`` say where."""

    def __init__(self, message: str, row: int | None, column: str | None, hint: str | None = None):
        self.row = row
        self.column = column
        parts = []
        if row is not None:
            parts.append(f"row {row}")
        if column is not None:
            parts.append(column)
        super().__init__(message, where=", ".join(parts) or None, hint=hint)


# ------------------------------------------------------------------------------------------------
# the parameter table
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ParameterTable:
    """A validated table of variants: every parameter as a float array (NaN = None, road load)."""

    columns: dict[str, np.ndarray]
    """All parameters, shape (n,) each (NaN: an optional value not given)."""
    given: tuple[str, ...]
    """The columns the input had, in its order."""
    n: int

    def subset(self, index) -> "ParameterTable":
        cols = {k: v[index] for k, v in self.columns.items()}
        n = next(iter(cols.values())).size if cols else 0
        return ParameterTable(cols, self.given, n)

    def parameters(self, row: int) -> Parameters:
        """Row ``row`` as a validated :class:`Parameters`."""
        vals = {k: (None if math.isnan(v[row]) else
                    SPECS[k].choices[int(v[row])] if SPECS[k].choices else float(v[row]))
                for k, v in self.columns.items()}
        return Parameters(**vals)


def words_of(name: str, codes: np.ndarray) -> np.ndarray:
    """The words of a word parameter (``step_rule``) from its codes in a :class:`ParameterTable`."""
    return np.array(SPECS[name].choices, dtype=object)[np.asarray(codes).astype(int)]


def _choice_column(name: str, raw) -> tuple[np.ndarray, np.ndarray]:
    """A word parameter's column (``step_rule``) as codes (positions in its ``choices``) with a
    mask of missing cells; BatchParameterError naming the row of a word that is not a choice."""
    spec = SPECS[name]
    values = np.asarray(raw, dtype=object).tolist()
    x = np.full(len(values), np.nan)
    missing = np.zeros(len(values), dtype=bool)
    for r, value in enumerate(values):
        if value is None or (isinstance(value, str) and value.strip() == "") or (
                isinstance(value, float) and math.isnan(value)):
            missing[r] = True
            continue
        try:
            x[r] = spec.code_of(value)
        except ParameterError as exc:
            raise BatchParameterError(exc.message, r, name, exc.hint) from None
    return x, missing


def _raw_columns(table) -> tuple[dict[str, Any], int, Callable[[str], int | None]]:
    """Columns of a DataFrame, dict of array-likes or list of dicts; and the row count."""
    if hasattr(table, "columns") and hasattr(table, "iloc"):  # pandas DataFrame
        cols = {str(c): table[c].to_numpy() for c in table.columns}
        return cols, len(table), lambda name: 0 if len(table) else None
    if isinstance(table, Mapping):
        cols = {}
        n = None
        for name, values in table.items():
            arr = np.atleast_1d(np.asarray(values, dtype=object if _is_text(values) else None))
            if arr.ndim != 1:
                raise BatchParameterError(f"expected one value per variant, got shape {arr.shape}",
                                          None, str(name))
            if n is None:
                n = arr.size
            elif arr.size != n:
                raise BatchParameterError(
                    f"columns differ in length: {arr.size} values here, {n} in the first column",
                    None, str(name))
            cols[str(name)] = arr
        return cols, n or 0, lambda name: 0 if n else None
    if isinstance(table, Sequence) and not isinstance(table, (str, bytes)):
        rows = list(table)
        names: list[str] = []
        seen = set()
        first_row: dict[str, int] = {}
        for r, row in enumerate(rows):
            if not isinstance(row, Mapping):
                raise BatchParameterError(f"expected a mapping of parameter names to values, got "
                                          f"{type(row).__name__}", r, None)
            for k in row:
                if k not in seen:
                    seen.add(k)
                    names.append(str(k))
                    first_row[str(k)] = r
        cols = {k: np.array([row.get(k) for row in rows], dtype=object) for k in names}
        return cols, len(rows), first_row.get
    raise ParameterError(f"expected a DataFrame, a dict of arrays or a list of dicts, got "
                         f"{type(table).__name__}", where="parameter table")


def _is_text(values) -> bool:
    try:
        return any(isinstance(v, str) or v is None for v in values)
    except TypeError:
        return isinstance(values, str) or values is None


def _float_column(name: str, raw) -> tuple[np.ndarray, np.ndarray]:
    """Values as floats with a mask of missing cells (None, NaN, '')."""
    spec = SPECS[name]
    arr = np.asarray(raw)
    if arr.dtype.kind in "fiu":
        x = arr.astype(float)
        return x, np.isnan(x)
    if arr.dtype.kind == "b":
        raise BatchParameterError(f"expected a number in {spec.unit}, got a boolean", 0, name)
    values = arr.tolist()
    fast = _plain_numbers(values)
    if fast is not None:  # every cell plain decimal text (a CSV column without empty cells)
        return fast, np.zeros(arr.size, dtype=bool)
    x = np.empty(arr.size)
    missing = np.zeros(arr.size, dtype=bool)
    for r, value in enumerate(values):
        if value is None or (isinstance(value, str) and value.strip() == "") or (
                isinstance(value, float) and math.isnan(value)):
            missing[r] = True
            x[r] = np.nan
            continue
        if isinstance(value, str):
            from ..core.plaintext import parse_decimal

            try:
                x[r] = parse_decimal(value)
                continue
            except ValueError as exc:
                raise BatchParameterError(f"expected a number in {spec.unit}, got {value!r}: "
                                          f"{exc}", r, name) from None
        try:
            if isinstance(value, bool):
                raise TypeError
            x[r] = float(value)
        except (TypeError, ValueError):
            raise BatchParameterError(f"expected a number in {spec.unit}, got {value!r}", r,
                                      name) from None
    return x, missing


def _plain_numbers(values: list) -> np.ndarray | None:
    """The floats of a list of texts that are all plain decimal numbers (what
    :func:`xlsim.core.plaintext.parse_decimal` reads, found as its fast path finds them: ``float``
    reads them, they are ASCII without ``_``, the values are finite), else None (the cells are
    then read one by one, naming the first bad one)."""
    try:
        x = np.fromiter(map(float, values), dtype=float, count=len(values))
    except (TypeError, ValueError):  # None, a number that is not text, an empty or bad cell
        return None
    if not all(type(v) is str for v in values):
        return None
    text = "".join(values)
    if not (text.isascii() and "_" not in text and np.isfinite(x).all()):
        return None
    return x


def _check_range(name: str, x: np.ndarray) -> None:
    spec = SPECS[name]
    ok = np.isfinite(x)
    with np.errstate(invalid="ignore"):
        ok &= (x > spec.low) if spec.low_open else (x >= spec.low)
        ok &= (x < spec.high) if spec.high_open else (x <= spec.high)
    if not ok.all():
        r = int(np.flatnonzero(~ok)[0])
        try:
            spec.check(float(x[r]))
        except ParameterError as exc:
            raise BatchParameterError(exc.message, r, name, exc.hint) from None
        raise BatchParameterError(f"invalid value {x[r]!r}", r, name)  # pragma: no cover


def parameter_table(table, preset: str = "compact", base: Parameters | None = None
                    ) -> ParameterTable:
    """Validate a table of variants (DataFrame, dict of array-likes or list of dicts).

    Columns must be parameter names (an unknown one raises :class:`BatchParameterError` naming it
    and its first row); missing columns and missing cells (None, NaN, '') take the values of
    ``base`` or of the preset. Every value is checked as :meth:`ParamSpec.check` does, and every row
    as :class:`Parameters` does (A, B, C together; SOC_min below soc_initial); the error names the
    row (0-based) and the column. Vectorised: 100,000 rows in a few ms.
    """
    if isinstance(table, ParameterTable):
        return table
    if base is None:
        from ..powertrain.presets import get_preset

        base = get_preset(preset).parameters()
    raw, n, first_row = _raw_columns(table)
    refuse_unknown_columns(raw, first_row, NAMES)
    cols: dict[str, np.ndarray] = {}
    for name in NAMES:
        default = getattr(base, name)
        if SPECS[name].choices:  # a word (step_rule): stored as its code
            default = float(SPECS[name].code_of(default))
            x, missing = (_choice_column(name, raw[name]) if name in raw
                          else (np.full(n, default), np.zeros(n, dtype=bool)))
            cols[name] = np.where(missing, default, x)
            continue
        default = np.nan if default is None else float(default)
        if name not in raw:
            cols[name] = np.full(n, default)
            continue
        x, missing = _float_column(name, raw[name])
        x = np.where(missing, default, x)
        present = ~np.isnan(x) if SPECS[name].optional else slice(None)
        if SPECS[name].optional:
            if present.any():
                sub = x[present]
                try:
                    _check_range(name, sub)
                except BatchParameterError as exc:
                    row = int(np.flatnonzero(present)[exc.row])
                    raise BatchParameterError(exc.message, row, name, exc.hint) from None
        else:
            _check_range(name, x)
        cols[name] = x
    # cross-checks of Parameters.__post_init__
    given = np.stack([~np.isnan(cols[k]) for k in ROAD_LOAD_NAMES])
    count = given.sum(axis=0)
    bad = np.flatnonzero((count > 0) & (count < 3))
    if bad.size:
        r = int(bad[0])
        have = [k for k, g in zip(ROAD_LOAD_NAMES, given[:, r]) if g]
        missing = [k for k, g in zip(ROAD_LOAD_NAMES, given[:, r]) if not g]
        raise BatchParameterError(
            f"road-load coefficients A, B and C go together: {', '.join(have)} given, "
            f"{', '.join(missing)} missing", r, missing[0])
    bad = np.flatnonzero((count == 3) & ~(0.5 * cols["air_density_kg_per_m3"] > 0))
    if bad.size:  # as Parameters.drag_area_m2: 0.5 rho must not underflow (MODEL.md 10)
        r = int(bad[0])
        raise BatchParameterError(f"{cols['air_density_kg_per_m3'][r]:g} kg/m3 is too small to "
                                  f"convert road_load_C_N_per_mps2 into a drag area", r,
                                  "air_density_kg_per_m3")
    _check_gears(cols)
    soc_min = 1.0 - cols["depth_of_discharge"]
    bad = np.flatnonzero(soc_min >= cols["soc_initial"])
    if bad.size:
        r = int(bad[0])
        raise BatchParameterError(
            f"SOC_min = 1 - depth_of_discharge = {soc_min[r]:g} must be below "
            f"soc_initial = {cols['soc_initial'][r]:g}", r, "depth_of_discharge")
    return ParameterTable(cols, tuple(raw), n)


def refuse_unknown_columns(raw, first_row, names, what: str = "parameter",
                           listing: str = "`xlsim params`") -> None:
    """A :class:`BatchParameterError` naming the first column of ``raw`` that is not in
    ``names`` (and its first row, ``first_row(name)``), with a did-you-mean."""
    import difflib

    for name in raw:
        if name not in names:
            near = difflib.get_close_matches(name, list(names), n=1)
            raise BatchParameterError(
                f"unknown {what} column {name!r}", first_row(name), name,
                hint=f"did you mean {near[0]}?" if near else f"{listing} lists the names")


def _check_gears(cols: Mapping[str, np.ndarray]) -> None:
    """Every row's gears as :class:`Parameters` checks them (:func:`xlsim.core.params.check_bev_gears`,
    once per distinct combination of the gear columns); BatchParameterError naming the first row
    refused and the column."""
    names = GEAR_RATIO_NAMES + GEAR_EFFICIENCY_NAMES
    rows = np.flatnonzero(np.any([~np.isnan(cols[k]) for k in EXTRA_GEAR_NAMES], axis=0))
    if rows.size == 0:
        return
    values = np.stack([cols[k][rows] for k in names], axis=1)
    absent = np.isnan(values)
    key = np.where(absent, -1.0, values)  # ratios and efficiencies are positive
    _, first = np.unique(np.concatenate([key, absent], axis=1), axis=0, return_index=True)
    for i in np.sort(first):
        gears = SimpleNamespace(**{k: None if absent[i, c] else float(values[i, c])
                                   for c, k in enumerate(names)})
        try:
            check_bev_gears(gears)
        except ParameterError as exc:
            raise BatchParameterError(exc.message, int(rows[i]), exc.where, exc.hint) from None


# ------------------------------------------------------------------------------------------------
# the kernel: one chunk of variants on one cycle, by the single run's own functions
# ------------------------------------------------------------------------------------------------

class _Machines:
    """The motor and generator maps of a batch (their axes are prepared and cached by
    :mod:`xlsim.physics.maps` on first use)."""

    def __init__(self, motor: MachineMap, generator: MachineMap):
        self.motor, self.generator = motor, generator


class _Variants(RoadLoadMixin):
    """Rows of a parameter table that agree on the road-load rows (all given or none) and on the
    number of gears, as a parameter set whose values are columns: what the single run's functions
    (:func:`xlsim.runs.simulate.per_second`, :func:`xlsim.runs.simulate.acceleration_for`, the road-load
    and gear properties of :class:`~xlsim.core.params.Parameters`) take for ``params``, so that they
    compute all the rows at once, variants (n, 1) against seconds (1, N).

    ``shape`` (n, 1) or (n,) is the shape of each value; with ``compact`` a value that is the same
    in every row is a float (it broadcasts for free: e.g. the motor speed is computed once per
    cycle when no variant changes the tire or the gears). An optional row that is empty in the
    group (road load, gears beyond ``n_gears``) is None, as in a single parameter set; an empty
    ``transmission_efficiency_g`` is gear 1's.
    """

    n_gears = ParameterMethods.n_gears
    gear_ratios = ParameterMethods.gear_ratios
    gear_efficiencies = ParameterMethods.gear_efficiencies
    soc_min = ParameterMethods.soc_min

    def __init__(self, cols: Mapping[str, np.ndarray], step_rule: str = "paper",
                 shape: str = "column", compact: bool = True):
        n = np.asarray(cols["mass_kg"]).size
        self.n = n
        self.step_rule = step_rule
        geared = any(not np.isnan(cols[k]).all() for k in EXTRA_GEAR_NAMES)
        # gear arrays (n_gears, n, 1) need the rows' axis: keep the driveline's columns whole
        whole = ("differential_ratio", "differential_efficiency") if geared else ()
        for name in NAMES:
            if SPECS[name].choices:
                continue
            x = np.asarray(cols[name], dtype=float)
            if SPECS[name].optional:
                if np.isnan(x).all():
                    setattr(self, name, None)
                    continue
                if name.startswith("transmission_efficiency_"):
                    x = np.where(np.isnan(x), cols["transmission_efficiency"], x)
            if compact and name not in whole and x.size and np.all(x == x[0]):
                setattr(self, name, float(x[0]))
            else:
                setattr(self, name, x.reshape(-1, 1) if shape == "column" else x)


def _gear_count(cols: Mapping[str, np.ndarray]) -> np.ndarray:
    """Gears of each row: 1 + the gear ratios 2 .. 4 given (validated without gaps)."""
    return 1 + sum(~np.isnan(cols[name]) for name in GEAR_RATIO_NAMES[1:])


def _groups(cols: Mapping[str, np.ndarray]):
    """(rows, columns of those rows) of the rows alike in road-load use and gear count; rows is
    ``slice(None)`` when all rows are alike."""
    key = _gear_count(cols) * 2 + ~np.isnan(cols["road_load_A_N"])
    if key.size == 0 or np.all(key == key[0]):
        yield slice(None), cols
        return
    for k in np.unique(key):
        rows = np.flatnonzero(key == k)
        yield rows, {name: v[rows] for name, v in cols.items()}


@dataclass(frozen=True)
class _PreparedCycle:
    name: str
    speed_mps: np.ndarray  # (N,) the cycle's speeds
    grade_rad: np.ndarray | None
    v: np.ndarray          # (1, N) evaluation speeds
    distance_km: float
    N: int
    step_rule: str = "paper"
    source: Any = None     # the cycle, to prepare it for another step rule
    top_speed_mps: float = 0.0


def prepare_cycle(cycle, step_rule: str = "paper") -> _PreparedCycle:
    """Per-cycle work done once for all variants (speeds, grade, distance, top speed).

    ``v`` holds the speeds at which the forces of each second are evaluated (MODEL.md 0: v_i for
    ``step_rule`` paper, (v_{i-1} + v_i)/2 for midpoint).
    """
    from ..physics import road_load

    if isinstance(cycle, _PreparedCycle):
        if cycle.step_rule == step_rule:
            return cycle
        cycle = cycle.source
    speed, grade = cycle_arrays(cycle)
    top = float(np.max(speed)) if speed.size else 0.0
    v = road_load.evaluation_speed_mps(speed, step_rule)
    return _PreparedCycle(getattr(cycle, "name", "cycle"), speed, grade, v[None, :],
                          float(road_load.cycle_distance_km(v)), v.size, step_rule, cycle, top)


def _resolved(cols: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The parameter columns per variant, as the kernel takes them (:class:`_Variants` resolves
    the road load and the gears with the properties of :class:`~xlsim.core.params.Parameters`)."""
    return dict(cols)


def _check_road_load_positive(r: Mapping[str, np.ndarray], top_speed_mps: float) -> None:
    """Refuse the first row whose road load A + B v + C v^2 goes negative below the cycle's top
    speed (MODEL.md 1; :meth:`xlsim.core.params.RoadLoadMixin.check_road_load_positive` per row)."""
    from ..core.params import NEGATIVE_ROAD_LOAD_HINT, negative_road_load_text
    from ..physics.road_load import negative_road_load_speed_mps

    for rows, cols in _groups(r):
        grp = _Variants(cols, shape="row", compact=False)
        a, b, c = (np.broadcast_to(x, (grp.n,)) for x in grp.road_load_coefficients)
        v = negative_road_load_speed_mps(a, b, c, top_speed_mps)
        bad = np.flatnonzero(~np.isnan(v))
        if bad.size:
            i = int(bad[0])
            row = i if isinstance(rows, slice) else int(rows[i])
            name = "road_load_B_N_per_mps" if grp.uses_road_load else "spin_loss_N_per_mps"
            raise BatchParameterError(negative_road_load_text(a[i], b[i], c[i], v[i],
                                                              top_speed_mps), row, name,
                                      NEGATIVE_ROAD_LOAD_HINT)


def acceleration_batch(r: Mapping[str, np.ndarray], motor_map: MachineMap, torque_scale=None,
                       grip=True):
    """0-60 mph runs of many variants (paper 2.6): :func:`xlsim.runs.simulate.acceleration_for` on the
    rows' columns (gears included), arrays (n, 60); ``grip`` False returns the machine's full
    force before the tire-grip limit (the times are the limited ones either way).

    Returns (t_0_60 (n,) with NaN where 60 mph is never reached, max force at this scale (n, 60),
    resisting force (n, 60), net force (n, 60)).
    """
    n = np.asarray(r["mass_kg"]).size
    t = np.empty(n)
    f_max, res, net = np.empty((n, 60)), np.empty((n, 60)), np.empty((n, 60))
    k_all = None if torque_scale is None else np.broadcast_to(
        np.asarray(torque_scale, dtype=float).reshape(-1), (n,))
    for rows, cols in _groups(r):
        grp = _Variants(cols, compact=False)
        k = None if k_all is None else k_all[rows].reshape(-1, 1)
        acc = acceleration_for(grp, motor_map, k)
        m = grp.n
        t[rows] = np.broadcast_to(acc.t_0_60_rows_s(), (m,))
        f_max[rows] = np.broadcast_to(acc.max_force_N if grip else acc.unlimited_force_N, (m, 60))
        res[rows] = np.broadcast_to(acc.rolling_N + acc.drag_N + acc.spin_N, (m, 60))
        net[rows] = np.broadcast_to(acc.net_force_N, (m, 60))
    return t, f_max, res, net


def _chunk_on_cycle(r: Mapping[str, np.ndarray], cyc: _PreparedCycle, machines: _Machines,
                    table, mode: str, t_0_60: np.ndarray, use_jit: bool = False
                    ) -> dict[str, np.ndarray]:
    """The summary of every variant of one chunk on one cycle (as :func:`simulate.summarise`):
    paper 2.1-2.4 by :func:`xlsim.runs.simulate.per_second` on the rows' columns, the battery of all
    rows by :func:`xlsim.physics.battery.battery_totals` (compiled with ``use_jit``), then
    :func:`_summary_columns`. Rows of another road-load use or gear count are a group each."""
    data = VehicleData(machines.motor, machines.generator, table)
    groups = list(_groups(r))
    if len(groups) == 1:
        return _group_on_cycle(r, cyc, data, mode, t_0_60, use_jit)
    n = np.asarray(r["mass_kg"]).size
    out: dict[str, np.ndarray] = {}
    for rows, cols in groups:
        res = _group_on_cycle(cols, cyc, data, mode, t_0_60[rows], use_jit)
        for k, v in res.items():
            if k not in out:
                out[k] = np.empty(n, dtype=v.dtype)
            out[k][rows] = v
    return out


def _group_on_cycle(r, cyc: _PreparedCycle, data: VehicleData, mode: str, t_0_60, use_jit):
    """:func:`_chunk_on_cycle` of rows alike in road-load use and gear count."""
    grp = _Variants(r, cyc.step_rule)
    n, N = grp.n, cyc.N
    fused = _fused.totals(grp, n, cyc.speed_mps, cyc.grade_rad, data) if use_jit else None
    if fused is not None:  # the compiled per-second loop (one gear): 2.1-2.5 and the sums
        out = _summary_columns(_Variants(r, shape="row", compact=False), cyc, data.battery, mode,
                               fused["P_T_W"], fused["ED_m_W"], fused["E_regen_W"],
                               fused["dQ_Ah"], fused["recharges"], fused["soc_end"],
                               fused["over"].astype(float), t_0_60)
        out["_suspect"] = _voltage_may_collapse(None, data.battery, grp.battery_voltage_V,
                                                np.maximum(fused["peak_power_W"], 0.0))
        return out
    cols = per_second(grp, cyc.speed_mps, cyc.grade_rad, data, lean=True)  # 2.1-2.4
    total = lambda key: np.broadcast_to(np.sum(cols[key], axis=-1), (n,))  # noqa: E731
    # 2.5 battery
    power = np.ascontiguousarray(np.broadcast_to(
        bat.battery_power_W(cols["ED_m_W"], cols["E_regen_W"], grp.aux_power_W), (n, N)))
    with np.errstate(all="ignore"):
        dq_total, recharges, soc_end = bat.battery_totals(
            power, data.battery, grp.battery_voltage_V, grp.battery_capacity_Ah,
            grp.soc_initial, grp.soc_min, compiled=use_jit)
    suspect = _voltage_may_collapse(power, data.battery, grp.battery_voltage_V)
    out = _summary_columns(_Variants(r, shape="row", compact=False), cyc, data.battery, mode,
                           total("P_T_W"), total("ED_m_W"), total("E_regen_W"), dq_total,
                           recharges, soc_end, total("over_capability"), t_0_60)
    out["_suspect"] = suspect
    return out


def _voltage_may_collapse(power, table, nominal_V, peak=None) -> np.ndarray:
    """Rows whose terminal voltage V_nom - dV might not stay positive (MODEL.md 10): dV bounded by
    the largest drop of the table up to the grid row at or above the row's peak discharge power
    (``peak``, W, when the caller has it: max(max_i P_i, 0) of each row).
    Those rows are checked by the single-run engine (which refuses them naming the parameter)."""
    pax = np.asarray(table.power_W, dtype=float)
    row_max = np.maximum.accumulate(np.max(np.asarray(table.voltage_drop_V, float), axis=1))
    if peak is None:
        peak = np.max(np.maximum(power, 0.0), axis=1)
    idx = np.minimum(np.searchsorted(pax, peak, side="left"), pax.size - 1)
    return ~(np.broadcast_to(np.asarray(nominal_V, float).reshape(-1), peak.shape)
             - row_max[idx] > 0)


ALWAYS_DEFINED = ("distance_km", "dQ_total_Ah", "SCL_kWh", "seconds_over_capability")
"""Summary columns that are never undefined (NaN); NaN there means the inputs broke the run."""


DEFINED_WITH_DISTANCE = ("ED_T_MJ_per_100km", "ED_m_MJ_per_100km", "E_regen_MJ_per_100km",
                         "ED_el_MJ_per_100km", "ED_el_kWh_per_100km", "ED_f_MJ_per_100km")
"""Summary columns that are defined (not NaN) whenever the cycle covers a distance."""


def _broken(res: Mapping[str, np.ndarray], has_distance: bool) -> np.ndarray:
    """Rows with an infinite value anywhere, or NaN where a single run never gives None."""
    bad = np.zeros(np.asarray(res["dQ_total_Ah"]).shape, dtype=bool)
    for k in RESULT_KEYS:
        x = np.asarray(res[k], float)
        bad |= np.isinf(x)
        if k in ALWAYS_DEFINED or (has_distance and k in DEFINED_WITH_DISTANCE):
            bad |= np.isnan(x)
    return bad


def _refuse_like_single_runs(pt: "ParameterTable", rows, cyc: _PreparedCycle, data, mode,
                             out: dict) -> None:
    """Run the suspect ``rows`` with :func:`xlsim.runs.simulate.simulate`: a row it refuses
    (MODEL.md 10: non-finite or meaningless results) is refused naming the row and the
    parameter; otherwise its values are the single run's (finite or NaN where undefined)."""
    from .simulate import simulate

    for i in rows:
        i = int(i)
        try:
            s = simulate(pt.parameters(i), cyc.source, data, mode).summary
        except ParameterError as exc:
            raise BatchParameterError(exc.message, i, exc.where, exc.hint) from None
        for k in RESULT_KEYS:
            out[k][i] = np.nan if s[k] is None else s[k]


def _summary_columns(r, cyc, table, mode, p_t_sum, ed_m_sum, e_regen_sum, dq_total, recharges,
                     soc_end, over_sum, t_0_60) -> dict[str, np.ndarray]:
    """The summary's columns: :func:`xlsim.runs.simulate.summary_columns` (the single run's), NaN
    where a single run gives None."""
    n = dq_total.size
    values, defined = summary_columns(r, cyc.distance_km, p_t_sum, ed_m_sum, e_regen_sum,
                                      dq_total, recharges, soc_end, over_sum, t_0_60, table, mode)
    out = {}
    for key in RESULT_KEYS:
        val = np.broadcast_to(np.asarray(values[key]), (n,))
        out[key] = val.astype(np.int64) if key in INT_KEYS else np.where(
            defined[key], val, np.nan).astype(float)
    return out


# ------------------------------------------------------------------------------------------------
# public API
# ------------------------------------------------------------------------------------------------

def _cycles(cycles) -> list:
    from ..core.cycles import load_cycles

    return load_cycles(cycles)


def _data_for(preset: str, data):
    if data is not None:
        return data
    from ..powertrain.presets import get_preset
    from .simulate import default_data

    return default_data(get_preset(preset).battery_table)


def chunk_rows(N: int, chunk_elements: int | None = None) -> int:
    """Variants per chunk for a cycle of N seconds."""
    return max(1, int((chunk_elements or DEFAULT_CHUNK_ELEMENTS) // max(N, 1)))


def summaries(table, cycle, *, preset: str = "compact", mode: str = "cd", data=None,
              chunk_elements: int | None = None, progress: Callable[[int], None] | None = None,
              jit: bool | None = None) -> dict[str, np.ndarray]:
    """Summary columns (:data:`RESULT_KEYS`) of every variant of ``table`` on one cycle.

    The core of :func:`run_batch`, without pandas: a dict of arrays of length n (NaN = None).
    ``progress(k)`` is called after each chunk with the number of variants it held. ``jit``: use
    the compiled battery of :mod:`xlsim.runs.jit` (None: when numba is available and not
    turned off, :func:`xlsim.runs.jit.batch_default`; True still needs numba).
    """
    use_jit = _jit.batch_default() if jit is None else (bool(jit) and _jit.available())
    keep_freed_memory()
    from .simulate import MODES

    if mode not in MODES:
        raise XlsimError(f"unknown mode {mode!r}: expected 'cd' (charge depleting) or 'cs' "
                         f"(charge sustaining)", where="mode")
    pt = parameter_table(table, preset)
    data = _data_for(preset, data)
    cyc = cycle if isinstance(cycle, _PreparedCycle) else prepare_cycle(_cycles(cycle)[0])
    machines = _Machines(data.motor, data.generator)
    r_all = _resolved(pt.columns)
    _check_road_load_positive(r_all, cyc.top_speed_mps)
    from .simulate import tire_radius_overflows

    bad = np.flatnonzero(tire_radius_overflows(r_all["differential_ratio"], r_all["tire_radius_m"],
                                               cyc.top_speed_mps))
    if bad.size:  # refused as the single run refuses it (MODEL.md 10)
        _refuse_like_single_runs(pt, bad[:1], cyc, data, mode, {k: np.empty(pt.n)
                                                                for k in RESULT_KEYS})
    with np.errstate(all="ignore"):  # rows with non-finite values are refused below
        t_all = acceleration_batch(r_all, data.motor)[0] if pt.n else np.empty(0)
    out = {k: np.empty(pt.n, dtype=np.int64 if k in INT_KEYS else float) for k in RESULT_KEYS}
    if chunk_elements is None and use_jit and bool(np.all(_gear_count(r_all) == 1)):
        chunk_elements = FUSED_CHUNK_ELEMENTS  # the fused loop's chunks hold no per-second arrays
    step = chunk_rows(cyc.N, chunk_elements or (None if use_jit else NUMPY_CHUNK_ELEMENTS))
    rules = pt.columns["step_rule"]
    for code in np.unique(rules):  # the variants of each step rule (MODEL.md 0) on its own speeds
        rule = SPECS["step_rule"].choices[int(code)]
        rows = np.flatnonzero(rules == code)
        whole = rows.size == pt.n
        cyc_rule = prepare_cycle(cyc, rule)
        for s in range(0, rows.size, step):
            sl = slice(s, min(s + step, pt.n)) if whole else rows[s:s + step]
            r = {k: v[sl] for k, v in r_all.items()}
            with np.errstate(all="ignore"):
                res = _chunk_on_cycle(r, cyc_rule, machines, data.battery, mode, t_all[sl],
                                      use_jit)
            for k in RESULT_KEYS:
                out[k][sl] = res[k]
            suspect = res["_suspect"] | _broken(res, cyc_rule.distance_km > 0)
            if suspect.any():
                index = np.arange(pt.n)[sl]
                _refuse_like_single_runs(pt, index[suspect], cyc_rule, data, mode, out)
            if progress is not None:
                progress(min(step, rows.size - s))
    return out


def _frame(pt: ParameterTable, cycle_names: list[str], per_cycle: list[dict], as_frame: bool):
    """Variant-major rows: parameters, cycle, summary columns."""
    n, m = pt.n, len(cycle_names)
    out: dict[str, np.ndarray] = {}
    for name in pt.given:
        col = pt.columns[name]
        out[name] = np.repeat(words_of(name, col) if SPECS[name].choices else col, m)
    out["cycle"] = np.tile(np.array(cycle_names, dtype=object), n)
    for key in RESULT_KEYS:
        stacked = np.stack([pc[key] for pc in per_cycle], axis=1) if m else np.empty((n, 0))
        out[key] = stacked.reshape(-1)
    if not as_frame:
        return out
    import pandas as pd

    return pd.DataFrame(out)


def run_batch(table, cycles, *, preset: str = "compact", mode: str = "cd", data=None,
              chunk_elements: int | None = None, progress: Callable[[int], None] | None = None,
              as_frame: bool = True, jit: bool | None = None):
    """Drive every variant of ``table`` through every cycle, vectorised across variants.

    Parameters
    ----------
    table : DataFrame, dict of array-likes, list of dicts or :class:`ParameterTable`
        One row per variant, columns named like the parameters (any subset); the rest, and missing
        cells, take the ``preset``'s values. Validated by :func:`parameter_table`.
    cycles : cycle name, comma-separated names, :class:`xlsim.core.cycles.Cycle`, or a list of these
    preset : str
        Preset of the missing values and of the battery table (its ``battery_table``).
    mode : "cd" or "cs"
    data : VehicleData, optional
        Tables to use instead of the preset's defaults.
    chunk_elements : int, optional
        Variants x seconds per chunk (default :data:`DEFAULT_CHUNK_ELEMENTS`, on the numpy path
        :data:`NUMPY_CHUNK_ELEMENTS`); bounds memory.
    progress : callable, optional
        Called with the number of variants finished after each chunk (once per cycle).
    as_frame : bool
        Return a pandas DataFrame (default) or a dict of numpy arrays.
    jit : bool, optional
        Use the compiled battery recursion (numba, the ``xlsim[fast]`` extra). Default: when numba
        is installed, unless ``XLSIM_JIT=0`` or :func:`xlsim.runs.jit.enable` ``(False)``.

    Returns
    -------
    One row per variant and cycle, variant-major in input order: the input's parameter columns,
    ``cycle``, then :data:`RESULT_KEYS`; NaN where ``simulate`` gives None.
    """
    pt = parameter_table(table, preset)
    cyc_objs = _cycles(cycles)
    data = _data_for(preset, data)
    per_cycle = []
    for cy in cyc_objs:
        per_cycle.append(summaries(pt, prepare_cycle(cy), preset=preset, mode=mode, data=data,
                                   chunk_elements=chunk_elements, progress=progress, jit=jit))
    return _frame(pt, [getattr(c, "name", "cycle") for c in cyc_objs], per_cycle, as_frame)


def _shifted(exc: BatchParameterError, offset: int) -> BatchParameterError:
    """``exc`` with its row counted from the start of the whole table, not of its chunk."""
    if exc.row is None or offset == 0:
        return exc
    return BatchParameterError(exc.message, exc.row + offset, exc.column, exc.hint)


def _table_chunks(table, size: int, names: Mapping | None = None):
    """``table`` (as :func:`parameter_table` takes it, or an iterator of such tables) as
    consecutive raw chunks of at most ``size`` rows, each with the column names of the whole
    table (of a list of dicts: the keys that are in ``names``, default the BEV parameters);
    validation is left to :func:`parameter_table`, chunk by chunk."""
    if isinstance(table, ParameterTable):
        for s in range(0, table.n, size) if table.n else (0,):
            yield table.subset(slice(s, s + size)), table.given
        return
    if hasattr(table, "columns") and hasattr(table, "iloc"):  # pandas DataFrame
        given = tuple(str(c) for c in table.columns)
        for s in range(0, len(table), size) if len(table) else (0,):
            yield table.iloc[s:s + size], given
        return
    if isinstance(table, Mapping):
        cols, n, _ = _raw_columns(table)  # one length for all columns, checked once
        for s in range(0, n, size) if n else (0,):
            yield {k: v[s:s + size] for k, v in cols.items()}, tuple(cols)
        return
    if isinstance(table, Sequence) and not isinstance(table, (str, bytes)):
        known = SPECS if names is None else names
        names: dict[str, None] = {}  # the columns in order of first appearance
        for row in table:
            if isinstance(row, Mapping):
                names.update((str(k), None) for k in row if str(k) in known)
        for s in range(0, len(table), size) if len(table) else (0,):
            yield table[s:s + size], tuple(names)  # an unknown name: refused in its chunk
        return
    if hasattr(table, "__iter__") and not isinstance(table, (str, bytes)):
        for part in table:  # already chunks: taken as they come
            yield part, None
        return
    _raw_columns(table)  # the error that names what was expected
    raise AssertionError("unreachable")  # pragma: no cover


raw_columns = _raw_columns
"""The columns of a table as :func:`parameter_table` reads it (DataFrame, dict of array-likes,
list of dicts), its row count, and the first row of each column: for other powertrains' batches
(:mod:`xlsim.runs.batch_icv`)."""
table_chunks = _table_chunks
"""A table as consecutive raw chunks (see :func:`iter_batch`): for :mod:`xlsim.runs.batch_icv`."""


def iter_batch(table, cycles, *, preset: str = "compact", mode: str = "cd", data=None,
               chunk_size: int | None = None, chunk_elements: int | None = None,
               progress: Callable[[int], None] | None = None, jit: bool | None = None,
               base: Parameters | None = None):
    """:func:`run_batch`, streamed: yields the result chunk by chunk, for tables too large to
    hold, or to write as they come (:func:`run_batch_to`).

    ``table`` is any table :func:`run_batch` takes, or an iterable of such tables (e.g. chunks read
    from a file), taken as they come. Each item yielded is a dict of numpy arrays like
    ``run_batch(..., as_frame=False)`` for ``chunk_size`` consecutive variants (default
    :data:`xlsim.runs.batch_stream.DEFAULT_CHUNK_VARIANTS`; the last chunk may be shorter; an empty
    table yields one empty chunk), variant-major; concatenated they are exactly
    ``run_batch``'s columns. Each chunk is validated (:func:`parameter_table`, with ``base``
    instead of the preset's values if given) just before it is computed: a bad value raises
    :class:`BatchParameterError` with the row counted from the start of the whole table, after
    the earlier chunks were yielded. Memory is bounded by the chunk, not by the table.
    """
    from .batch_stream import DEFAULT_CHUNK_VARIANTS

    size = int(chunk_size or DEFAULT_CHUNK_VARIANTS)
    if size < 1:
        raise XlsimError(f"expected a positive number of variants, got {chunk_size}",
                         where="chunk_size")
    from .simulate import MODES

    if mode not in MODES:
        raise XlsimError(f"unknown mode {mode!r}: expected 'cd' (charge depleting) or 'cs' "
                         f"(charge sustaining)", where="mode")
    cyc_objs = _cycles(cycles)
    data = _data_for(preset, data)
    prepared = [prepare_cycle(c) for c in cyc_objs]
    names = [getattr(c, "name", "cycle") for c in cyc_objs]

    def run(pt):
        return _frame(pt, names, [summaries(pt, c, preset=preset, mode=mode, data=data,
                                            chunk_elements=chunk_elements, progress=progress,
                                            jit=jit) for c in prepared], False)

    yield from stream_tables(_table_chunks(table, size),
                             lambda raw: parameter_table(raw, preset, base=base),
                             lambda pt, given: ParameterTable(pt.columns, given, pt.n), run)


def stream_tables(parts, vet, with_given, run):
    """The loop of a streamed batch (:func:`iter_batch`, :func:`xlsim.runs.batch_icv.iter_batch_icv`):
    for each raw chunk of ``parts`` (``(raw, column names of the whole table or None)``, as
    :func:`table_chunks` yields them), ``vet(raw)`` -> a table with ``.given`` and ``.n``,
    ``with_given(table, names)`` -> the table with those column names, ``run(table)`` -> the
    chunk's result, yielded. A :class:`BatchParameterError` is raised with its row counted from
    the start of the whole table; a chunk with other columns than the first is refused."""
    start, given = 0, None
    for raw, raw_given in parts:
        try:
            pt = vet(raw)
        except BatchParameterError as exc:
            raise _shifted(exc, start) from None
        if raw_given is not None:  # the whole table's columns, even those a chunk lacks
            pt = with_given(pt, tuple(raw_given))
        if given is None:
            given = pt.given
        elif set(pt.given) != set(given):
            raise BatchParameterError(f"this chunk has the columns {', '.join(pt.given)}, the "
                                      f"first had {', '.join(given)}", start, None)
        pt = with_given(pt, given)
        try:
            out = run(pt)
        except BatchParameterError as exc:
            raise _shifted(exc, start) from None
        yield out
        start += pt.n


def run_batch_to(path, table, cycles, **options) -> int:
    """:func:`iter_batch` written to ``path`` (``.csv`` or ``.parquet``) as the chunks come,
    atomically (:func:`xlsim.runs.batch_stream.write_chunks`: no file at ``path``, or the old one
    untouched, if any chunk fails); returns the number of rows written. ``options`` are those of
    :func:`iter_batch`. The columns are :func:`run_batch`'s."""
    from .batch_stream import check_result_target, write_chunks

    check_result_target(path, where="path")
    return write_chunks(path, iter_batch(table, cycles, **options), where="path")


def _dask_chunk(cols: dict, cycles: list, preset: str, mode: str, data, chunk_elements):
    """One chunk of variants on a dask worker: {cycle index: summary columns}."""
    pt = ParameterTable(cols, (), next(iter(cols.values())).size)
    return [summaries(pt, prepare_cycle(c), preset=preset, mode=mode, data=data,
                      chunk_elements=chunk_elements) for c in cycles]


DASK_CONNECT_TIMEOUT_S = 10.0
"""How long ``--dask ADDRESS`` waits for the scheduler before it says it cannot reach it, s."""
DASK_NO_WORKER_TIMEOUT_S = 30.0
"""How long a distributed run waits with no worker connected (all killed) before it gives up, s."""
DASK_POLL_S = 0.5
"""How often a distributed run looks at its futures and at the workers, s."""


def _dask_fault(exc: BaseException) -> str:
    """One line about an exception of dask's machinery: its type and the first line of its text."""
    lines = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {lines[0][:160]}" if lines else type(exc).__name__


def run_batch_dask(table, cycles, *, preset: str = "compact", mode: str = "cd", data=None,
                   address: str | None = None, client=None, workers: int | None = None,
                   chunk_size: int | None = None, chunk_elements: int | None = None,
                   progress: Callable[[int], None] | None = None, as_frame: bool = True):
    """:func:`run_batch` distributed with dask.distributed (the optional extra ``xlsim[dask]``).

    Give an existing ``client``, a scheduler ``address`` (``tcp://host:8786``), or ``workers`` to
    start a LocalCluster on loopback with that many single-threaded worker processes. The variants
    are split into chunks of ``chunk_size`` rows (default: about four chunks per worker), each chunk
    runs all cycles on one worker, and the results are put back in input order: the same table as
    :func:`run_batch`. Workers need xlsim importable (installed, or the same source tree for a
    LocalCluster).

    Failures are one line each: a scheduler that cannot be reached within
    :data:`DASK_CONNECT_TIMEOUT_S` is an :class:`~xlsim.core.errors.XlsimError` (exit status 2) naming
    the address; a chunk whose worker died (dask's ``KilledWorker``: killed, out of memory) is
    submitted once more, and a second death, no worker left for :data:`DASK_NO_WORKER_TIMEOUT_S`,
    or a lost scheduler connection is a :class:`~xlsim.core.errors.ClusterError` (exit status 3)
    naming the cause. Nothing is returned (or written) for a failed run.
    """
    pt = parameter_table(table, preset)
    cyc_objs = _cycles(cycles)
    data = _data_for(preset, data)
    with _dask_session(address, client, workers) as (client, where, wait, KilledWorker):
        parts = _run_dask_chunks(client, pt, cyc_objs, preset, mode, data, chunk_size,
                                 chunk_elements, progress, where, wait, KilledWorker)
    return _frame(pt, [getattr(c, "name", "cycle") for c in cyc_objs],
                  _dask_per_cycle(parts, len(cyc_objs)), as_frame)


def _dask_per_cycle(parts: dict, n_cycles: int) -> list[dict]:
    """The chunks' results ({first row: [per cycle: columns]}) in row order, per cycle."""
    per_cycle = []
    starts = sorted(parts)
    for ci in range(n_cycles):
        per_cycle.append({k: np.concatenate([parts[s][ci][k] for s in starts]) if starts else
                          np.empty(0, dtype=np.int64 if k in INT_KEYS else float)
                          for k in RESULT_KEYS})
    return per_cycle


@contextlib.contextmanager
def _dask_session(address: str | None, client, workers: int | None):
    """``(client, where, wait, KilledWorker)`` for a distributed run (see
    :func:`run_batch_dask`): the given client, or one connected to ``address``, or a LocalCluster
    of ``workers`` processes, closed at the end; a lost connection inside becomes a
    :class:`~xlsim.core.errors.ClusterError`."""
    try:
        from dask.distributed import Client, LocalCluster, wait
        from distributed.scheduler import KilledWorker
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise XlsimError("distributed runs need dask: pip install 'xlsim[dask]'",
                         where="--dask") from exc
    import logging

    from ..core.errors import ClusterError

    where = "--dask" if address else "--workers"
    own_cluster = own_client = None
    try:
        if client is None:
            if address:
                try:
                    own_client = client = Client(address, timeout=DASK_CONNECT_TIMEOUT_S)
                except (OSError, TimeoutError, ValueError) as exc:
                    raise XlsimError(
                        f"scheduler unreachable: cannot connect to the dask scheduler at "
                        f"{address} within {DASK_CONNECT_TIMEOUT_S:g} s ({_dask_fault(exc)})",
                        where="--dask", hint="start it (dask scheduler) or check the address, "
                                             "e.g. tcp://127.0.0.1:8786") from None
            else:
                try:
                    own_cluster = LocalCluster(n_workers=int(workers or 1), threads_per_worker=1,
                                               processes=True, host="127.0.0.1",
                                               dashboard_address=None,
                                               silence_logs=logging.CRITICAL)
                    own_client = client = Client(own_cluster)
                except (OSError, TimeoutError, RuntimeError) as exc:
                    raise ClusterError(f"could not start a local dask cluster of {workers or 1} "
                                       f"worker(s) ({_dask_fault(exc)})", where=where) from None
        try:
            yield client, where, wait, KilledWorker
        except XlsimError:
            raise
        except (OSError, TimeoutError) as exc:  # CommClosedError is an OSError
            raise ClusterError(f"lost the connection to the dask scheduler "
                               f"({_dask_fault(exc)})", where=where) from None
    finally:
        for closing in (own_client, own_cluster):
            if closing is not None:
                try:
                    closing.close()
                except Exception:  # noqa: BLE001 - closing a broken cluster must not hide why
                    pass


def iter_batch_dask(table, cycles, *, preset: str = "compact", mode: str = "cd", data=None,
                    address: str | None = None, client=None, workers: int | None = None,
                    chunk_size: int | None = None, chunk_elements: int | None = None,
                    progress: Callable[[int], None] | None = None, base: Parameters | None = None):
    """:func:`run_batch_dask`, streamed like :func:`iter_batch`: yields the result in row order,
    a group of chunks at a time, holding only that group.

    The table (or iterable of tables) is read in groups of four tasks per worker; each group is
    validated (rows counted from the start of the whole table), split into tasks of
    ``chunk_size`` rows (default: four tasks per worker, at most
    :data:`xlsim.runs.batch_stream.DEFAULT_CHUNK_VARIANTS` rows each), run on the cluster as
    :func:`run_batch_dask` runs its chunks (a task whose worker died is run once more), and
    yielded. A small table is thus one group, split exactly as :func:`run_batch_dask` splits it.
    """
    from .batch_stream import DEFAULT_CHUNK_VARIANTS

    cyc_objs = _cycles(cycles)
    data = _data_for(preset, data)
    names = [getattr(c, "name", "cycle") for c in cyc_objs]

    def groups(group_rows: int):
        """Validated tables of about ``group_rows`` rows (parts of an iterable are joined)."""
        start, buf = 0, []
        for raw, raw_given in _table_chunks(table, group_rows):
            try:
                pt = parameter_table(raw, preset, base=base)
            except BatchParameterError as exc:
                raise _shifted(exc, start) from None
            if raw_given is not None:
                pt = ParameterTable(pt.columns, tuple(raw_given), pt.n)
            start += pt.n
            buf.append(pt)
            if sum(p.n for p in buf) >= group_rows:
                yield _joined(buf)
                buf = []
        if buf:
            yield _joined(buf)

    with _dask_session(address, client, workers) as (client, where, wait, KilledWorker):
        nworkers = max(1, len(client.scheduler_info().get("workers", {})))
        tasks = 4 * nworkers
        start = 0
        for pt in groups(tasks * int(chunk_size or DEFAULT_CHUNK_VARIANTS)):
            size = chunk_size or max(1, math.ceil(pt.n / tasks))
            try:
                parts = _run_dask_chunks(client, pt, cyc_objs, preset, mode, data, size,
                                         chunk_elements, progress, where, wait, KilledWorker)
            except BatchParameterError as exc:
                raise _shifted(exc, start) from None
            yield _frame(pt, names, _dask_per_cycle(parts, len(cyc_objs)), False)
            start += pt.n


def _joined(tables: list[ParameterTable]) -> ParameterTable:
    """Consecutive validated tables (the same columns) as one."""
    if len(tables) == 1:
        return tables[0]
    cols = {k: np.concatenate([t.columns[k] for t in tables]) for k in tables[0].columns}
    return ParameterTable(cols, tables[0].given, sum(t.n for t in tables))


def _run_dask_chunks(client, pt, cyc_objs, preset, mode, data, chunk_size, chunk_elements,
                     progress, where, wait, KilledWorker) -> dict:
    """Submit the chunks, collect them in any order ({first row: result}); a chunk whose worker
    died is submitted once more (see :func:`run_batch_dask`)."""
    import os
    import time
    from concurrent.futures import CancelledError

    import xlsim

    from ..core.errors import ClusterError

    src = os.path.dirname(os.path.dirname(os.path.abspath(xlsim.__file__)))

    def add_path(path=src):  # nested: pickled by value, runs before xlsim is importable
        import sys

        if path not in sys.path and os.path.isdir(os.path.join(path, "xlsim")):
            sys.path.insert(0, path)

    client.run(add_path)
    nworkers = max(1, len(client.scheduler_info().get("workers", {})))
    if chunk_size is None:
        chunk_size = max(1, math.ceil(pt.n / (4 * nworkers)))

    def submit(s):
        # the cycles and tables travel with each task (not scattered: data scattered to a worker
        # that dies is lost with it, and every task that needs it is cancelled)
        cols = {k: v[s:s + chunk_size] for k, v in pt.columns.items()}
        return client.submit(_dask_chunk, cols, cyc_objs, preset, mode, data, chunk_elements,
                             pure=False)

    pending = {submit(s): s for s in range(0, pt.n, chunk_size)}
    retried: set[int] = set()
    parts: dict[int, object] = {}
    no_workers_since = None
    while pending:
        try:
            done, _ = wait(list(pending), timeout=DASK_POLL_S, return_when="FIRST_COMPLETED")
        except TimeoutError:  # nothing finished within the poll
            done = set()
        except CancelledError:  # a future cancelled by the scheduler (lost with a worker)
            done = {f for f in pending if f.status in ("cancelled", "lost", "error")}
        for f in done:
            s = pending.pop(f)
            try:
                if f.status in ("cancelled", "lost"):
                    raise CancelledError(f"the task {f.key} was cancelled")
                parts[s] = f.result()
            except BatchParameterError as exc:  # a row the chunk refused, counted in the table
                raise _shifted(exc, s) from None
            except (KilledWorker, CancelledError) as exc:
                last = min(s + chunk_size, pt.n)
                rows = f"variant {s + 1}" if last == s + 1 else f"variants {s + 1} to {last}"
                if s in retried:
                    raise ClusterError(f"worker lost: the dask worker running {rows} died twice "
                                       f"(killed, or out of memory; dask: "
                                       f"{type(exc).__name__})",
                                       where=where,
                                       hint="give the workers more memory or use a smaller "
                                            "--chunk-size") from None
                retried.add(s)
                pending[submit(s)] = s
                continue
            if progress is not None:
                progress(min(chunk_size, pt.n - s) * len(cyc_objs))
        if pending and not done:
            if client.scheduler_info().get("workers"):
                no_workers_since = None
            elif no_workers_since is None:
                no_workers_since = time.monotonic()
            elif time.monotonic() - no_workers_since > DASK_NO_WORKER_TIMEOUT_S:
                raise ClusterError(f"worker lost: no dask worker has been connected for "
                                   f"{DASK_NO_WORKER_TIMEOUT_S:g} s ({len(pending)} chunk(s) "
                                   f"not done): every worker was killed or stopped",
                                   where=where, hint="restart the workers and run again")
    return parts


# ------------------------------------------------------------------------------------------------
# resizing
# ------------------------------------------------------------------------------------------------

RESIZE_KEYS = ("target_t_0_60_s", "t_0_60_before_s", "motor_torque_scale_before",
               "motor_torque_scale", "t_0_60_after_s", "tolerance_s")
"""Columns of :func:`resize_batch`, the keys of :meth:`xlsim.runs.simulate.Resizing.to_dict`."""


def resize_batch(changed, baseline=None, *, target_t_0_60_s=None, preset: str = "compact",
                 data=None, tolerance_s: float | None = None, max_iterations: int = 200,
                 as_frame: bool = True):
    """Motor resizing (paper 2.6) of many variants at once: :func:`xlsim.runs.simulate.resize_motor` per
    row, vectorised (the same bracketing and safeguarded Newton steps on all rows together).

    ``changed`` is a parameter table; the target of each row is the 0-60 time of ``baseline`` (a
    :class:`Parameters`, or a table with one row or one row per variant) or ``target_t_0_60_s``
    (a number or one per variant). Raises :class:`PerformanceError` naming the first row that
    cannot be resized. Returns the columns :data:`RESIZE_KEYS`.
    """
    data = _data_for(preset, data)
    tol = DEFAULT_RESIZE_TOLERANCE_S if tolerance_s is None else float(tolerance_s)
    pt = parameter_table(changed, preset)
    n = pt.n
    r = pt.columns
    if target_t_0_60_s is None:
        if baseline is None:
            raise ValueError("give a baseline vehicle or target 0-60 mph times")
        if isinstance(baseline, Parameters):
            bt = parameter_table({k: [v] for k, v in baseline.to_dict().items()}, preset)
        else:
            bt = parameter_table(baseline, preset)
        if bt.n not in (1, n):
            raise ParameterError(f"the baseline table has {bt.n} rows, expected 1 or {n}",
                                 where="baseline")
        target = acceleration_batch(bt.columns, data.motor)[0]
        bad = np.flatnonzero(np.isnan(target))
        if bad.size:
            raise PerformanceError("the baseline vehicle never reaches 60 mph: there is no 0-60 "
                                   "time to restore", where=f"baseline row {int(bad[0])}")
        target = np.broadcast_to(target, (n,)).astype(float)
    else:
        target = np.broadcast_to(np.asarray(target_t_0_60_s, dtype=float), (n,)).astype(float)
        bad = np.flatnonzero(~(target > 0))
        if bad.size:
            raise PerformanceError(f"the target 0-60 mph time must be positive, got "
                                   f"{target[bad[0]]:g}", where=f"row {int(bad[0])}")
    before = acceleration_batch(r, data.motor)[0]
    _, f1, res, _ = acceleration_batch(r, data.motor, torque_scale=np.ones(n), grip=False)
    inertial = (r["mass_kg"] * (1.0 + r["rotational_inertia_factor"]))[:, None]
    grip = grip_force_N(r["mass_kg"], r["tire_friction_coefficient"],
                        r["driven_axle_load_share"])
    try:
        k = goal_seek_rows(target, f1, res, inertial, tol, max_iterations,
                           np.reshape(grip, (-1, 1)) if np.isfinite(grip).any() else math.inf)
    except GoalSeekError as exc:
        raise PerformanceError(str(exc), where=f"row {exc.row}") from None
    after = acceleration_batch(r, data.motor, torque_scale=k)[0]
    out = {"target_t_0_60_s": target, "t_0_60_before_s": before,
           "motor_torque_scale_before": pt.columns["motor_torque_scale"].copy(),
           "motor_torque_scale": k, "t_0_60_after_s": after, "tolerance_s": np.full(n, tol)}
    if not as_frame:
        return out
    import pandas as pd

    return pd.DataFrame(out)
