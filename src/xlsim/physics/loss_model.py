"""The loss model behind the default motor and generator maps (MODEL.md 8; paper 2.3, 2.4).

The paper's motor map is unpublished; xlsim's default machine is a loss model

    P_loss = k_c T^2 + k_i w^1.5 + k_m w + P_0     (T in N m, w in rad/s, P_loss in W)

with k_c = 0.0246 W/(N m)^2, k_i = 0.12 W/(rad/s)^1.5, k_m = 0.5 W/(rad/s), P_0 = 100 W. Motoring
efficiency is eta = P / (P + P_loss) with mechanical output P = T w; generating efficiency is
eta_gen = max(0, 1 - P_loss / P) with mechanical input P. Both share the maximum-torque curve
T_max(w) = min(T_peak, P_peak / w) (650 N m, 152 kW).

The map grid is 0, 5, 10, 20, 30, 40, then 50 .. 650 N m by 50 (rows) by 0 .. 8000 rpm by 250
(columns): the low-torque rows matter, because most of the motor energy of UDDS and HWFET is drawn
below 50 N m. At zero torque or zero speed the efficiency is undefined (P = 0): the zero row copies
the 5 N m row and the zero column copies the 250 rpm column.

Pure functions, no I/O: ``xlsim/data/make_default_data.py`` writes the shipped CSVs from them, and
a calibration can regenerate the maps for other coefficients (:func:`default_machine_maps`)
without touching files.
"""

from __future__ import annotations

import math

import numpy as np

from .maps import MachineMap

RAD_PER_S_PER_RPM = 2.0 * math.pi / 60.0
"""One rpm in rad/s."""

K_COPPER = 0.0246
"""k_c, W/(N m)^2: copper loss coefficient (P_loss term k_c T^2)."""
K_IRON = 0.12
"""k_i, W/(rad/s)^1.5: iron loss coefficient (P_loss term k_i w^1.5)."""
K_MECH = 0.5
"""k_m, W/(rad/s): mechanical (friction, windage) loss coefficient (P_loss term k_m w)."""
P_CONST_W = 100.0
"""P_0, W: constant loss (inverter, auxiliaries of the drive)."""

PEAK_TORQUE_NM = 650.0
"""T_peak of the default machine, N m."""
PEAK_POWER_W = 152_000.0
"""P_peak of the default machine, W."""

TORQUE_AXIS_NM = np.concatenate([[0.0, 5.0, 10.0, 20.0, 30.0, 40.0],
                                 np.arange(50.0, 650.0 + 1e-9, 50.0)])
"""Default map torque axis, N m: 0, 5, 10, 20, 30, 40, then 50 .. 650 by 50 (19 rows)."""
SPEED_AXIS_RPM = np.arange(0.0, 8000.0 + 1e-9, 250.0)
"""Default map speed axis, rpm: 0 .. 8000 by 250 (33 columns)."""

MAP_DECIMALS = 6
"""Decimals of the shipped efficiency tables (``motor_map.csv``, ``generator_map.csv``)."""
MAX_TORQUE_DECIMALS = 4
"""Decimals of the shipped maximum-torque curves."""


def machine_loss_W(torque_Nm, omega_rad_per_s, k_c=K_COPPER, k_i=K_IRON, k_m=K_MECH,
                   P_0_W=P_CONST_W):
    """Loss of the machine, W (MODEL.md 8): P_loss = k_c T^2 + k_i w^1.5 + k_m w + P_0.

    ``torque_Nm`` (magnitude is used) in N m, ``omega_rad_per_s`` (magnitude) in rad/s;
    ``k_c`` in W/(N m)^2, ``k_i`` in W/(rad/s)^1.5, ``k_m`` in W/(rad/s), ``P_0_W`` in W.
    """
    t = np.abs(np.asarray(torque_Nm, dtype=float))
    w = np.abs(np.asarray(omega_rad_per_s, dtype=float))
    return k_c * t**2 + k_i * w**1.5 + k_m * w + P_0_W


def fill_zero_edges(eta):
    """Copy the nearest neighbours into the zero-torque row and the zero-speed column (MODEL.md 8).

    The mechanical power T w is 0 there, so efficiency is undefined. Row 0 copies row 1 (the 5 N m
    row of the default grid), column 0 copies column 1 (250 rpm); so the corner (0, 0) gets the
    value of cell (1, 1).
    """
    eta = np.array(eta, dtype=float, copy=True)
    eta[0, :] = eta[1, :]
    eta[:, 0] = eta[:, 1]
    return eta


def _machine_efficiency(torque_Nm, speed_rpm, kind, coefficients):
    t = np.asarray(torque_Nm, dtype=float)[:, None]
    w = np.asarray(speed_rpm, dtype=float)[None, :] * RAD_PER_S_PER_RPM
    p_mech = t * w
    p_loss = machine_loss_W(t, w, *coefficients)
    with np.errstate(divide="ignore", invalid="ignore"):
        if kind == "motor":
            eta = p_mech / (p_mech + p_loss)
        else:
            eta = np.maximum(0.0, 1.0 - p_loss / p_mech)
    return fill_zero_edges(eta)


def motor_efficiency_map(torque_Nm=TORQUE_AXIS_NM, speed_rpm=SPEED_AXIS_RPM, k_c=K_COPPER,
                         k_i=K_IRON, k_m=K_MECH, P_0_W=P_CONST_W):
    """Motoring efficiency eta[torque, speed] of the machine (MODEL.md 8, paper 2.3).

    eta = P / (P + P_loss) with mechanical output P = T w (W), T in N m (rows ``torque_Nm``), w in
    rad/s from ``speed_rpm`` (columns), and P_loss from :func:`machine_loss_W` with the given
    coefficients. Both axes must start at 0; the zero row and column copy their neighbours
    (:func:`fill_zero_edges`).
    """
    return _machine_efficiency(torque_Nm, speed_rpm, "motor", (k_c, k_i, k_m, P_0_W))


def generator_efficiency_map(torque_Nm=TORQUE_AXIS_NM, speed_rpm=SPEED_AXIS_RPM, k_c=K_COPPER,
                             k_i=K_IRON, k_m=K_MECH, P_0_W=P_CONST_W):
    """Generating efficiency eta_gen[torque, speed] of the same machine (MODEL.md 8, paper 2.4).

    eta_gen = max(0, 1 - P_loss / P) with mechanical input P = T w (W): the electrical output is
    P - P_loss, and nothing is recovered where the losses exceed the input. Zero row and column as
    for the motor.
    """
    return _machine_efficiency(torque_Nm, speed_rpm, "generator", (k_c, k_i, k_m, P_0_W))


def max_torque_curve_Nm(speed_rpm=SPEED_AXIS_RPM, peak_torque_Nm=PEAK_TORQUE_NM,
                        peak_power_W=PEAK_POWER_W):
    """Maximum torque T_max(n) = min(T_peak, P_peak / w), N m, at speeds ``n`` in rpm (MODEL.md 8).

    w = n 2 pi / 60 rad/s; at 0 rpm T_max = T_peak. Defaults: T_peak = 650 N m, P_peak = 152 kW (the
    corner speed is 152000 / 650 = 233.8 rad/s = 2233 rpm). Motor and generator share this curve.
    """
    w = np.asarray(speed_rpm, dtype=float) * RAD_PER_S_PER_RPM
    with np.errstate(divide="ignore"):
        t = np.where(w > 0, peak_power_W / np.where(w > 0, w, 1.0), np.inf)
    return np.minimum(peak_torque_Nm, t)


def default_machine_maps(k_c=K_COPPER, k_i=K_IRON, k_m=K_MECH, P_0_W=P_CONST_W,
                         decimals=MAP_DECIMALS) -> tuple[MachineMap, MachineMap]:
    """``(motor, generator)`` MachineMaps of the loss model on the default axes (MODEL.md 8).

    The efficiency tables are rounded to ``decimals`` (default: as the shipped CSVs, so the default
    coefficients give exactly the bundled maps; ``None``: unrounded), the maximum-torque curve to
    :data:`MAX_TORQUE_DECIMALS`. Coefficients as in :func:`machine_loss_W`.
    """
    curve = round_decimal(max_torque_curve_Nm(), MAX_TORQUE_DECIMALS)
    maps = []
    for kind, fn in (("motor", motor_efficiency_map), ("generator", generator_efficiency_map)):
        eta = fn(TORQUE_AXIS_NM, SPEED_AXIS_RPM, k_c, k_i, k_m, P_0_W)
        if decimals is not None:
            eta = round_decimal(eta, decimals)
        maps.append(MachineMap(TORQUE_AXIS_NM.copy(), SPEED_AXIS_RPM.copy(), eta,
                               SPEED_AXIS_RPM.copy(), curve.copy(), name=f"default {kind}"))
    return maps[0], maps[1]


def decimal_text(x, decimals: int) -> str:
    """``x`` rounded to ``decimals``, written without trailing zeros (``650``, ``0.912345``).

    The text the shipped CSVs hold; :func:`round_decimal` is the number a reader gets back.
    """
    s = f"{round(float(x), decimals):.{decimals}f}"
    if "." in s:
        s = s.rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def round_decimal(values, decimals: int):
    """``values`` rounded to ``decimals`` exactly as writing them to CSV and reading them back."""
    a = np.asarray(values, dtype=float)
    return np.array([float(decimal_text(x, decimals)) for x in a.ravel()]).reshape(a.shape)
