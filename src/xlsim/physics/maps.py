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

from dataclasses import dataclass

import numpy as np

RAD_PER_S_PER_RPM = 2.0 * np.pi / 60.0
"""One rpm in rad/s."""


def rpm_from_rad_per_s(omega_rad_per_s):
    """Shaft speed in rpm from rad/s (rpm appears only on map axes, MODEL.md 0)."""
    return np.asarray(omega_rad_per_s) / RAD_PER_S_PER_RPM


def axis_cell(axis, x):
    """Lower grid index and fraction of ``x`` on a strictly increasing ``axis``, clamped at the ends.

    Returns ``(i, f)`` with ``0 <= i <= n - 2`` and ``0 <= f <= 1`` such that the clamped value is
    ``axis[i] + f (axis[i+1] - axis[i])``. This is Excel's ``MATCH(x, axis, 1)`` (1-based) limited to
    ``n - 1``, minus one.
    """
    axis = np.asarray(axis, dtype=float)
    lo, hi = float(axis[0]), float(axis[-1])
    if np.ndim(x) == 0:  # scalar: plain floats (numpy's per-call overhead dominates here)
        xc = min(max(float(x), lo), hi)
        i = min(int(np.searchsorted(axis, xc, side="right")) - 1, axis.size - 2)
        x0 = float(axis[i])
        return i, (xc - x0) / (float(axis[i + 1]) - x0)
    xc = np.minimum(np.maximum(x, lo), hi)
    i = np.searchsorted(axis, xc, side="right") - 1
    np.minimum(i, axis.size - 2, out=i)
    x0 = axis[i]
    f = (xc - x0) / (axis[i + 1] - x0)
    return i, f


def linear(axis, values, x, cell=None):
    """Linear interpolation of ``values`` over ``axis`` at ``x``, clamped at the ends (1-D lookup).

    ``cell`` is ``axis_cell(axis, x)`` when the caller has it already.
    """
    i, f = axis_cell(axis, x) if cell is None else cell
    values = np.asarray(values, dtype=float)
    y0 = values.take(i)
    return y0 + f * (values.take(i + 1) - y0)


def bilinear_at(table, row_cell, col_cell):
    """Bilinear interpolation in ``table[row, col]`` at given cells ``(i, f_r)`` and ``(j, f_c)``::

        z0 = z00 + f_c (z01 - z00);  z1 = z10 + f_c (z11 - z10);  z = z0 + f_r (z1 - z0)
    """
    table = np.asarray(table, dtype=float)
    (i, fr), (j, fc) = row_cell, col_cell
    n_col = table.shape[1]
    flat = table.ravel()
    k = i * n_col + j
    z00 = flat.take(k)
    z01 = flat.take(k + 1)
    z10 = flat.take(k + n_col)
    z11 = flat.take(k + n_col + 1)
    z0 = z00 + fc * (z01 - z00)
    z1 = z10 + fc * (z11 - z10)
    return z0 + fr * (z1 - z0)


def bilinear(row_axis, col_axis, table, row_value, col_value):
    """Bilinear interpolation in ``table[row, col]``, clamped to the grid edges (paper 2.3).

    ``z = (1-f_r)(1-f_c) z00 + f_r (1-f_c) z10 + (1-f_r) f_c z01 + f_r f_c z11``, written as two
    linear steps along the column axis and one along the row axis (:func:`bilinear_at`).
    """
    return bilinear_at(table, axis_cell(row_axis, row_value), axis_cell(col_axis, col_value))


@dataclass(frozen=True)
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
        row = axis_cell(self.torque_Nm, np.asarray(torque_Nm) / torque_scale)
        return bilinear_at(self.efficiency, row, col)

    def max_torque_at(self, speed_rpm, torque_scale=1.0, curve_cell=None):
        """k T_max(n): maximum torque (N m) at speed ``n`` (rpm) for torque scale k (paper 2.6)."""
        return torque_scale * linear(self.max_torque_speed_rpm, self.max_torque_Nm, speed_rpm,
                                     curve_cell)


def shares_axis(a, b) -> bool:
    """True when two axes are the same points (then one cell lookup serves both)."""
    return a is b or (a.shape == b.shape and bool(np.array_equal(a, b)))
