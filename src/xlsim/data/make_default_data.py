"""Generate xlsim's default data tables (MODEL.md 8) and write them as CSV beside this file.

Run it with ``python -m xlsim.data.make_default_data`` (or ``python src/xlsim/data/make_default_data.py``).
It writes

* ``motor_map.csv``, ``generator_map.csv``: efficiency on torque 0 .. 650 N m by 50 (rows) by speed
  0 .. 8000 rpm by 250 (columns), from the loss model of MODEL.md 8 (paper 2.3, 2.4);
* ``motor_max_torque.csv``, ``generator_max_torque.csv``: T_max(n) = min(650 N m, 152 kW / w);
* ``battery_compact.csv`` (110 s x 3 p) and ``battery_midsize.csv`` (110 s x 5 p): voltage drop of the
  pack against battery power |P| = 0 .. 200 kW by 10 kW and SOC = 0 .. 1 by 0.1 (paper 2.5, step 2).

The functions are importable and pure numpy; only :func:`main` writes files. A user replaces any of
these tables with a measured one in the same format (see :mod:`xlsim.tables`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

RAD_PER_S_PER_RPM = 2.0 * math.pi / 60.0
"""One rpm in rad/s."""

# Loss model of the default machine (MODEL.md 8).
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

TORQUE_AXIS_NM = np.arange(0.0, 650.0 + 1e-9, 50.0)
"""Default map torque axis, N m: 0 .. 650 by 50 (14 rows)."""
SPEED_AXIS_RPM = np.arange(0.0, 8000.0 + 1e-9, 250.0)
"""Default map speed axis, rpm: 0 .. 8000 by 250 (33 columns)."""

# Battery (MODEL.md 8): LFP, A123-class 3.3 V, 20 Ah cells.
CELL_VOLTAGE_V = 3.3
"""Nominal cell voltage, V."""
CELL_CAPACITY_AH = 20.0
"""Cell capacity, Ah."""
CELL_R0_OHM = 0.0025
"""R_cell at high SOC, ohm (2.5 mOhm)."""
POWER_AXIS_W = np.arange(0.0, 200_000.0 + 1e-6, 10_000.0)
"""Voltage-drop table power axis |P|, W: 0 .. 200 kW by 10 kW (21 rows)."""
SOC_AXIS = np.round(np.arange(11) * 0.1, 10)
"""Voltage-drop table SOC axis: 0 .. 1 by 0.1 (11 columns)."""

BATTERY_PACKS = {"compact": (110, 3), "midsize": (110, 5)}
"""Bundled packs: name -> (cells in series n_s, strings in parallel n_p)."""

MAP_DECIMALS = 6
MAX_TORQUE_DECIMALS = 4
VOLTAGE_DROP_DECIMALS = 6


# --- machine -----------------------------------------------------------------------------------

def machine_loss_W(torque_Nm, omega_rad_per_s):
    """Loss of the default machine, W (MODEL.md 8).

    P_loss = k_c T^2 + k_i w^1.5 + k_m w + P_0, with T in N m (magnitude) and w in rad/s,
    k_c = 0.0246 W/(N m)^2, k_i = 0.12, k_m = 0.5, P_0 = 100 W.
    """
    t = np.abs(np.asarray(torque_Nm, dtype=float))
    w = np.abs(np.asarray(omega_rad_per_s, dtype=float))
    return K_COPPER * t**2 + K_IRON * w**1.5 + K_MECH * w + P_CONST_W


def _fill_zero_edges(eta):
    """Copy the nearest neighbours into the zero-torque row and the zero-speed column (MODEL.md 8).

    The mechanical power T w is 0 there, so efficiency is undefined. Row 0 copies row 1, column 0
    copies column 1; so the corner (0, 0) gets the value of cell (1, 1).
    """
    eta = eta.copy()
    eta[0, :] = eta[1, :]
    eta[:, 0] = eta[:, 1]
    return eta


def _machine_efficiency(torque_Nm, speed_rpm, kind):
    torque_Nm = np.asarray(torque_Nm, dtype=float)
    speed_rpm = np.asarray(speed_rpm, dtype=float)
    t = torque_Nm[:, None]
    w = speed_rpm[None, :] * RAD_PER_S_PER_RPM
    p_mech = t * w
    p_loss = machine_loss_W(t, w)
    with np.errstate(divide="ignore", invalid="ignore"):
        if kind == "motor":
            eta = p_mech / (p_mech + p_loss)
        else:
            eta = np.maximum(0.0, 1.0 - p_loss / p_mech)
    return _fill_zero_edges(eta)


def motor_efficiency_map(torque_Nm=TORQUE_AXIS_NM, speed_rpm=SPEED_AXIS_RPM):
    """Motoring efficiency eta[torque, speed] of the default machine (MODEL.md 8, paper 2.3).

    eta = P / (P + P_loss) with mechanical output P = T w (W), T in N m, w in rad/s, and P_loss
    from :func:`machine_loss_W`. The axes must start at 0 (torque, N m; speed, rpm); the zero row
    and zero column copy their neighbours (:func:`_fill_zero_edges`).
    """
    return _machine_efficiency(torque_Nm, speed_rpm, "motor")


def generator_efficiency_map(torque_Nm=TORQUE_AXIS_NM, speed_rpm=SPEED_AXIS_RPM):
    """Generating efficiency eta_gen[torque, speed] of the same machine (MODEL.md 8, paper 2.4).

    eta_gen = max(0, 1 - P_loss / P) with mechanical input P = T w (W): the electrical output is
    P - P_loss, and nothing is recovered where the losses exceed the input. Zero row and column as
    for the motor.
    """
    return _machine_efficiency(torque_Nm, speed_rpm, "generator")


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


# --- battery -----------------------------------------------------------------------------------

def cell_resistance_ohm(soc):
    """Cell internal resistance R_cell(SOC) = 2.5 mOhm (1 + 0.6 exp(-SOC / 0.12)), ohm (MODEL.md 8)."""
    return CELL_R0_OHM * (1.0 + 0.6 * np.exp(-np.asarray(soc, dtype=float) / 0.12))


def pack_voltage_drop_V(power_W, soc, n_series, n_parallel, cell_voltage_V=CELL_VOLTAGE_V):
    """Pack voltage drop dV[|P|, SOC], V, of an n_s x n_p pack (MODEL.md 8, paper 2.5 step 2).

    R = (n_s / n_p) R_cell(SOC) ohm, V_nom = n_s * 3.3 V. The current I delivering battery power P
    (W) solves P = (V_nom - I R) I, i.e. I = (V_nom - sqrt(V_nom^2 - 4 R P)) / (2 R) A (the smaller
    root), and dV = I R. Rows are ``power_W`` (|P|), columns ``soc``.

    Raises
    ------
    ValueError
        Where V_nom^2 - 4 R P < 0: the pack cannot deliver that power at any current.
    """
    p = np.abs(np.asarray(power_W, dtype=float))[:, None]
    r = (n_series / n_parallel) * cell_resistance_ohm(soc)[None, :]
    v_nom = n_series * cell_voltage_V
    disc = v_nom**2 - 4.0 * r * p
    if np.any(disc < 0):
        i, j = np.argwhere(disc < 0)[0]
        raise ValueError(
            f"pack {n_series} s x {n_parallel} p cannot deliver {p[i, 0]:g} W at SOC "
            f"{np.asarray(soc)[j]:g}: V_nom^2 - 4 R P = {disc[i, j]:g} V^2 < 0")
    current_A = (v_nom - np.sqrt(disc)) / (2.0 * r)
    return current_A * r


# --- writing -----------------------------------------------------------------------------------

def _fmt(x, decimals):
    """``x`` rounded to ``decimals``, written without trailing zeros (``650``, ``0.912345``)."""
    s = f"{round(float(x), decimals):.{decimals}f}"
    if "." in s:
        s = s.rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _comment(lines):
    return "".join(f"# {line}\n" for line in lines)


def matrix_csv_text(corner, row_axis, col_axis, table, decimals, comment_lines):
    """CSV text of a matrix: comments, header ``corner,col...``, rows ``row_value,values...``."""
    out = [_comment(comment_lines)]
    out.append(",".join([corner] + [_fmt(c, 10) for c in col_axis]) + "\n")
    for r, row in zip(row_axis, np.asarray(table)):
        out.append(",".join([_fmt(r, 10)] + [_fmt(v, decimals) for v in row]) + "\n")
    return "".join(out)


def curve_csv_text(header, x, y, decimals, comment_lines):
    """CSV text of a curve: comments, header ``x_name,y_name``, one ``x,y`` row per point."""
    out = [_comment(comment_lines), ",".join(header) + "\n"]
    for a, b in zip(x, y):
        out.append(f"{_fmt(a, 10)},{_fmt(b, decimals)}\n")
    return "".join(out)


def default_tables():
    """All default tables as ``{file name: CSV text}`` (nothing written)."""
    src = "generated by make_default_data.py from the loss model of MODEL.md 8"
    loss = "P_loss = 0.0246 T^2 + 0.12 w^1.5 + 0.5 w + 100 W (T in N m, w in rad/s)"
    curve = max_torque_curve_Nm()
    files = {
        "motor_map.csv": matrix_csv_text(
            "torque_Nm\\speed_rpm", TORQUE_AXIS_NM, SPEED_AXIS_RPM, motor_efficiency_map(),
            MAP_DECIMALS,
            [f"Default motor efficiency map (fraction); rows torque N m, columns speed rpm; {src}.",
             f"eta = P / (P + P_loss), P = T w, {loss}; zero row/column copy their neighbours."]),
        "generator_map.csv": matrix_csv_text(
            "torque_Nm\\speed_rpm", TORQUE_AXIS_NM, SPEED_AXIS_RPM, generator_efficiency_map(),
            MAP_DECIMALS,
            [f"Default generator efficiency map (fraction); rows torque N m, columns speed rpm; {src}.",
             f"eta = max(0, 1 - P_loss / P), P = T w, {loss}; zero row/column copy their neighbours."]),
    }
    for kind in ("motor", "generator"):
        files[f"{kind}_max_torque.csv"] = curve_csv_text(
            ("speed_rpm", "max_torque_Nm"), SPEED_AXIS_RPM, curve, MAX_TORQUE_DECIMALS,
            [f"Default {kind} maximum-torque curve: speed rpm, torque N m; {src}.",
             "T_max = min(650 N m, 152000 W / w), w in rad/s."])
    for name, (ns, npar) in BATTERY_PACKS.items():
        dv = pack_voltage_drop_V(POWER_AXIS_W, SOC_AXIS, ns, npar)
        files[f"battery_{name}.csv"] = matrix_csv_text(
            "power_W\\soc", POWER_AXIS_W, SOC_AXIS, dv, VOLTAGE_DROP_DECIMALS,
            [f"Voltage drop (V) of the {name} LFP pack, {ns} s x {npar} p: "
             f"{ns * CELL_VOLTAGE_V:g} V, {npar * CELL_CAPACITY_AH:g} Ah; rows |P| in W, columns SOC.",
             f"{src}: R = (n_s/n_p) 2.5 mOhm (1 + 0.6 exp(-SOC/0.12)), "
             "I = (V_nom - sqrt(V_nom^2 - 4 R P)) / (2 R), dV = I R."])
    return files


def write_tables(tables: dict[str, str], out_dir=None) -> None:
    """Write ``{file name: csv text}`` into ``out_dir`` (default: the folder of this file)."""
    out = Path(out_dir) if out_dir is not None else Path(__file__).resolve().parent
    out.mkdir(parents=True, exist_ok=True)
    for file_name, text in tables.items():
        (out / file_name).write_text(text, encoding="utf-8", newline="\n")
        print(f"wrote {out / file_name}")


def main(out_dir=None):
    """Write every default table into ``out_dir`` (default: the folder of this file)."""
    write_tables(default_tables(), out_dir)
    from .bundle import main as write_npz_files  # the fast-loading .npz beside each CSV

    write_npz_files(out_dir)


if __name__ == "__main__":
    main()
