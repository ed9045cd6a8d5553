"""Machine maps (paper 2.3, motor; 2.4, generator): efficiency tables and maximum-torque curves.

A map is a table of efficiencies on a regular or irregular grid of torque (N m) by speed (rpm),
looked up with bilinear interpolation; outside the grid the lookup clamps to the edge. The map
carries its maximum-torque curve T_max(speed), linear between its points and clamped at the ends.

Resizing (paper 2.6) scales the torque axis by k = T_resized / T_base:
eta_k(T, Omega) = eta(T / k, Omega) and T_max,k(Omega) = k T_max(Omega).

The same index arithmetic is written as INDEX/MATCH formulas in the workbook: for an axis x_0 < ...
< x_{n-1} and a value x, the cell index is ``i = min(MATCH(clamp(x), axis, 1), n - 1)`` (1-based),
the fraction ``f = (clamp(x) - x_i) / (x_{i+1} - x_i)``, and the value
``z = z_00 + f_T (z_10 - z_00)`` ... spelt out in :func:`bilinear`.
"""

from __future__ import annotations

import numpy as np

from ..core.kept import MISSING, KeptByIdentity
from ..core.records import frozen_record

RAD_PER_S_PER_RPM = 2.0 * np.pi / 60.0
"""One rpm in rad/s."""

WRAP = "wrap"
"""The ``mode`` of the lookups' ``take``: their indices are cells 0 .. n - 2 of an axis (and the
grid points beside them) by construction, for which every mode takes the same values; "wrap"
skips the range checks of the default "raise" (about a quarter of the cost of a gather)."""


def rpm_from_rad_per_s(omega_rad_per_s):
    """Shaft speed in rpm from rad/s (rpm appears only on map axes, MODEL.md 0)."""
    return np.asarray(omega_rad_per_s) / RAD_PER_S_PER_RPM


class Axis:
    """A strictly increasing grid axis prepared for lookups (MATCH type 1, clamped: :func:`axis_cell`).

    Looked up by arithmetic, without a search: the axis range is cut into equal bins no wider than
    half the narrowest cell (a regular axis: its cells), each bin knows the cell of its left edge,
    and the cell of ``x`` is that of its bin, corrected by one where ``x`` lies beyond a grid
    point inside the bin or rounding put it into the bin beside; so the cell and the fraction are
    exactly those of a binary search. An axis that would need more than :attr:`MAX_BINS` bins is
    searched (``searchsorted``). Units those of the axis.
    """

    MAX_BINS = 4096

    def __init__(self, axis):
        a = np.asarray(axis, dtype=float)
        self.a = a
        self.lo = float(a[0])
        self.hi = float(a[-1])
        self.n = a.size
        d = np.diff(a)
        self.upper = a[1:]  # x_{i+1} of cell i
        self.width = d      # x_{i+1} - x_i of cell i
        # every cell exactly as wide (0, 250, 500 ... rpm): that width, a float (dividing by it is
        # dividing by each cell's width, bit for bit, without gathering the widths)
        self.step = float(d[0]) if a.size >= 2 and bool(np.all(d == d[0])) else None
        self.regular = bool(a.size >= 2 and np.all(np.abs(d - d[0]) <= 1e-12 * abs(d[0])))
        self.bins = None  # cell of each bin's left edge; None: cells are the bins (regular)
        if a.size < 2:
            self.inv_step = 0.0
        elif self.regular:
            self.inv_step = 1.0 / float(d[0])
            self.top = self.n - 2
        else:
            width = 0.5 * float(np.min(d))
            count = int(np.ceil((self.hi - self.lo) / width)) if width > 0 else self.MAX_BINS + 1
            if count <= self.MAX_BINS:
                self.inv_step = 1.0 / width
                edges = self.lo + np.arange(count + 1) * width
                self.bins = np.minimum(np.searchsorted(a, edges, side="right") - 1, self.n - 2)
                self.top = count
            else:
                self.inv_step = None

    def same(self, other: "Axis") -> bool:
        """The same points as ``other`` (then one cell lookup serves both)."""
        return self is other or (self.n == other.n and bool(np.array_equal(self.a, other.a)))

    def cell(self, x):
        """Lower grid index ``i`` and fraction ``f`` of ``x``, clamped at the ends.

        ``0 <= i <= n - 2`` and ``0 <= f <= 1`` with the clamped value
        ``axis[i] + f (axis[i+1] - axis[i])``: Excel's ``MATCH(x, axis, 1)`` (1-based) limited to
        ``n - 1``, minus one. NaN gives the last cell (numpy's searchsorted puts NaN after every
        point) and a NaN fraction.
        """
        a = self.a
        if np.ndim(x) == 0:  # scalar: plain floats (numpy's per-call overhead dominates here)
            i, f = cell_of(a, float(x))
            return int(i), float(f)
        xc = np.maximum(np.asarray(x, dtype=float), self.lo)  # clamped (NaN stays NaN)
        np.minimum(xc, self.hi, out=xc)
        if self.inv_step is not None:
            # the guess (NaN: the last cell, as searchsorted) may sit one cell beside MATCH's
            # where x is within rounding of a grid point: corrected both ways (rarely needed,
            # so looked at first: fewer passes over the values)
            if self.lo == 0.0:  # (x - x_0) / bin width in one product: x - 0 = x
                u = xc * self.inv_step
            else:
                u = xc - self.lo
                u *= self.inv_step
            i = np.fmin(u, self.top, out=u).astype(np.intp)
            if self.bins is not None:
                i = self.bins.take(i, mode=WRAP)
            x0 = a.take(i, mode=WRAP)
            low = x0 > xc
            moved = bool(low.any())
            if not moved:
                # no guess is too high; none is too low where every f < 1 (x >= x_{i+1} gives
                # x - x_i >= x_{i+1} - x_i, rounded alike, so f >= 1): then the guess is the cell
                # (f = 1 at the top end or by rounding, or NaN: looked at below)
                f = xc - x0
                f /= self.width.take(i, mode=WRAP) if self.step is None else self.step
                if f.size and f.max() < 1.0:
                    return i, f
            if moved:
                i -= low
            high = self.upper.take(i, mode=WRAP) <= xc
            if high.any():
                i += high
                np.minimum(i, self.n - 2, out=i)
                moved = True
            if moved:
                x0 = a.take(i, mode=WRAP)
        else:
            i = np.searchsorted(a, xc, side="right") - 1
            np.minimum(i, self.n - 2, out=i)
            x0 = a.take(i, mode=WRAP)
        # f = (x - x_i) / (x_{i+1} - x_i), the cell's width taken from the axis' differences
        xc -= x0
        xc /= self.width.take(i, mode=WRAP) if self.step is None else self.step
        return i, xc


_AXES = KeptByIdentity(65)  # an axis array -> its Axis (cleared above 64)


def prepared_axis(axis) -> Axis:
    """The :class:`Axis` of an axis array (cached while the array lives; an Axis is returned as is)."""
    if isinstance(axis, Axis):
        return axis
    ax = _AXES.get(axis)
    if ax is not MISSING:
        return ax
    ax = Axis(axis)
    if isinstance(axis, np.ndarray) and unchangeable(axis):  # an array that can change: made anew
        _AXES.keep(ax, axis)
    return ax


def axis_cell(axis, x):
    """Lower grid index and fraction of ``x`` on a strictly increasing ``axis``, clamped at the ends.

    Returns ``(i, f)`` with ``0 <= i <= n - 2`` and ``0 <= f <= 1`` such that the clamped value is
    ``axis[i] + f (axis[i+1] - axis[i])``. This is Excel's ``MATCH(x, axis, 1)`` (1-based) limited to
    ``n - 1``, minus one (:meth:`Axis.cell`; ``axis`` an array or an :class:`Axis`).
    """
    return prepared_axis(axis).cell(x)


def lerp(y0, y1, f):
    """y0 + f (y1 - y0): the value at fraction ``f`` of a cell between ``y0`` and ``y1``."""
    return y0 + f * (y1 - y0)


def interpolate_cell(z00, z01, z10, z11, f_row, f_col):
    """Bilinear value in a cell from its four corners: ``z0 = z00 + f_c (z01 - z00)``,
    ``z1 = z10 + f_c (z11 - z10)``, ``z = z0 + f_r (z1 - z0)`` (two steps along the column axis,
    one along the row axis, the order of the workbook's formulas)."""
    return lerp(lerp(z00, z01, f_col), lerp(z10, z11, f_col), f_row)


def cell_of(axis, x, cells_per_unit=-1.0):
    """:meth:`Axis.cell` of one value, written as a plain loop (compiled as it stands by
    :mod:`xlsim.runs.jit`): ``(i, f)`` with the same cell and fraction. The cell a regular
    axis would have is tried first (on a regular axis it is the cell, but where rounding puts
    ``x`` beside a grid point), a binary search finds it otherwise. ``cells_per_unit``:
    (n - 1) / (x_{n-1} - x_0) when the caller has it (a compiled loop saves a division)."""
    n = axis.shape[0]
    lo = axis[0]
    hi = axis[n - 1]
    xc = x
    if xc < lo:
        xc = lo
    if xc > hi:
        xc = hi
    if xc != xc:  # NaN: numpy's searchsorted puts it after every point
        i = n - 2
    else:
        if cells_per_unit < 0:
            cells_per_unit = (n - 1) / (hi - lo)
        i = min(int((xc - lo) * cells_per_unit), n - 2)
        if axis[i] <= xc and (i == n - 2 or xc < axis[i + 1]):
            x0 = axis[i]
            return i, (xc - x0) / (axis[i + 1] - x0)
        a, b = 0, n  # upper bound: the first index with axis[k] > xc
        while a < b:
            m = (a + b) >> 1
            if axis[m] <= xc:
                a = m + 1
            else:
                b = m
        i = a - 1
        if i > n - 2:
            i = n - 2
    x0 = axis[i]
    return i, (xc - x0) / (axis[i + 1] - x0)


def bilinear_value(row_axis, col_axis, table, row_value, col_value, row_cells_per_unit=-1.0,
                   col_cells_per_unit=-1.0):
    """:func:`bilinear` of one point (scalars; a plain loop that :mod:`xlsim.runs.jit`
    compiles as it stands; the cells per unit of the axes as :func:`cell_of` takes them)."""
    i, fr = cell_of(row_axis, row_value, row_cells_per_unit)
    j, fc = cell_of(col_axis, col_value, col_cells_per_unit)
    return interpolate_cell(table[i, j], table[i, j + 1], table[i + 1, j], table[i + 1, j + 1],
                            fr, fc)


def linear(axis, values, x, cell=None):
    """Linear interpolation of ``values`` over ``axis`` at ``x``, clamped at the ends (1-D lookup).

    ``cell`` is ``axis_cell(axis, x)`` when the caller has it already.
    """
    i, f = axis_cell(axis, x) if cell is None else cell
    values = np.asarray(values, dtype=float)
    # values[1:] at i: the value at i + 1
    return lerp(values.take(i, mode=WRAP), values[1:].take(i, mode=WRAP), f)


def bilinear_at(table, row_cell, col_cell):
    """Bilinear interpolation in ``table[row, col]`` at given cells ``(i, f_r)`` and ``(j, f_c)``
    (:func:`interpolate_cell`)."""
    table = np.asarray(table, dtype=float)
    (i, fr), (j, fc) = row_cell, col_cell
    n_col = table.shape[1]
    flat = table.ravel()
    k = i * n_col + j
    # the corners k, k + 1, k + n_col, k + n_col + 1 taken at k from views shifted by those
    return interpolate_cell(flat.take(k, mode=WRAP), flat[1:].take(k, mode=WRAP),
                            flat[n_col:].take(k, mode=WRAP), flat[n_col + 1:].take(k, mode=WRAP),
                            fr, fc)


def bilinear(row_axis, col_axis, table, row_value, col_value):
    """Bilinear interpolation in ``table[row, col]``, clamped to the grid edges (paper 2.3).

    ``z = (1-f_r)(1-f_c) z00 + f_r (1-f_c) z10 + (1-f_r) f_c z01 + f_r f_c z11``, written as two
    linear steps along the column axis and one along the row axis (:func:`bilinear_at`).
    """
    return bilinear_at(table, axis_cell(row_axis, row_value), axis_cell(col_axis, col_value))


@frozen_record  # a frozen dataclass without generated code (start-up, issue 16)
class MachineMap:
    """An electric machine's efficiency map and maximum-torque curve (paper 2.3, 2.4).

    Attributes
    ----------
    torque_Nm : 1-D array, strictly increasing
        Torque axis of the efficiency table (rows), N m, at torque scale 1.
    speed_rpm : 1-D array, strictly increasing
        Speed axis of the efficiency table (columns), rpm.
    efficiency : 2-D array (len(torque_Nm), len(speed_rpm))
        Efficiency, in (0, 1] for a motor; a generator may hold 0 where it recovers nothing.
    max_torque_speed_rpm, max_torque_Nm : 1-D arrays
        The maximum-torque curve T_max(speed) at torque scale 1, N m over rpm.
    name : str
        Where the map came from (file name or "default").
    """

    torque_Nm: np.ndarray
    speed_rpm: np.ndarray
    efficiency: np.ndarray
    max_torque_speed_rpm: np.ndarray
    max_torque_Nm: np.ndarray
    name: str = "map"

    @property
    def max_speed_rpm(self) -> float:
        """Highest speed the map covers, rpm (the machine's speed limit)."""
        return float(min(self.speed_rpm[-1], self.max_torque_speed_rpm[-1]))

    def speed_cell(self, speed_rpm):
        """Cell (index, fraction) of speeds on the efficiency table's speed axis."""
        return axis_cell(self.speed_rpm, speed_rpm)

    def curve_cell(self, speed_rpm, speed_cell=None):
        """Cell of speeds on the max-torque curve's axis (the map's cell when the axes agree)."""
        if speed_cell is not None and shares_axis(self.max_torque_speed_rpm, self.speed_rpm):
            return speed_cell
        return axis_cell(self.max_torque_speed_rpm, speed_rpm)

    def efficiency_at(self, torque_Nm, speed_rpm, torque_scale=1.0, speed_cell=None):
        """eta(T / k, n): bilinear efficiency at torque ``T`` (N m) and speed ``n`` (rpm), scale k.

        ``speed_cell`` is :meth:`speed_cell` of ``speed_rpm``, when the caller has it.
        """
        col = self.speed_cell(speed_rpm) if speed_cell is None else speed_cell
        row = axis_cell(self.torque_Nm, _unscaled(torque_Nm, torque_scale))
        return bilinear_at(self.efficiency, row, col)

    def shares_axes(self, other: "MachineMap") -> bool:
        """The same torque and speed axes as ``other`` (one lookup can serve both maps)."""
        return shares_axis(self.torque_Nm, other.torque_Nm) and shares_axis(self.speed_rpm,
                                                                          other.speed_rpm)

    def efficiency_with(self, other: "MachineMap", use_self, torque_Nm, speed_rpm,
                        torque_scale=1.0, speed_cell=None):
        """:meth:`efficiency_at` of this map where ``use_self``, of ``other`` (a map on the same
        axes, :meth:`shares_axes`) elsewhere: one bilinear lookup in the two tables stacked, so
        the same numbers as each map's own lookup at half the cost."""
        col = self.speed_cell(speed_rpm) if speed_cell is None else speed_cell
        i, fr = axis_cell(self.torque_Nm, _unscaled(torque_Nm, torque_scale))
        rows = self.efficiency.shape[0]
        return bilinear_at(_stacked(self, other), (np.where(use_self, i, i + rows), fr), col)

    def max_torque_at(self, speed_rpm, torque_scale=1.0, curve_cell=None):
        """k T_max(n): maximum torque (N m) at speed ``n`` (rpm) for torque scale k (paper 2.6)."""
        t = linear(self.max_torque_speed_rpm, self.max_torque_Nm, speed_rpm, curve_cell)
        return t if _is_one(torque_scale) else torque_scale * t  # 1 x = x exactly


def _is_one(torque_scale) -> bool:
    """The torque scale is the float 1 (scaling by it changes no value: 1 x = x / 1 = x)."""
    return type(torque_scale) is float and torque_scale == 1.0


def _unscaled(torque_Nm, torque_scale):
    """T / k, the torque on the map's unscaled axis (paper 2.6)."""
    t = np.asarray(torque_Nm)
    return t if _is_one(torque_scale) else t / torque_scale


_STACKED = KeptByIdentity(17)  # two maps -> their stacked efficiency tables (cleared above 16)


def _stacked(first: MachineMap, second: MachineMap) -> np.ndarray:
    """The efficiency tables of two maps on the same axes, one above the other (cached)."""
    table = _STACKED.get2(first, second)
    if table is MISSING:
        table = np.concatenate([np.asarray(first.efficiency, dtype=float),
                                np.asarray(second.efficiency, dtype=float)])
        if unchangeable(first.efficiency) and unchangeable(second.efficiency):
            _STACKED.keep2(table, first, second)
    return table


_SHARED = KeptByIdentity(65)  # two read-only axes -> whether they are the same points (above 64)


def unchangeable(a) -> bool:
    """True for an array that cannot change: read-only, and so is every array it views (the
    rule for every kept value derived from arrays, :mod:`xlsim.core.kept`)."""
    while isinstance(a, np.ndarray):
        if a.flags.writeable:
            return False
        a = a.base
    return True


def shares_axis(a, b) -> bool:
    """True when two axes are the same points (then one cell lookup serves both).

    The answer for two read-only arrays (a bundled or loaded map's: they cannot change) is kept
    while both live, so the comparison is made once, not on every run."""
    if a is b:
        return True
    same = _SHARED.get2(a, b)
    if same is not MISSING:
        return same
    same = a.shape == b.shape and bool(np.array_equal(a, b))
    if unchangeable(a) and unchangeable(b):
        _SHARED.keep2(same, a, b)
    return same
