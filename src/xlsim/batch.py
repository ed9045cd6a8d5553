"""Batch runs: many vehicle variants through one or more cycles, vectorised across variants.

A *parameter table* has one row per variant and one column per engine parameter (any subset of
:data:`xlsim.params.PARAMETERS`; the rest take the preset's values). It may be a pandas DataFrame,
a dict of array-likes or a list of dicts. :func:`run_batch` drives every variant through every
cycle and returns one row per (variant, cycle), variant-major in input order (variant 0 on each
cycle in the order given, then variant 1, ...), with the variant's parameter columns, a ``cycle``
column and the summary columns named exactly like the keys of ``xlsim run --json``
(:data:`xlsim.result.SUMMARY_KEYS`).

How it is computed (the same model as :func:`xlsim.simulate.simulate`, MODEL.md 1-6):

* every per-second quantity of paper 2.1-2.4 is one numpy expression over an array of shape
  (variants, seconds); a parameter that is the same for the whole chunk stays a scalar, so e.g. the
  motor speed is computed once per cycle when no variant changes the tire or the gears;
* the motor and generator maps share their axes in the default data, so one bilinear lookup serves
  both (motor where T_B > 0, generator where T_B < 0); the regular grids are looked up by
  arithmetic instead of a binary search;
* the battery (paper 2.5) is sequential in time, not across variants: the fixed-point iteration on
  the state-of-charge trace of :func:`xlsim.physics.battery.simulate_battery` runs on all variants
  at once (a cumulative sum along time), each variant stopping at its own convergence; a variant
  whose battery is recharged inside the cycle (or does not converge) is recomputed alone by the
  1-D :func:`~xlsim.physics.battery.simulate_battery`;
* with numba installed (the ``xlsim[fast]`` extra; not turned off by ``XLSIM_JIT=0`` or
  ``xlsim.physics.jit.enable(False)``), the battery runs instead as the compiled second-by-second
  recursion of :mod:`xlsim.physics.jit` on all variants (recharges included, no 1-D fallback),
  and the machine-map lookups at known cells are compiled too; the rest stays numpy;
* variants are processed in chunks bounding the memory (:data:`DEFAULT_CHUNK_ELEMENTS`).

The results equal single runs to about 1e-14 relative (tests/test_batch.py checks 1e-12 on random
variants). Values that ``simulate`` reports as None (range in charge sustaining mode, t_0_60_s when
60 mph is never reached, per-100-km values of a cycle without distance) are NaN in the table and
empty cells in CSV output. The per-second traces and the user warnings of single runs are not kept.

Missing values (None, NaN or an empty string) in a table cell mean "the preset's value".

``step_rule`` (MODEL.md 0) is a column of words (``paper``, ``midpoint``; stored as codes in a
:class:`ParameterTable` and written back as words): the variants of each rule run together on the
cycle's speeds for that rule. Rows whose results would not be finite (MODEL.md 10) are run by the
single-run engine, which refuses them naming the row and the parameter.

One gear only: a variant with gears 2 .. 4 (``transmission_ratio_2`` ..., docs/gears.md) is
refused with a :class:`BatchParameterError` naming its row and column; run multi-gear BEVs one by
one with :func:`xlsim.simulate.simulate`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .cycles import cycle_arrays
from .errors import ParameterError, PerformanceError, XlsimError
from .params import (EXTRA_GEAR_NAMES, GRAVITY_MPS2, MJ_PER_KWH, MPH_MPS, NAMES, ROAD_LOAD_NAMES,
                     SPECS, Parameters)
from .physics import battery as bat
from .physics import jit as _jit
from .physics.maps import RAD_PER_S_PER_RPM, MachineMap
from .physics.performance import DEFAULT_RESIZE_TOLERANCE_S, MEAN_SPEED_MPS
from .result import SUMMARY_KEYS

RESULT_KEYS: tuple[str, ...] = tuple(k for k in SUMMARY_KEYS if k != "cycle")
"""Summary columns of a batch result (the keys of ``xlsim run --json`` less ``cycle``)."""

INT_KEYS = ("recharges", "seconds_over_capability")

DEFAULT_CHUNK_ELEMENTS = 1 << 18
"""Variants x seconds per chunk (262,144: about 2 MB per array, some 30 arrays alive, so the
working set stays in the CPU caches; measured fastest on the benchmark machine, see
docs/performance.md)."""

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
    """All parameters, shape (n,) each (the optional gears 2 .. 4 always NaN: one gear only)."""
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
    x = np.empty(arr.size)
    missing = np.zeros(arr.size, dtype=bool)
    for r, value in enumerate(arr.tolist()):
        if value is None or (isinstance(value, str) and value.strip() == "") or (
                isinstance(value, float) and math.isnan(value)):
            missing[r] = True
            x[r] = np.nan
            continue
        if isinstance(value, str):
            from .plaintext import parse_decimal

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
        from .presets import get_preset

        base = get_preset(preset).parameters()
    raw, n, first_row = _raw_columns(table)
    import difflib

    for name in raw:
        if name not in SPECS:
            near = difflib.get_close_matches(name, NAMES, n=1)
            raise BatchParameterError(
                f"unknown parameter column {name!r}", first_row(name), name,
                hint=f"did you mean {near[0]}?" if near else "`xlsim params` lists the names")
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
    geared = np.stack([~np.isnan(cols[k]) for k in EXTRA_GEAR_NAMES])
    bad = np.flatnonzero(geared.any(axis=0))
    if bad.size:
        r = int(bad[0])
        name = EXTRA_GEAR_NAMES[int(np.argmax(geared[:, r]))]
        raise BatchParameterError(
            "the batch engine models one gear: multi-gear BEVs (transmission_ratio_2 .. 4) run "
            "in the single-run engine only (xlsim run, xlsim.simulate.simulate)", r, name)
    soc_min = 1.0 - cols["depth_of_discharge"]
    bad = np.flatnonzero(soc_min >= cols["soc_initial"])
    if bad.size:
        r = int(bad[0])
        raise BatchParameterError(
            f"SOC_min = 1 - depth_of_discharge = {soc_min[r]:g} must be below "
            f"soc_initial = {cols['soc_initial'][r]:g}", r, "depth_of_discharge")
    return ParameterTable(cols, tuple(raw), n)


# ------------------------------------------------------------------------------------------------
# lookups
# ------------------------------------------------------------------------------------------------

class _Axis:
    """A strictly increasing grid axis; regular ones are looked up by arithmetic (no search)."""

    def __init__(self, axis):
        a = np.asarray(axis, dtype=float)
        self.a = a
        self.lo = float(a[0])
        self.hi = float(a[-1])
        self.n = a.size
        d = np.diff(a)
        self.regular = bool(a.size >= 2 and np.all(np.abs(d - d[0]) <= 1e-12 * abs(d[0])))
        self.inv_step = 1.0 / float(d[0]) if a.size >= 2 else 0.0

    def same(self, other: "_Axis") -> bool:
        return self.n == other.n and bool(np.array_equal(self.a, other.a))

    def cell(self, x):
        """(i, f) as :func:`xlsim.physics.maps.axis_cell` (equal to rounding; f may be 1 - 1 ulp
        in the lower cell where axis_cell gives f = 0 in the upper one: the same value)."""
        xc = np.minimum(np.maximum(x, self.lo), self.hi)
        if self.regular:
            u = (xc - self.lo) * self.inv_step
            i = u.astype(np.intp)
            np.minimum(i, self.n - 2, out=i)
            return i, u - i
        i = np.searchsorted(self.a, xc, side="right") - 1
        i = np.minimum(np.maximum(i, 0), self.n - 2)
        x0 = self.a[i]
        return i, (xc - x0) / (self.a[i + 1] - x0)


def _bilinear_cells(flat_table, ncol, i, fr, j, fc, offset=None):
    """Bilinear value at cells (i, j) with fractions (fr, fc) of a table flattened row-major."""
    k = i * ncol + j
    if offset is not None:
        k += offset
    z00 = flat_table.take(k)
    z01 = flat_table.take(k + 1)
    z10 = flat_table.take(k + ncol)
    z11 = flat_table.take(k + (ncol + 1))
    z0 = z00 + fc * (z01 - z00)
    z1 = z10 + fc * (z11 - z10)
    return z0 + fr * (z1 - z0)


class _Machines:
    """The motor and generator maps prepared for fast lookups (shared axes where possible)."""

    def __init__(self, motor: MachineMap, generator: MachineMap):
        self.motor, self.generator = motor, generator
        self.m_T, self.m_S = _Axis(motor.torque_Nm), _Axis(motor.speed_rpm)
        self.g_T, self.g_S = _Axis(generator.torque_Nm), _Axis(generator.speed_rpm)
        self.mc_S = _Axis(motor.max_torque_speed_rpm)
        self.gc_S = _Axis(generator.max_torque_speed_rpm)
        self.m_curve = np.asarray(motor.max_torque_Nm, dtype=float)
        self.g_curve = np.asarray(generator.max_torque_Nm, dtype=float)
        self.max_speed_rpm = motor.max_speed_rpm
        self.shared_map = self.m_T.same(self.g_T) and self.m_S.same(self.g_S)
        if self.shared_map:
            self.stacked = np.concatenate([np.asarray(motor.efficiency, float).ravel(),
                                           np.asarray(generator.efficiency, float).ravel()])
            self.gen_offset = motor.efficiency.size
        self.m_flat = np.ascontiguousarray(motor.efficiency, dtype=float).ravel()
        self.g_flat = np.ascontiguousarray(generator.efficiency, dtype=float).ravel()

    def curve(self, which, n_b, speed_cell_cache):
        axis = self.mc_S if which == "m" else self.gc_S
        values = self.m_curve if which == "m" else self.g_curve
        i, f = speed_cell_cache(axis)
        y0 = values.take(i)
        return y0 + f * (values.take(i + 1) - y0)


# ------------------------------------------------------------------------------------------------
# the kernel: one chunk of variants on one cycle
# ------------------------------------------------------------------------------------------------

def _compact(x: np.ndarray):
    """A constant column as a scalar (broadcasts for free), otherwise an (n, 1) column."""
    if x.size and np.all(x == x[0]):
        return float(x[0])
    return x.reshape(-1, 1)


@dataclass(frozen=True)
class _PreparedCycle:
    name: str
    v: np.ndarray          # (1, N)
    a: np.ndarray          # (1, N)
    moving: np.ndarray     # (1, N) bool
    cos_g: np.ndarray | None
    sin_g: np.ndarray | None
    v_mph1: np.ndarray     # v_mph + 1
    distance_km: float
    N: int
    step_rule: str = "paper"
    source: Any = None     # the cycle, to prepare it for another step rule
    top_speed_mps: float = 0.0


def prepare_cycle(cycle, step_rule: str = "paper") -> _PreparedCycle:
    """Per-cycle work done once for all variants (acceleration, standstill mask, distance, grade).

    ``v`` holds the speeds at which the forces of each second are evaluated (MODEL.md 0: v_i for
    ``step_rule`` paper, (v_{i-1} + v_i)/2 for midpoint); ``a`` is the backward difference of the
    cycle's speeds either way.
    """
    from .physics import road_load

    if isinstance(cycle, _PreparedCycle):
        if cycle.step_rule == step_rule:
            return cycle
        cycle = cycle.source
    v, grade = cycle_arrays(cycle)
    a = road_load.acceleration_mps2(v)
    top = float(np.max(v)) if v.size else 0.0
    v = road_load.evaluation_speed_mps(v, step_rule)
    cos_g = sin_g = None
    if grade is not None:
        g = np.asarray(grade, dtype=float)
        cos_g, sin_g = np.cos(g)[None, :], np.sin(g)[None, :]
    return _PreparedCycle(getattr(cycle, "name", "cycle"), v[None, :], a[None, :],
                          (v > 0)[None, :], cos_g, sin_g, (v / MPH_MPS + 1.0)[None, :],
                          float(road_load.cycle_distance_km(v)), v.size, step_rule, cycle, top)


def _resolved(cols: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The quantities the model uses, per variant (road load A, B, C resolved like Parameters)."""
    rl = ~np.isnan(cols["road_load_A_N"])
    mass, rho = cols["mass_kg"], cols["air_density_kg_per_m3"]
    out = dict(cols)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        out["f_R"] = np.where(rl, cols["road_load_A_N"] / (mass * GRAVITY_MPS2),
                              cols["rolling_resistance"])
        out["c_spin"] = np.where(rl, cols["road_load_B_N_per_mps"], cols["spin_loss_N_per_mps"])
        out["cda"] = np.where(rl, cols["road_load_C_N_per_mps2"] / (0.5 * rho),
                              cols["drag_coefficient"] * cols["frontal_area_m2"])
    out["ratio"] = cols["differential_ratio"] * cols["transmission_ratio"]
    out["eff"] = cols["differential_efficiency"] * cols["transmission_efficiency"]
    out["soc_min"] = 1.0 - cols["depth_of_discharge"]
    return out


def _check_road_load_positive(r: Mapping[str, np.ndarray], top_speed_mps: float) -> None:
    """Refuse the first row whose road load A + B v + C v^2 goes negative below the cycle's top
    speed (MODEL.md 1; :meth:`xlsim.params.RoadLoadMixin.check_road_load_positive` per row)."""
    from .params import NEGATIVE_ROAD_LOAD_HINT, negative_road_load_text
    from .physics.road_load import negative_road_load_speed_mps

    a = r["mass_kg"] * GRAVITY_MPS2 * r["f_R"]
    c = 0.5 * r["air_density_kg_per_m3"] * r["cda"]
    v = negative_road_load_speed_mps(a, r["c_spin"], c, top_speed_mps)
    bad = np.flatnonzero(~np.isnan(v))
    if bad.size:
        i = int(bad[0])
        name = ("road_load_B_N_per_mps" if not np.isnan(r["road_load_A_N"][i])
                else "spin_loss_N_per_mps")
        raise BatchParameterError(negative_road_load_text(a[i], r["c_spin"][i], c[i], v[i],
                                                          top_speed_mps), i, name,
                                  NEGATIVE_ROAD_LOAD_HINT)


def acceleration_batch(r: Mapping[str, np.ndarray], motor_map: MachineMap, torque_scale=None,
                       grip=True):
    """0-60 mph runs of many variants (paper 2.6), as :func:`acceleration_run`, shape (n, 60);
    ``grip`` False leaves out the tire-grip limit (the max force is then the motor's).

    ``r`` holds resolved columns (:func:`_resolved`). Returns (t_0_60 (n,) with NaN where 60 mph is
    never reached, max force at this scale (n, 60), resisting force (n, 60), net force (n, 60)).
    """
    col = lambda k: np.asarray(r[k], dtype=float).reshape(-1, 1)  # noqa: E731
    k = col("motor_torque_scale") if torque_scale is None else np.asarray(
        torque_scale, dtype=float).reshape(-1, 1)
    v = MEAN_SPEED_MPS
    ratio, eff, radius, mass = col("ratio"), col("eff"), col("tire_radius_m"), col("mass_kg")
    rpm = v / radius * ratio / RAD_PER_S_PER_RPM
    ax = _Axis(motor_map.max_torque_speed_rpm)
    i, f = ax.cell(rpm)
    curve = np.asarray(motor_map.max_torque_Nm, dtype=float)
    y0 = curve.take(i)
    t_max = k * (y0 + f * (curve.take(i + 1) - y0))
    f_max = t_max * eff * ratio / radius
    if grip:  # tire grip mu M g psi (performance.grip_force_N); NaN mu: no limit
        g = col("tire_friction_coefficient") * mass * GRAVITY_MPS2 * col("driven_axle_load_share")
        f_max = np.where(np.isnan(g), f_max, np.minimum(f_max, g))
    f_r = mass * GRAVITY_MPS2 * col("f_R")
    f_d = 0.5 * col("air_density_kg_per_m3") * col("cda") * v * v
    f_s = col("c_spin") * v
    net = f_max - f_r - f_d - f_s
    with np.errstate(divide="ignore", invalid="ignore"):
        dt = np.where(net > 0, mass * (1.0 + col("rotational_inertia_factor")) * MPH_MPS / net,
                      np.nan)
    reached = np.all(net > 0, axis=1)
    t = np.where(reached, np.sum(dt, axis=1), np.nan)
    return t, f_max, f_r + f_d + f_s, net


def _battery_batch(P, table, V, cap, soc0, soc_min):
    """The battery of many variants (paper 2.5): dQ_total, recharges and SOC_end per variant.

    ``P`` is (n, N); the other arguments scalars or (n, 1) columns. The fixed-point iteration of
    :func:`~xlsim.physics.battery.simulate_battery` on all variants at once; a variant stops
    iterating at its own convergence (so its numbers are those of the 1-D solver); variants with a
    recharge inside the cycle, or without convergence, are solved one by one by the 1-D solver.
    """
    n, N = P.shape
    bc = lambda x: np.broadcast_to(np.asarray(x, dtype=float), (n, 1))  # noqa: E731
    V_all, cap_all, soc0_all, smin_all = bc(V), bc(cap), bc(soc0), bc(soc_min)
    dq_total = np.empty(n)
    soc_end = np.empty(n)
    recharges = np.zeros(n, dtype=np.int64)
    fallback = np.zeros(n, dtype=bool)

    pax, sax = _Axis(table.power_W), _Axis(table.soc)
    T = np.ascontiguousarray(table.voltage_drop_V, dtype=float).ravel()
    soc_axis = sax.a
    ns = sax.n
    ip, fp = pax.cell(np.abs(P))
    base = ip * ns
    sign = np.sign(P)
    # dV(|P_i|, SOC axis column j) for the columns the SOC trace visits, interpolated along the
    # power axis once (the power cell does not change between iterations): the 1-D solver's `rows`
    columns: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def column(j, b, f):
        if j not in columns:
            k = b + j
            t0 = T.take(k)
            z0 = t0 + f * (T.take(k + ns) - t0)
            t1 = T.take(k + 1)
            z1 = t1 + f * (T.take(k + (ns + 1)) - t1)
            columns[j] = (z0, z1 - z0)
        return columns[j]

    def drop(b, f, soc):
        lo, hi = float(np.min(soc)), float(np.max(soc))
        jl, jh = (int(x) for x in sax.cell(np.array([lo, hi]))[0])
        if jl == jh and soc_axis[0] <= lo and hi <= soc_axis[-1]:
            # one SOC cell for the whole chunk (the usual case): no gathers, axis_cell's fraction
            z0, dz = column(jl, b, f)
            x0 = soc_axis[jl]
            return z0 + (soc - x0) / (soc_axis[jl + 1] - x0) * dz
        j, fs = sax.cell(soc)
        k = b + j
        t0 = T.take(k)
        z0 = t0 + f * (T.take(k + ns) - t0)
        t1 = T.take(k + 1)
        z1 = t1 + f * (T.take(k + (ns + 1)) - t1)
        return z0 + fs * (z1 - z0)

    def charge(P, sign, dV, Vc, q_full, capc, smc):
        v = Vc - sign * dV
        dQ = P / v / 3600.0
        q_end = q_full - np.cumsum(dQ, axis=1)
        # min(Q/Q0) < SOC_min  <=>  any(Q/Q0 < SOC_min): division by Q0 > 0 is monotone
        rech = np.min(q_end, axis=1) / capc[:, 0] < smc[:, 0]
        return dQ, q_end, rech

    rows = np.arange(n)
    Pa, sa, ba, fa = P, sign, base, fp
    Vc, capc, s0c, smc = V_all, cap_all, soc0_all, smin_all
    q_full = s0c * capc
    soc = np.empty_like(P)
    soc[:] = s0c
    dV = drop(ba, fa, soc)
    for _ in range(MAX_BATTERY_ITERATIONS):
        dQ, q_end, rech = charge(Pa, sa, dV, Vc, q_full, capc, smc)
        soc[:, 0] = q_full[:, 0] / capc[:, 0]
        np.divide(q_end[:, :-1], capc, out=soc[:, 1:])
        dV_new = drop(ba, fa, soc)
        diff = np.abs(dV_new - dV)
        conv = np.max(diff, axis=1, initial=0.0) <= 1e-13
        done = conv & ~rech
        if done.any():
            d = np.flatnonzero(done)
            dQf, q_endf, rechf = charge(Pa[d], sa[d], dV_new[d], Vc[d], q_full[d], capc[d],
                                        smc[d])
            ok = ~rechf
            rid = rows[d]
            dq_total[rid[ok]] = np.sum(dQf[ok], axis=1)
            # SOC_end = (Q_start of the last second - dQ_last) / Q_0, as the 1-D solver has it
            q_last = q_endf[:, -2] if N > 1 else q_full[d][:, 0]
            soc_end[rid[ok]] = ((q_last - dQf[:, -1]) / capc[d][:, 0])[ok]
            fallback[rid[~ok]] = True
        fallback[rows[rech]] = True
        keep = ~(conv | rech)
        if not keep.any():
            break
        if not keep.all():
            kk = np.flatnonzero(keep)
            rows = rows[kk]
            columns.clear()
            Pa, sa, ba, fa, dV_new = Pa[kk], sa[kk], ba[kk], fa[kk], dV_new[kk]
            Vc, capc, s0c, smc = Vc[kk], capc[kk], s0c[kk], smc[kk]
            q_full, soc = q_full[kk], soc[kk]
        dV = dV_new
    else:
        fallback[rows] = True
    for r in np.flatnonzero(fallback):
        tr = bat.simulate_battery(P[r], table, float(V_all[r, 0]), float(cap_all[r, 0]),
                                  float(soc0_all[r, 0]), float(smin_all[r, 0]))
        dq_total[r] = float(np.sum(tr.dQ_Ah))
        recharges[r] = tr.recharges
        soc_end[r] = tr.soc_end
    return dq_total, recharges, soc_end


def _bilinear_cells_jit(flat_table, ncol, i, fr, j, fc, offset=None):
    """:func:`_bilinear_cells` compiled (:func:`xlsim.physics.jit.bilinear_cells`), the same
    arithmetic in the same order; the numpy version if numba cannot be loaded."""
    z = _jit.bilinear_cells(flat_table, ncol, i, fr, j, fc, offset)
    return _bilinear_cells(flat_table, ncol, i, fr, j, fc, offset) if z is None else z


def _battery_jit(P, table, V, cap, soc0, soc_min):
    """:func:`_battery_batch` by the compiled sequential recursion (:mod:`xlsim.physics.jit`),
    recharges included (no 1-D fallback needed); None if numba cannot be loaded."""
    return _jit.battery_totals(P, table, V, cap, soc0, soc_min)


def _chunk_on_cycle(r: Mapping[str, np.ndarray], cyc: _PreparedCycle, machines: _Machines,
                    table, mode: str, t_0_60: np.ndarray, use_jit: bool = False
                    ) -> dict[str, np.ndarray]:
    """The summary of every variant of one chunk on one cycle (as :func:`simulate.summarise`)."""
    n = next(iter(r.values())).size
    c = {k: _compact(np.asarray(r[k])) for k in (
        "mass_kg", "f_R", "air_density_kg_per_m3", "cda", "c_spin", "rotational_inertia_factor",
        "tire_radius_m", "ratio", "eff", "motor_torque_scale", "regen_max_fraction", "regen_a",
        "regen_b", "aux_power_W", "battery_voltage_V", "battery_capacity_Ah", "soc_initial",
        "soc_min")}
    v, moving = cyc.v, cyc.moving
    # 2.1 tire patch
    if cyc.cos_g is None:
        f_r = np.where(moving, c["mass_kg"] * GRAVITY_MPS2 * c["f_R"], 0.0)
    else:
        f_r = np.where(moving, c["mass_kg"] * GRAVITY_MPS2 * (c["f_R"] * cyc.cos_g + cyc.sin_g),
                       0.0)
    f_d = 0.5 * c["air_density_kg_per_m3"] * c["cda"] * v * v
    f_s = c["c_spin"] * v
    f_a = c["mass_kg"] * (1.0 + c["rotational_inertia_factor"]) * cyc.a
    f_t = f_r + f_d + f_a + f_s
    drive = f_t > 0
    p_t_sum = np.sum(np.where(drive, f_t * v, 0.0), axis=-1)
    t_t = c["tire_radius_m"] * f_t
    w_t = v / c["tire_radius_m"]
    # 2.2 driveline
    ratio, eff, k = c["ratio"], c["eff"], c["motor_torque_scale"]
    w_b = ratio * w_t
    n_b = w_b / RAD_PER_S_PER_RPM
    t_b = np.where(drive, t_t / (eff * ratio), t_t * eff / ratio)  # t_t > 0 <=> f_t > 0 (r > 0)
    m = machines
    cells: dict[int, tuple] = {}

    def speed_cell(axis: _Axis):
        for key, (ax, val) in cells.items():
            if ax.same(axis):
                return val
        val = axis.cell(n_b)
        cells[id(axis)] = (axis, val)
        return val

    # 2.3 motor: T_max and over capability
    t_max = k * m.curve("m", n_b, speed_cell)
    over = (t_b > t_max) | (n_b > m.max_speed_rpm)
    over_sum = np.sum(np.broadcast_to(over, (n, cyc.N)), axis=-1)
    # 2.4 regeneration
    sf = c["regen_max_fraction"] / (1.0 + c["regen_a"] * np.exp(-c["regen_b"] * cyc.v_mph1))
    t_max_gen = k * m.curve("g", n_b, speed_cell)
    braking = t_b < 0
    demand = sf * np.where(braking, -t_b, 0.0)
    t_reg = np.where(braking, np.minimum(demand, t_max_gen), 0.0)
    j, fc = speed_cell(m.m_S)
    lookup = _bilinear_cells_jit if use_jit else _bilinear_cells
    if m.shared_map:
        x = np.where(drive, t_b, t_reg) / k
        i, fr = m.m_T.cell(x)
        eta = lookup(m.stacked, m.m_S.n, i, fr, j, fc, np.where(drive, 0, m.gen_offset))
        eta_m = eta_g = eta
    else:
        i, fr = m.m_T.cell(np.maximum(t_b, 0.0) / k)
        eta_m = lookup(m.m_flat, m.m_S.n, i, fr, j, fc)
        jg, fcg = speed_cell(m.g_S)
        i, fr = m.g_T.cell(t_reg / k)
        eta_g = lookup(m.g_flat, m.g_S.n, i, fr, jg, fcg)
    with np.errstate(divide="ignore", invalid="ignore"):
        ed_m = np.where(t_b > 0, w_b * t_b / eta_m, 0.0)
    e_regen = w_b * t_reg * eta_g
    ed_m = np.broadcast_to(ed_m, (n, cyc.N))
    ed_m_sum = np.sum(ed_m, axis=-1)
    e_regen_sum = np.sum(np.broadcast_to(e_regen, (n, cyc.N)), axis=-1)
    # 2.5 battery
    power = np.ascontiguousarray(np.broadcast_to(ed_m - e_regen + c["aux_power_W"], (n, cyc.N)))
    args = (power, table, c["battery_voltage_V"], c["battery_capacity_Ah"], c["soc_initial"],
            c["soc_min"])
    with np.errstate(all="ignore"):
        res = _battery_jit(*args) if use_jit else None
        dq_total, recharges, soc_end = res if res is not None else _battery_batch(*args)
    suspect = _voltage_may_collapse(power, table, c["battery_voltage_V"])
    out = _summary_columns(r, cyc, table, mode, np.broadcast_to(p_t_sum, (n,)),
                            np.broadcast_to(ed_m_sum, (n,)), np.broadcast_to(e_regen_sum, (n,)),
                            dq_total, recharges, soc_end, over_sum, t_0_60)
    out["_suspect"] = suspect
    return out


def _voltage_may_collapse(power, table, nominal_V) -> np.ndarray:
    """Rows whose terminal voltage V_nom - dV might not stay positive (MODEL.md 10): dV bounded by
    the largest drop of the table up to the grid row at or above the row's peak discharge power.
    Those rows are checked by the single-run engine (which refuses them naming the parameter)."""
    pax = np.asarray(table.power_W, dtype=float)
    row_max = np.maximum.accumulate(np.max(np.asarray(table.voltage_drop_V, float), axis=1))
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
    """Run the suspect ``rows`` with :func:`xlsim.simulate.simulate`: a row it refuses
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
    """The summary's columns (the same formulas as :func:`xlsim.simulate.summarise`)."""
    n = dq_total.size
    distance = cyc.distance_km
    soc0, soc_min, cap = r["soc_initial"], r["soc_min"], r["battery_capacity_Ah"]
    V = r["battery_voltage_V"]
    nan = np.full(n, np.nan)
    if mode == "cd":
        scl = np.asarray(bat.stationary_charging_losses_kWh(
            table, r["charging_power_W"], soc0, soc_min, soc_end, cap, recharges), dtype=float)
    else:
        scl = np.zeros(n)
    if distance > 0:
        per_100km = lambda total: total / (0.01 * distance) / 1e6  # noqa: E731
        ed_t, ed_m, e_regen = per_100km(p_t_sum), per_100km(ed_m_sum), per_100km(e_regen_sum)
        if mode == "cd":
            ed_el_kwh = bat.plug_energy_kWh_per_100km(V, dq_total, scl, distance,
                                                      r["charger_efficiency"])
            ed_f = np.zeros(n)
        else:
            ed_el_kwh = np.zeros(n)
            ed_f = MJ_PER_KWH * bat.fuel_energy_kWh_per_100km(
                V, dq_total, distance, r["cs_generator_efficiency"], r["cs_gear_efficiency"],
                r["engine_efficiency"])
    else:
        ed_t = ed_m = e_regen = ed_el_kwh = ed_f = nan
    ed_el = MJ_PER_KWH * ed_el_kwh
    ed = ed_el if mode == "cd" else ed_f
    with np.errstate(divide="ignore", invalid="ignore"):
        efficiency = np.where(ed != 0, ed_t / ed, np.nan)
        traction = np.where(ed_m != 0, ed_t / ed_m, np.nan)
        if mode == "cd" and distance > 0:
            range_km = np.where(dq_total > 0, (soc0 - soc_min) * cap / dq_total * distance, np.nan)
        else:
            range_km = nan
    vals = (np.full(n, distance), ed_t, ed_m, e_regen, dq_total, recharges, scl, ed_el, ed_el_kwh,
            ed_f, efficiency, traction, range_km, over_sum, t_0_60)
    out = {}
    for key, val in zip(RESULT_KEYS, vals):
        val = np.broadcast_to(np.asarray(val), (n,))
        out[key] = val.astype(np.int64) if key in INT_KEYS else val.astype(float)
    return out


# ------------------------------------------------------------------------------------------------
# public API
# ------------------------------------------------------------------------------------------------

def _cycles(cycles) -> list:
    from .cycles import load_cycle

    if isinstance(cycles, str):
        cycles = [c for c in cycles.split(",") if c.strip()]
    elif not isinstance(cycles, (list, tuple)):
        cycles = [cycles]
    return [load_cycle(c.strip()) if isinstance(c, str) else c for c in cycles]


def _data_for(preset: str, data):
    if data is not None:
        return data
    from .presets import get_preset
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
    the compiled battery of :mod:`xlsim.physics.jit` (None: when numba is available and not
    turned off, :func:`xlsim.physics.jit.batch_default`; True still needs numba).
    """
    use_jit = _jit.batch_default() if jit is None else (bool(jit) and _jit.available())
    from .simulate import MODES

    if mode not in MODES:
        raise XlsimError(f"unknown mode {mode!r}: expected 'cd' (charge depleting) or 'cs' "
                         f"(charge sustaining)", where="mode")
    pt = parameter_table(table, preset)
    data = _data_for(preset, data)
    cyc = cycle if isinstance(cycle, _PreparedCycle) else prepare_cycle(_cycles(cycle)[0])
    machines = _machines_for(data)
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
    step = chunk_rows(cyc.N, chunk_elements)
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


_MACHINES: dict[int, tuple[Any, _Machines]] = {}


def _machines_for(data) -> _Machines:
    key = id(data)
    hit = _MACHINES.get(key)
    if hit is None or hit[0] is not data:
        if len(_MACHINES) >= 16:  # bounded: a calibration fit makes new data at every step
            _MACHINES.clear()
        hit = (data, _Machines(data.motor, data.generator))
        _MACHINES[key] = hit
    return hit[1]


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
    cycles : cycle name, comma-separated names, :class:`xlsim.cycles.Cycle`, or a list of these
    preset : str
        Preset of the missing values and of the battery table (its ``battery_table``).
    mode : "cd" or "cs"
    data : VehicleData, optional
        Tables to use instead of the preset's defaults.
    chunk_elements : int, optional
        Variants x seconds per chunk (default :data:`DEFAULT_CHUNK_ELEMENTS`); bounds memory.
    progress : callable, optional
        Called with the number of variants finished after each chunk (once per cycle).
    as_frame : bool
        Return a pandas DataFrame (default) or a dict of numpy arrays.
    jit : bool, optional
        Use the compiled battery recursion (numba, the ``xlsim[fast]`` extra). Default: when numba
        is installed, unless ``XLSIM_JIT=0`` or :func:`xlsim.physics.jit.enable` ``(False)``.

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
    :data:`DASK_CONNECT_TIMEOUT_S` is an :class:`~xlsim.errors.XlsimError` (exit status 2) naming
    the address; a chunk whose worker died (dask's ``KilledWorker``: killed, out of memory) is
    submitted once more, and a second death, no worker left for :data:`DASK_NO_WORKER_TIMEOUT_S`,
    or a lost scheduler connection is a :class:`~xlsim.errors.ClusterError` (exit status 3)
    naming the cause. Nothing is returned (or written) for a failed run.
    """
    try:
        from dask.distributed import Client, LocalCluster, wait
        from distributed.scheduler import KilledWorker
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise XlsimError("distributed runs need dask: pip install 'xlsim[dask]'",
                         where="--dask") from exc
    import logging

    from .errors import ClusterError

    pt = parameter_table(table, preset)
    cyc_objs = _cycles(cycles)
    data = _data_for(preset, data)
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
            parts = _run_dask_chunks(client, pt, cyc_objs, preset, mode, data, chunk_size,
                                     chunk_elements, progress, where, wait, KilledWorker)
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
    per_cycle = []
    starts = sorted(parts)
    for ci in range(len(cyc_objs)):
        per_cycle.append({k: np.concatenate([parts[s][ci][k] for s in starts]) if starts else
                          np.empty(0, dtype=np.int64 if k in INT_KEYS else float)
                          for k in RESULT_KEYS})
    return _frame(pt, [getattr(c, "name", "cycle") for c in cyc_objs], per_cycle, as_frame)


def _run_dask_chunks(client, pt, cyc_objs, preset, mode, data, chunk_size, chunk_elements,
                     progress, where, wait, KilledWorker) -> dict:
    """Submit the chunks, collect them in any order ({first row: result}); a chunk whose worker
    died is submitted once more (see :func:`run_batch_dask`)."""
    import os
    import time
    from concurrent.futures import CancelledError

    import xlsim

    from .errors import ClusterError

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
"""Columns of :func:`resize_batch`, the keys of :meth:`xlsim.simulate.Resizing.to_dict`."""


def resize_batch(changed, baseline=None, *, target_t_0_60_s=None, preset: str = "compact",
                 data=None, tolerance_s: float | None = None, max_iterations: int = 200,
                 as_frame: bool = True):
    """Motor resizing (paper 2.6) of many variants at once: :func:`xlsim.simulate.resize_motor` per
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
    r = _resolved(pt.columns)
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
        target = acceleration_batch(_resolved(bt.columns), data.motor)[0]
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
    limited = np.flatnonzero(~np.isnan(r["tire_friction_coefficient"]))
    if limited.size:  # the goal seek below scales every force with k: without a grip limit only
        raise PerformanceError("batch resizing has no tire-grip limit: leave "
                               "tire_friction_coefficient empty, or resize the vehicle alone "
                               "(xlsim.simulate.resize_motor)", where=f"row {int(limited[0])}")
    k = _resize_scale_batch(target, f1, res, inertial, tol, max_iterations)
    after = acceleration_batch(r, data.motor, torque_scale=k)[0]
    out = {"target_t_0_60_s": target, "t_0_60_before_s": before,
           "motor_torque_scale_before": pt.columns["motor_torque_scale"].copy(),
           "motor_torque_scale": k, "t_0_60_after_s": after, "tolerance_s": np.full(n, tol)}
    if not as_frame:
        return out
    import pandas as pd

    return pd.DataFrame(out)


def _times(k, f1, res, inertial):
    net = k[:, None] * f1 - res
    ok = np.all(net > 0, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.sum(inertial * MPH_MPS / net, axis=1)
    return np.where(ok, t, np.inf), net, ok


def _resize_scale_batch(target, f1, res, inertial, tol, max_iterations):
    """:func:`xlsim.physics.performance.resize_torque_scale` for every row at once."""
    n = target.size
    lo = np.max(res / f1, axis=1)
    hi = np.maximum(2.0 * lo, 1.0)
    while True:  # bracket: double hi until t(hi) <= target
        t, _, _ = _times(hi, f1, res, inertial)
        up = t > target
        if not up.any():
            break
        lo = np.where(up, hi, lo)
        hi = np.where(up, 2.0 * hi, hi)
        if np.any(hi > 1e12):
            row = int(np.flatnonzero(hi > 1e12)[0])
            raise PerformanceError("no torque scale reaches the target 0-60 mph time",
                                   where=f"row {row}")
    k = hi.copy()
    active = np.ones(n, dtype=bool)
    for _ in range(max_iterations):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            return k
        ka, f1a, ra, ia = k[idx], f1[idx], res[idx], inertial[idx]
        t, net, ok = _times(ka, f1a, ra, ia)
        err = t - target[idx]
        done = np.abs(err) <= tol
        active[idx[done]] = False
        lo[idx] = np.where(~done & (err > 0), ka, lo[idx])
        hi[idx] = np.where(~done & (err <= 0), ka, hi[idx])
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = -np.sum(ia * MPH_MPS * f1a / (net * net), axis=1)
            k_new = np.where(np.isfinite(t), ka - err / slope, 0.5 * (lo[idx] + hi[idx]))
        bad = ~((lo[idx] < k_new) & (k_new < hi[idx]))
        k_new = np.where(bad, 0.5 * (lo[idx] + hi[idx]), k_new)
        k[idx] = np.where(done, ka, k_new)
    if active.any():
        raise PerformanceError("the torque-scale goal seek did not converge",
                               where=f"row {int(np.flatnonzero(active)[0])}")
    return k
