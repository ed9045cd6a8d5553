"""Battery discharging and charging (paper 2.5): voltage drops, state of charge, recharges, SCL.

Losses are modelled through a drop of the terminal voltage on discharge and an equal over-potential
on charge (the paper's symmetry assumption), looked up in a table of voltage drop against battery
power |P| and state of charge, bilinear and clamped at its edges.
"""

from __future__ import annotations

import bisect

import numpy as np

from ..core.records import frozen_record
from ..runs import jit as _jit
from .maps import WRAP, axis_cell, bilinear, bilinear_value, lerp, prepared_axis


@frozen_record  # a frozen dataclass without generated code (start-up, issue 16)
class VoltageDropTable:
    """Voltage drop dV(|P|, SOC) of the whole pack (paper 2.5, step 2).

    Attributes
    ----------
    power_W : 1-D array, strictly increasing, starting at 0
        Battery power axis |P| (rows), W.
    soc : 1-D array, strictly increasing, within [0, 1]
        State-of-charge axis (columns), fraction.
    voltage_drop_V : 2-D array (len(power_W), len(soc))
        Voltage drop (discharge) or over-potential (charge), V, >= 0.
    name : str
        Where the table came from.
    """

    power_W: np.ndarray
    soc: np.ndarray
    voltage_drop_V: np.ndarray
    name: str = "table"

    def drop_at(self, power_W, soc):
        """dV at battery power ``|P|`` (W) and state of charge ``soc``: bilinear, clamped (2.5 step 2)."""
        if isinstance(power_W, (float, int)) and isinstance(soc, (float, int)):
            # one point (a single run's charging losses): the scalar lookup, the same numbers (a
            # Python float: the summary's arithmetic of one run is in Python floats)
            return float(bilinear_value(self.power_W, self.soc, self.voltage_drop_V,
                                        abs(power_W), soc))
        return bilinear(self.power_W, self.soc, self.voltage_drop_V, np.abs(power_W), soc)


def battery_power_W(motor_power_W, regen_power_W, aux_power_W=0.0):
    """P_i = ED_m,i - E_regen,i + P_aux, positive on discharge (paper 2.5 step 1), W.

    The paper writes ``EDm + Eregen`` with E_regen signed; xlsim keeps E_regen a positive amount
    recovered, hence the minus.
    """
    return motor_power_W - regen_power_W + aux_power_W


def terminal_voltage_V(power_W, voltage_drop_V, nominal_voltage_V):
    """V_i = V_nominal - sign(P_i) dV_i (paper 2.5 step 3), V."""
    return signed_terminal_voltage_V(np.sign(power_W), voltage_drop_V, nominal_voltage_V)


def signed_terminal_voltage_V(power_sign, voltage_drop_V, nominal_voltage_V):
    """:func:`terminal_voltage_V` from sign(P_i) (-1, 0 or 1) where the caller has it (the
    fixed point's passes over the same powers), V."""
    return nominal_voltage_V - power_sign * voltage_drop_V


def current_A(power_W, voltage_V):
    """A_i = P_i / V_i (paper 2.5 step 4), A."""
    return power_W / voltage_V


def charge_Ah(current_A):
    """dQ_i = A_i * 1 s / 3600 s/h, the charge removed in one second (paper 2.5 step 5), Ah."""
    return current_A / 3600.0


@frozen_record
class BatteryTrace:
    """The battery's per-second state (paper 2.5 steps 1-9). Arrays of the cycle's length.

    ``soc`` and ``charge_Ah`` hold SOC_i and Q_i at the *start* of second i; ``soc_next`` holds
    SOC_{i+1} after a possible recharge; ``recharge`` is 1 where the battery was recharged at the
    end of second i (step 8).
    """

    soc: np.ndarray
    charge_Ah: np.ndarray
    voltage_drop_V: np.ndarray
    voltage_V: np.ndarray
    current_A: np.ndarray
    dQ_Ah: np.ndarray
    soc_end_of_second: np.ndarray
    recharge: np.ndarray
    soc_next: np.ndarray
    iterations: int

    @property
    def recharges(self) -> int:
        """n, the number of stationary recharges during the cycle (step 8)."""
        return int(self.recharge.sum())

    @property
    def soc_end(self) -> float:
        """SOC at the end of the cycle, before the final recharge (step 10)."""
        return float(self.soc_next[-1]) if self.soc_next.size else float("nan")


def _integrate_charge(dQ_Ah, capacity_Ah, soc_initial, soc_min):
    """Q_i at the start of each second, with stationary recharges (steps 6-8), for given dQ_i."""
    n = dQ_Ah.size
    q_start = np.empty(n)
    recharge = np.zeros(n)
    q_full = soc_initial * capacity_Ah
    start = 0
    while start < n:
        q_end = q_full - np.cumsum(dQ_Ah[start:])
        below = np.flatnonzero(q_end / capacity_Ah < soc_min)
        stop = n if below.size == 0 else start + below[0] + 1
        q_start[start] = q_full
        q_start[start + 1:stop] = q_end[: stop - start - 1]
        if below.size == 0:
            break
        recharge[stop - 1] = 1.0
        start = stop
    return q_start, recharge


def _integrate_charge_rows(dQ_Ah, capacity_Ah, soc_initial, soc_min):
    """:func:`_integrate_charge` of every row of ``dQ_Ah`` (n, N); the per-variant values are
    (n, 1). Rows without a recharge in one cumulative sum, the others one by one. Returns
    ``(q_start, recharge, recharged)``: Q_i and the recharge flags, (n, N) each, and whether any
    row was recharged."""
    q_full = soc_initial * capacity_Ah
    # Q_0 .. Q_N in one buffer: q_full - 0 (= q_full) and q_full - the cumulative sums, so that
    # Q_i (the start of second i) is q[:, :N] and Q_end,i = q[:, 1:], the values of
    # q_full - cumsum(dQ) either way
    n, N = dQ_Ah.shape
    q = np.empty((n, N + 1))
    q[:, 0] = 0.0
    np.add.accumulate(dQ_Ah, axis=1, out=q[:, 1:])  # cumsum's sums (without its wrapper)
    np.subtract(q_full, q, out=q)
    q_start, q_end = q[:, :N], q[:, 1:]
    recharge = np.zeros(dQ_Ah.shape)
    recharged = False
    if n == 1:  # one variant (a single run): the same test on floats
        if N and float(q_end.min()) / float(capacity_Ah[0, 0]) < float(soc_min[0, 0]):
            q_start[0], recharge[0] = _integrate_charge(dQ_Ah[0], capacity_Ah[0, 0],
                                                        soc_initial[0, 0], soc_min[0, 0])
            recharged = True
    elif dQ_Ah.shape[1]:
        # any(Q_end / Q_0 < SOC_min) <=> min(Q_end) / Q_0 < SOC_min: division by Q_0 > 0 is monotone
        for r in np.flatnonzero(q_end.min(axis=1) / capacity_Ah[:, 0] < soc_min[:, 0]):
            q_start[r], recharge[r] = _integrate_charge(dQ_Ah[r], capacity_Ah[r, 0],
                                                        soc_initial[r, 0], soc_min[r, 0])
            recharged = True
    return q_start, recharge, recharged


class _DropLookup:
    """dV(|P_i|, SOC) of :meth:`VoltageDropTable.drop_at` for fixed powers ``P`` (n, N) and
    changing SOC traces: the power cell of every second is found once, and the table's columns
    interpolated along the power axis once per SOC cell a row visits. Each row's SOC trace
    usually stays within one or two neighbouring SOC cells (the cell of its lowest and of its
    highest value): then the cell of every second is a comparison with the grid point between
    them, and no table lookups are made once the rows' columns are known. The same arithmetic
    as the bilinear lookup (``z0 + f (z1 - z0)`` with ``f = (SOC - x_j) / (x_{j+1} - x_j)``)."""

    def __init__(self, table: VoltageDropTable, P):
        self.soc_axis = np.asarray(table.soc, dtype=float)
        self.width = prepared_axis(self.soc_axis).width  # x_{j+1} - x_j (kept with the axis)
        self.soc_points = self.soc_axis.tolist()  # the axis as floats (one row's cells, bisect)
        self.ns = self.soc_axis.size
        self.T = np.ascontiguousarray(table.voltage_drop_V, dtype=float).ravel()
        ip, self.fp = axis_cell(table.power_W, np.abs(P))
        self.base = ip * self.ns
        self.columns: dict = {}  # SOC cell j, or (jl, jh): (dV at point j, step to j + 1)
        self.points: dict = {}  # SOC grid point j: dV there (see _point)
        self.rows = None  # (cells of the rows, their columns): see _row_columns
        self.one_row = None  # one row: the SOC range of its cells in self.rows (_row_columns)

    def subset(self, rows) -> "_DropLookup":
        out = object.__new__(_DropLookup)
        out.soc_axis, out.ns, out.T, out.width = self.soc_axis, self.ns, self.T, self.width
        out.soc_points = self.soc_points
        out.fp, out.base, out.columns, out.points = self.fp[rows], self.base[rows], {}, {}
        out.rows = out.one_row = None
        if self.rows is not None:
            (jl, two), arrays, bounds = self.rows
            jl, two = np.frombuffer(jl, dtype=np.intp)[rows], np.frombuffer(two, dtype=bool)[rows]
            out.rows = ((jl.tobytes(), two.tobytes()), tuple(x[rows] for x in arrays),
                        tuple(x[rows] for x in bounds))
        return out

    def _column(self, j, rows=None):
        """dV(|P_i|, SOC axis point j) and the step to point j + 1, for every second (of the
        ``rows`` given, an index array: not cached)."""
        if rows is None:
            if j not in self.columns:  # point j + 1 is the next column's point j: kept
                z0, z1 = self._point(j), self._point(j + 1)
                self.columns[j] = (z0, z1 - z0)
            return self.columns[j]
        base, f = self.base[rows], self.fp[rows]
        T, k, ns = self.T, base + j, self.ns
        # the points k, k + ns, k + 1, k + ns + 1 taken at k from views shifted by those
        z0 = lerp(T.take(k, mode=WRAP), T[ns:].take(k, mode=WRAP), f)
        z1 = lerp(T[1:].take(k, mode=WRAP), T[ns + 1:].take(k, mode=WRAP), f)
        return z0, z1 - z0

    def _point(self, j):
        """dV(|P_i|, SOC axis point j) for every second, interpolated along the power axis
        (the points k and k + ns of the flat table, k = base + j); kept."""
        if j not in self.points:  # T[k] and T[k + ns] taken at base from views shifted by j
            T, base, j_up = self.T, self.base, j + self.ns
            self.points[j] = lerp(T[j:].take(base, mode=WRAP), T[j_up:].take(base, mode=WRAP),
                                  self.fp)
        return self.points[j]

    def _row_columns(self, jl, two):
        """Per row r (rows of cells ``jl[r]`` and, where ``two[r]``, ``jl[r] + 1``): the lower
        cell's (dV at x_jl, step) and the upper cell's, (n, N) each, and the grid points and
        widths of both cells, (n, 1) each (the upper cell's point +inf where there is none):
        cached while the cells stay the same."""
        if jl is None:  # the cells of the last call
            return self.rows[1]
        key = (jl.tobytes(), two.tobytes())
        if self.rows is not None and self.rows[0] == key:
            return self.rows[1]
        n, N = self.base.shape
        ax, width = self.soc_axis, self.width
        if n == 1:  # one row (a single run): the points as numpy floats, the same values
            j, up = int(jl[0]), bool(two[0])
            z0a, dza = self._column(j)
            z0b, dzb = self._column(j + 1) if up else (z0a, dza)
            jb, end = min(j + 1, width.size - 1), j + 1 + up
            points = (ax[j], width[j], ax[jb] if up else np.inf, width[jb])
            bounds = (ax[j:j + 1], np.array([ax[end] if end < ax.size - 1 else np.inf]))
            self.rows = (key, (z0a, dza, z0b, dzb) + points, bounds)
            # the SOC range these cells serve, as floats: [x_j, x_end), or [x_j, x_top] at the
            # axis' top (SOC beyond the axis is clamped: not these cells' arithmetic)
            top = end >= ax.size - 1
            self.one_row = (self.soc_points[j], self.soc_points[min(end, ax.size - 1)], top)
            return self.rows[1]
        else:
            z0a, dza = np.empty((n, N)), np.empty((n, N))
            z0b, dzb = (np.empty((n, N)), np.empty((n, N))) if two.any() else (z0a, dza)
            for j in np.unique(jl):
                at = np.flatnonzero(jl == j)
                z0a[at], dza[at] = self._column(j, at)
                up = at[two[at]]
                if up.size:
                    z0b[up], dzb[up] = self._column(j + 1, up)
        jb = np.minimum(jl + 1, width.size - 1)
        points = (ax.take(jl)[:, None], width.take(jl)[:, None],
                  np.where(two, ax.take(jb), np.inf)[:, None], width.take(jb)[:, None])
        # the rows' SOC may move within [x_jl, x_{jl + 1 + two}) (the axis' end: up to it) and
        # keep these cells: the bounds of that range
        end = jl + 1 + two
        bounds = (ax.take(jl), np.where(end < ax.size - 1, ax.take(np.minimum(end, ax.size - 1)),
                                        np.inf))
        self.rows = (key, (z0a, dza, z0b, dzb) + points, bounds)
        return self.rows[1]

    def drop_constant(self, soc_rows):
        """:meth:`drop` of a SOC that is the same every second, ``soc_rows`` (n, 1) (the first
        guess of the fixed point: SOC_0): one row inside the axis in the cell's arithmetic with
        its fraction a scalar (the same numbers), otherwise :meth:`drop` of the full array."""
        n, N = self.base.shape
        if n == 1 and N:
            s = float(soc_rows[0, 0])
            ax, points = self.soc_axis, self.soc_points
            if points[0] <= s <= points[-1]:
                j = min(bisect.bisect_right(points, s) - 1, ax.size - 2)  # MATCH - 1, as drop's
                z0a, dza, _, _, x0, w, _, _ = self._row_columns(np.array([j]), np.array([False]))
                fs = (s - x0) / w
                return fs * dza + z0a
        full = np.empty((n, N))
        full[...] = soc_rows  # a writable copy
        return self.drop(full)

    def drop(self, soc):
        one = self.one_row  # one row's last cells: (SOC from, SOC below, last cell at the top)
        if one is not None and soc.shape == self.base.shape:
            lo, hi = float(soc.min()), float(soc.max())
            if one[0] <= lo and (hi < one[1] or one[2] and hi == one[1]):
                return self._drop_rows(soc, None, None)  # in the cells of the last call
        ax = self.soc_axis
        if soc.size:
            if soc.ndim == 2 and soc.shape[0] == self.base.shape[0]:
                if soc.shape[0] == 1:  # one row (a single run): its bounds and cells as floats
                    lo, hi = float(soc.min()), float(soc.max())
                    if ax[0] <= lo and hi <= ax[-1]:
                        if self.rows is not None and lo >= self.rows[2][0][0] and (
                                hi < self.rows[2][1][0]):  # in the cells of the last call
                            return self._drop_rows(soc, None, None)
                        # MATCH(x, axis, 1) - 1, at most n - 2 (axis_cell's; no NaN here)
                        points, top = self.soc_points, ax.size - 2
                        jl = min(bisect.bisect_right(points, lo) - 1, top)
                        span = min(bisect.bisect_right(points, hi) - 1, top) - jl
                        if span <= 1:
                            return self._drop_rows(soc, np.array([jl]), np.array([span == 1]))
                    inside = False
                else:
                    row_lo, row_hi = soc.min(axis=1), soc.max(axis=1)
                    inside = ax[0] <= row_lo.min() and row_hi.max() <= ax[-1]
                    if inside and self.rows is not None and (row_lo >= self.rows[2][0]).all() and (
                            row_hi < self.rows[2][1]).all():  # in the cells of the last call
                        return self._drop_rows(soc, None, None)
                if inside:
                    # the rows' cells: MATCH(x, axis, 1) - 1, at most n - 2 (axis_cell's)
                    top = ax.size - 2
                    jl = np.minimum(np.searchsorted(ax, row_lo, side="right") - 1, top)
                    span = np.minimum(np.searchsorted(ax, row_hi, side="right") - 1, top)
                    span -= jl
                    if span.max() <= 1:
                        return self._drop_rows(soc, jl, span == 1)
            lo, hi = float(np.min(soc)), float(np.max(soc))
            jl, jh = (int(x) for x in axis_cell(ax, np.array([lo, hi]))[0])
            if jl == jh and ax[0] <= lo and hi <= ax[-1]:
                z0, dz = self._column(jl)  # one SOC cell, inside the axis: axis_cell's fraction
                x0 = ax[jl]
                return z0 + (soc - x0) / (ax[jl + 1] - x0) * dz
            if jh - jl < 4:  # a few SOC cells: their columns, gathered (no table lookups)
                j, fs = axis_cell(ax, soc)
                z0, dz = self._stack(jl, jh)
                at = (j - jl) * soc.size + np.arange(soc.size).reshape(soc.shape)
                return z0.take(at) + fs * dz.take(at)
        j, fs = axis_cell(ax, soc)
        T, k, ns, f = self.T, self.base + j, self.ns, self.fp
        z0 = lerp(T.take(k, mode=WRAP), T.take(k + ns, mode=WRAP), f)
        z1 = lerp(T.take(k + 1, mode=WRAP), T.take(k + (ns + 1), mode=WRAP), f)
        return lerp(z0, z1, fs)

    def _drop_rows(self, soc, jl, two):
        """:meth:`drop` where every row's SOC lies inside the axis, in cell ``jl[r]`` or (where
        ``two[r]``) ``jl[r] + 1``: a second is in the upper cell where SOC >= x_{jl + 1}
        (``jl`` None: in the cells of the last call)."""
        z0a, dza, z0b, dzb, x0, w, xb, wb = self._row_columns(jl, two)
        if z0b is z0a:  # no row in two cells
            fs = soc - x0
            fs /= w
            fs *= dza
            fs += z0a
            return fs
        up = soc >= xb
        if isinstance(x0, np.ndarray):  # rows: the cells' values per operand (a row without
            fs = soc - np.where(up, xb, x0)  # an upper cell has none to compute: not set)
            fs /= np.where(up, wb, w)
            fs *= np.where(up, dzb, dza)
            fs += np.where(up, z0b, z0a)
            return fs
        # one row in two cells: each second's value in both, the upper one's taken where SOC >=
        # x_{jl + 1} (the same arithmetic per second, fewer selections)
        lower = soc - x0
        lower /= w
        lower *= dza
        lower += z0a
        upper = soc - xb
        upper /= wb
        upper *= dzb
        upper += z0b
        return np.where(up, upper, lower)

    def _stack(self, jl, jh):
        """The columns of SOC cells jl .. jh stacked, (m, n, N) each."""
        key = (jl, jh)
        if key not in self.columns:
            cols = [self._column(j) for j in range(jl, jh + 1)]
            self.columns[key] = (np.stack([c[0] for c in cols]), np.stack([c[1] for c in cols]))
        return self.columns[key]


def _rows(power_W, *values):
    """Powers as (n, N) and the per-variant values (scalars, (n,) or (n, 1)) as (n, 1)."""
    p = np.asarray(power_W, dtype=float)
    P = p.reshape(1, -1) if p.ndim < 2 else p
    n = P.shape[0]
    return (P,) + tuple(_column_of(x, n) for x in values)


def _column_of(x, n):
    """A per-variant value (scalar, (n,) or (n, 1)) as an (n, 1) column."""
    a = np.asarray(x, dtype=float).reshape(-1, 1)
    return a if a.shape[0] == n else np.broadcast_to(a, (n, 1))


def simulate_battery(power_W, table: VoltageDropTable, nominal_voltage_V, capacity_Ah,
                     soc_initial, soc_min, max_iterations=60, compiled=None) -> BatteryTrace:
    """The battery through the cycle, second by second (paper 2.5 steps 1-9; MODEL.md 5).

    The recursion SOC_{i+1} = SOC_i - dQ_i(P_i, dV(P_i, SOC_i)) / Q_0 is solved vectorised, by
    fixed-point iteration on the whole SOC trace (dV depends only weakly on SOC, so each pass gains
    several digits); it stops when the voltage drops of a pass reproduce themselves to 1e-13 V,
    and falls back to the explicit second-by-second loop (:func:`simulate_battery_sequential`) if
    that has not happened within ``max_iterations``. Both give the same numbers to rounding.

    Variants: ``power_W`` of shape (n, N) and per-variant values that are scalars, (n,) or (n, 1)
    give a trace of (n, N) arrays, every row the numbers it gets alone (each stops iterating at
    its own convergence); ``iterations`` is then the largest count.

    ``compiled`` (None: :func:`xlsim.runs.jit.enabled`): the recursion runs instead as the
    compiled second-by-second loop :func:`sequential_battery` (``iterations`` is then 0, as for
    :func:`simulate_battery_sequential`).
    """
    if _jit.enabled() if compiled is None else compiled:
        arrays = _compiled(power_W, table, nominal_voltage_V, capacity_Ah, soc_initial,
                           soc_min, trace=True)
        if arrays is not None:
            return BatteryTrace(*arrays, 0)
    shape = np.shape(power_W)
    P, V, cap, soc0, smin = _rows(power_W, nominal_voltage_V, capacity_Ah, soc_initial, soc_min)
    out, iterations = _fixed_point(P, table, V, cap, soc0, smin, max_iterations, True)
    soc_eos = (out["q"] - out["dQ"]) / cap
    # SOC_0 after a recharge (none: SOC_end itself, a copy: the trace's arrays are its own)
    soc_next = np.where(out["rc"] > 0, soc0, soc_eos) if out.get("recharged", True) else (
        soc_eos.copy())
    current = out["A"] if "A" in out else current_A(P, out["V"])  # the pass's, where kept
    arrays = (out["soc"], out["q"], out["dV"], out["V"], current, out["dQ"], soc_eos, out["rc"],
              soc_next)
    return BatteryTrace(*(a.reshape(shape) for a in arrays), iterations)


def _fixed_point(P, table, V, cap, soc0, smin, max_iterations, trace):
    """The fixed-point iteration of :func:`simulate_battery` on powers ``P`` (n, N), per-variant
    values (n, 1). ``trace``: ({soc, q, dV, V, dQ, rc}: (n, N) arrays, iterations); otherwise
    ({dQ, rc, soc_end}: per-variant totals (n,), iterations), without keeping the traces."""
    n, N = P.shape
    keys = ("soc", "q", "dV", "V", "dQ", "rc")
    if trace:  # one variant: its arrays are those of the pass that converges
        out = {} if n == 1 else {k: np.empty((n, N)) for k in keys}
    else:
        out = {"dQ": np.empty(n), "rc": np.zeros(n, dtype=np.int64), "soc_end": np.full(n, np.nan)}

    def store(c, soc, q_start, dV, v, dQ, recharge, s0, capc):
        """Keep the converged rows ``c`` (their values: the arrays given, rows aligned with c)."""
        if trace:
            for key, arr in (("soc", soc), ("q", q_start), ("dV", dV), ("V", v), ("dQ", dQ),
                             ("rc", recharge)):
                out[key][c] = arr
            return
        out["dQ"][c] = np.sum(dQ, axis=1)
        out["rc"][c] = np.sum(recharge, axis=1)
        if N:  # SOC_{N}: after a recharge in the last second, SOC_0
            out["soc_end"][c] = np.where(recharge[:, -1] > 0, s0[:, 0],
                                         (q_start[:, -1] - dQ[:, -1]) / capc[:, 0])

    iterations = np.zeros(n, dtype=np.int64)
    lookup = _DropLookup(table, P)
    rows = np.arange(n)
    Pa, Va, capa, s0a, sma = P, V, cap, soc0, smin
    dV = lookup.drop_constant(s0a)  # SOC_0 every second
    sign = np.sign(P)  # sign(P_i) of every pass
    for iteration in range(1, max_iterations + 1):
        v = signed_terminal_voltage_V(sign, dV, Va)
        current = current_A(Pa, v)
        dQ = charge_Ah(current)
        q_start, recharge, recharged = _integrate_charge_rows(dQ, capa, s0a, sma)
        soc = q_start / capa
        dV_new = lookup.drop(soc)
        # this pass's trace is consistent where dV_i = dV(P_i, SOC_i) to 1e-13 V
        change = dV_new - dV
        if n == 1 and trace:  # one variant: the same test, on a float
            if float(np.abs(change, out=change).max(initial=0.0)) <= 1e-13:
                out.update(soc=soc, q=q_start, dV=dV, V=v, A=current, dQ=dQ, rc=recharge,
                           recharged=recharged)
                iterations[:] = iteration
                break
            dV = dV_new
            continue
        conv = np.abs(change, out=change).max(axis=1, initial=0.0) <= 1e-13
        if conv.any():
            all_rows = conv.all()
            if all_rows and trace and rows.size == n:  # every row at once: the arrays as they are
                out.update(soc=soc, q=q_start, dV=dV, V=v, dQ=dQ, rc=recharge)
                iterations[:] = iteration
                break
            pick = (lambda x: x) if all_rows else (lambda x: x[conv])  # noqa: E731
            store(rows[conv], *(pick(x) for x in (soc, q_start, dV, v, dQ, recharge, s0a,
                                                    capa)))
            iterations[rows[conv]] = iteration
            if all_rows:
                break
            keep = np.flatnonzero(~conv)
            rows, lookup = rows[keep], lookup.subset(keep)
            Pa, Va, capa, s0a, sma, dV_new, sign = (x[keep] for x in (Pa, Va, capa, s0a, sma,
                                                                     dV_new, sign))
        dV = dV_new
    else:
        if trace:
            for key in keys:
                out.setdefault(key, np.empty((n, N)))
        for r in rows:  # not converged: the explicit loop
            tr = simulate_battery_sequential(P[r], table, float(V[r, 0]), float(cap[r, 0]),
                                             float(soc0[r, 0]), float(smin[r, 0]))
            store([r], *(x[None] for x in (tr.soc, tr.charge_Ah, tr.voltage_drop_V, tr.voltage_V,
                                           tr.dQ_Ah, tr.recharge, soc0[r], cap[r])))
    return out, int(np.max(iterations, initial=0))


def battery_totals(power_W, table: VoltageDropTable, nominal_voltage_V, capacity_Ah, soc_initial,
                   soc_min, compiled=None):
    """dQ_total (Ah), the number of recharges and SOC at the end of the cycle of every variant
    (paper 2.5 steps 1-10), each (n,): :func:`simulate_battery` of ``power_W`` (n, N) summed, or,
    ``compiled`` (None: :func:`xlsim.runs.jit.enabled`), the compiled loop keeping totals only."""
    if _jit.enabled() if compiled is None else compiled:
        arrays = _compiled(power_W, table, nominal_voltage_V, capacity_Ah, soc_initial,
                           soc_min, trace=False)
        if arrays is not None:
            return arrays
    P, V, cap, soc0, smin = _rows(power_W, nominal_voltage_V, capacity_Ah, soc_initial, soc_min)
    out, _ = _fixed_point(P, table, V, cap, soc0, smin, 60, False)
    return out["dQ"], out["rc"], out["soc_end"]


def _compiled(power_W, table: VoltageDropTable, nominal_voltage_V, capacity_Ah, soc_initial,
              soc_min, trace=True):
    """:func:`sequential_battery` compiled (:func:`xlsim.runs.jit.compiled`); None if numba
    cannot be loaded. ``trace``: the nine arrays of a :class:`BatteryTrace` shaped like
    ``power_W``; otherwise (dQ_total (n,) Ah, summed by numpy along time, recharges (n,), SOC_end
    (n,))."""
    loop = _jit.compiled(sequential_battery)
    if loop is None:
        return None
    shape = np.shape(power_W)
    ro = _jit.readonly
    P, V, cap, soc0, smin = _rows(power_W, nominal_voltage_V, capacity_Ah, soc_initial, soc_min)
    n, N = P.shape
    dq = np.empty((n, N))
    recharges = np.zeros(n, dtype=np.int64)
    soc_end = np.empty(n)
    out = np.empty((8, n, N) if trace else (8, 0, 0))
    loop(ro(P), ro(table.power_W), ro(table.soc), ro(table.voltage_drop_V), ro(V[:, 0]),
         ro(cap[:, 0]), ro(soc0[:, 0]), ro(smin[:, 0]), dq, recharges, soc_end, out)
    if not trace:
        return np.sum(dq, axis=1), recharges, soc_end
    soc, q, dV, v, a, eos, rc, nxt = (x.reshape(shape) for x in out)
    return soc, q, dV, v, a, dq.reshape(shape), eos, rc, nxt


def simulate_battery_sequential(power_W, table: VoltageDropTable, nominal_voltage_V, capacity_Ah,
                                soc_initial, soc_min) -> BatteryTrace:
    """The paper's steps 1-9 literally, one second after the other (reference implementation):
    :func:`sequential_battery` run as plain Python (one variant, or (n, N) powers)."""
    shape = np.shape(power_W)
    P, V, cap, soc0, smin = _rows(power_W, nominal_voltage_V, capacity_Ah, soc_initial, soc_min)
    n, N = P.shape
    dq = np.empty((n, N))
    trace = np.empty((8, n, N))
    sequential_battery(P, np.asarray(table.power_W, dtype=float),
                       np.asarray(table.soc, dtype=float),
                       np.asarray(table.voltage_drop_V, dtype=float), V[:, 0], cap[:, 0],
                       soc0[:, 0], smin[:, 0], dq, np.zeros(n, dtype=np.int64), np.empty(n),
                       trace)
    soc, q, dV, v, a, eos, rc, nxt = (x.reshape(shape) for x in trace)
    return BatteryTrace(soc, q, dV, v, a, dq.reshape(shape), eos, rc, nxt, 0)


def battery_second(power_W, charge_start_Ah, capacity_Ah, nominal_voltage_V, soc_min,
                   full_charge_Ah, power_axis, soc_axis, drop_table, power_cells_per_unit=-1.0,
                   soc_cells_per_unit=-1.0):
    """One second of the battery (paper 2.5 steps 2-9) for one variant, scalars: the step that
    :func:`sequential_battery` and the fused loop of :mod:`xlsim.runs.fused` repeat.

    From P_i (W) and Q_i (Ah, the charge at the start of the second): SOC_i = Q_i / Q_0;
    2. dV_i = dV(|P_i|, SOC_i) (V, :func:`xlsim.physics.maps.bilinear_value` in the table given
    by its axes and values); 3. V_i (:func:`terminal_voltage_V`); 4. A_i (:func:`current_A`);
    5. dQ_i (:func:`charge_Ah`); 6. Q_end = Q_i - dQ_i; 7. SOC_end = Q_end / Q_0; 8. SOC_end <
    SOC_min: a stationary recharge, Q_{i+1} = ``full_charge_Ah`` (SOC_0 Q_0), else 9.
    Q_{i+1} = Q_end. Returns ``(SOC_i, dV_i, V_i, A_i, dQ_i, SOC_end, recharged, Q_{i+1})``.
    The cells per unit of the two axes as :func:`xlsim.physics.maps.cell_of` takes them.
    """
    soc = charge_start_Ah / capacity_Ah
    dv = bilinear_value(power_axis, soc_axis, drop_table, abs(power_W), soc,   # 2
                        power_cells_per_unit, soc_cells_per_unit)
    v = terminal_voltage_V(power_W, dv, nominal_voltage_V)                    # 3
    current = current_A(power_W, v)                                           # 4
    dq = charge_Ah(current)                                                   # 5
    q_end = charge_start_Ah - dq                                              # 6
    soc_end = q_end / capacity_Ah                                             # 7
    recharged = soc_end < soc_min                                             # 8
    return soc, dv, v, current, dq, soc_end, recharged, full_charge_Ah if recharged else q_end


INTERLEAVE = 8
"""Variants advanced together, second by second, in :func:`sequential_battery`: their recursions
are independent, so a CPU running it compiled overlaps them (one variant alone is bound by the
latency of its chain of divisions; measured about x2 faster with 4 to 16)."""


def sequential_battery(power_W, power_axis, soc_axis, drop_table, nominal_voltage_V, capacity_Ah,
                       soc_initial, soc_min, dq_out, recharges_out, soc_end_out, trace_out):
    """The battery of n variants, one second after the other (paper 2.5 steps 1-9), as a plain
    loop: the reference, and what :mod:`xlsim.runs.jit` compiles as it stands.

    ``power_W`` is (n, N), P_i of each variant in W (step 1: ED_m - E_regen + P_aux); the
    voltage-drop table is given by its axes (|P| in W, SOC) and values (V); ``nominal_voltage_V``
    (V), ``capacity_Ah`` (Ah), ``soc_initial`` and ``soc_min`` (fractions) are (n,). For each
    second i, with Q = SOC_0 Q_0 at the start (steps 2-9: :func:`battery_second`):

    2. dV_i = dV(|P_i|, SOC_i), V (:func:`xlsim.physics.maps.bilinear_value`);
    3. V_i = V_nominal - sign(P_i) dV_i (:func:`terminal_voltage_V`);
    4. A_i = P_i / V_i (:func:`current_A`); 5. dQ_i = A_i / 3600 (:func:`charge_Ah`);
    6. Q_end = Q_i - dQ_i; 7. SOC_end = Q_end / Q_0;
    8. SOC_end < SOC_min: one stationary recharge, Q_{i+1} = SOC_0 Q_0 (else Q_{i+1} = Q_end);
    9. SOC_{i+1} = Q_{i+1} / Q_0, next second.

    Writes dQ_i (Ah) into ``dq_out`` (n, N), the number of recharges into ``recharges_out`` (n,),
    SOC at the end of the cycle (after a recharge in its last second) into ``soc_end_out`` (n,)
    and, when ``trace_out`` is (8, n, N) (not (8, 0, 0)), SOC_i, Q_i, dV_i, V_i, A_i, SOC_end,
    recharge_i and SOC_{i+1} into it. :data:`INTERLEAVE` variants advance together (the same
    operations per variant, so the same numbers as one after the other).
    """
    n, N = power_W.shape
    full = trace_out.shape[1] > 0
    B = INTERLEAVE
    q = np.empty(B)
    q_full = np.empty(B)
    count = np.zeros(B, dtype=np.int64)
    last = np.empty(B)
    for r0 in range(0, n, B):
        m = min(B, n - r0)
        for k in range(m):
            q_full[k] = soc_initial[r0 + k] * capacity_Ah[r0 + k]
            q[k] = q_full[k]
            count[k] = 0
            last[k] = np.nan
        for i in range(N):
            for k in range(m):
                r = r0 + k
                soc, dv, v, current, dq, soc_end, recharged, q_next = battery_second(
                    power_W[r, i], q[k], capacity_Ah[r], nominal_voltage_V[r], soc_min[r],
                    q_full[k], power_axis, soc_axis, drop_table)                   # 2-9
                dq_out[r, i] = dq
                if recharged:
                    count[k] += 1
                last[k] = soc_initial[r] if recharged else soc_end
                if full:
                    trace_out[0, r, i] = soc
                    trace_out[1, r, i] = q[k]
                    trace_out[2, r, i] = dv
                    trace_out[3, r, i] = v
                    trace_out[4, r, i] = current
                    trace_out[5, r, i] = soc_end
                    trace_out[6, r, i] = 1.0 if recharged else 0.0
                    trace_out[7, r, i] = last[k]
                q[k] = q_next
        for k in range(m):
            recharges_out[r0 + k] = count[k]
            soc_end_out[r0 + k] = last[k]


def stationary_charging_losses_kWh(table: VoltageDropTable, charging_power_W, soc_initial,
                                   soc_min, soc_end, capacity_Ah, recharges, drops_V=None):
    """SCL, the energy lost in all stationary recharges (paper 2.5; MODEL.md 5 and 9), kWh.

    ``SCL = n (dV(P_chg, SOC_0) + dV(P_chg, SOC_min))/2 (SOC_0 - SOC_min) Q_0 / 1000
    + (dV(P_chg, SOC_0) + dV(P_chg, SOC_end))/2 (SOC_0 - SOC_end) Q_0 / 1000``: the mean
    over-potential times the charge put back, for the n recharges within the cycle and the final
    one. (The paper's last factor is dQ_total, equal to this for n = 0: MODEL.md 9.)

    ``drops_V``: ``(dV(P_chg, SOC_0), dV(P_chg, SOC_min))`` (V) where the caller has them
    (:func:`charging_drops_V`, kept for a parameter set: they do not depend on the cycle), or
    ``(dV(P_chg, SOC_0), dV(P_chg, SOC_min), dV(P_chg, SOC_end))`` where it also has the last
    (the compiled loop of a single run looks it up, :func:`xlsim.runs.fused.summary_run`).
    """
    if drops_V is not None and len(drops_V) == 3:
        dv0, dv_min, dv_end = drops_V
    else:
        dv0, dv_min = (charging_drops_V(table, charging_power_W, soc_initial, soc_min)
                       if drops_V is None else drops_V)
        dv_end = table.drop_at(charging_power_W, soc_end)
    within = recharges * (dv0 + dv_min) / 2.0 * (soc_initial - soc_min) * capacity_Ah / 1000.0
    final = (dv0 + dv_end) / 2.0 * (soc_initial - soc_end) * capacity_Ah / 1000.0
    return within + final


def charging_drops_V(table: VoltageDropTable, charging_power_W, soc_initial, soc_min):
    """The over-potentials dV(P_chg, SOC_0) and dV(P_chg, SOC_min) of a stationary recharge (V,
    :func:`stationary_charging_losses_kWh`): ``(dv0, dv_min)``."""
    return table.drop_at(charging_power_W, soc_initial), table.drop_at(charging_power_W, soc_min)


def plug_energy_kWh_per_100km(nominal_voltage_V, dQ_total_Ah, scl_kWh, distance_km,
                              charger_efficiency=1.0):
    """ED_el = (V_nominal dQ_total / 1000 + SCL) / (0.01 L_DC) / eta_chg (paper 2.5), kWh/100 km."""
    return (nominal_voltage_V * dQ_total_Ah / 1000.0 + scl_kWh) / (0.01 * distance_km) / (
        charger_efficiency)


def fuel_energy_kWh_per_100km(nominal_voltage_V, dQ_total_Ah, distance_km, generator_efficiency,
                              gear_efficiency, engine_efficiency):
    """Charge sustaining: ED_f = V_nominal dQ_total / (1000 eta_gen eta_gears eta_engine 0.01 L_DC).

    Paper 2.5: the engine and its generator put back all the charge the cycle removed, so no plug
    electricity is used; kWh of fuel per 100 km.
    """
    return nominal_voltage_V * dQ_total_Ah / (
        1000.0 * generator_efficiency * gear_efficiency * engine_efficiency * 0.01 * distance_km)
