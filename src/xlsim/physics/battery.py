"""Battery discharging and charging (paper 2.5): voltage drops, state of charge, recharges, SCL.

Losses are modelled through a drop of the terminal voltage on discharge and an equal over-potential
on charge (the paper's symmetry assumption), looked up in a table of voltage drop against battery
power |P| and state of charge, bilinear and clamped at its edges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import jit as _jit
from .maps import axis_cell, bilinear


@dataclass(frozen=True)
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
        return bilinear(self.power_W, self.soc, self.voltage_drop_V, np.abs(power_W), soc)


def battery_power_W(motor_power_W, regen_power_W, aux_power_W=0.0):
    """P_i = ED_m,i - E_regen,i + P_aux, positive on discharge (paper 2.5 step 1), W.

    The paper writes ``EDm + Eregen`` with E_regen signed; xlsim keeps E_regen a positive amount
    recovered, hence the minus.
    """
    return motor_power_W - regen_power_W + aux_power_W


def terminal_voltage_V(power_W, voltage_drop_V, nominal_voltage_V):
    """V_i = V_nominal - sign(P_i) dV_i (paper 2.5 step 3), V."""
    return nominal_voltage_V - np.sign(power_W) * voltage_drop_V


def current_A(power_W, voltage_V):
    """A_i = P_i / V_i (paper 2.5 step 4), A."""
    return power_W / voltage_V


def charge_Ah(current_A):
    """dQ_i = A_i * 1 s / 3600 s/h, the charge removed in one second (paper 2.5 step 5), Ah."""
    return current_A / 3600.0


@dataclass(frozen=True)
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


def simulate_battery(power_W, table: VoltageDropTable, nominal_voltage_V, capacity_Ah,
                     soc_initial, soc_min, max_iterations=60) -> BatteryTrace:
    """The battery through the cycle, second by second (paper 2.5 steps 1-9; MODEL.md 5).

    The recursion SOC_{i+1} = SOC_i - dQ_i(P_i, dV(P_i, SOC_i)) / Q_0 is solved vectorised, by
    fixed-point iteration on the whole SOC trace (dV depends only weakly on SOC, so each pass gains
    several digits); it stops when the voltage drops of a pass reproduce themselves to 1e-13 V,
    and falls back to the explicit second-by-second loop (:func:`simulate_battery_sequential`) if
    that has not happened within ``max_iterations``. Both give the same numbers to rounding.

    With the optional compiled path on (:func:`xlsim.physics.jit.enabled`), the recursion runs
    instead as the compiled sequential loop (:mod:`xlsim.physics.jit`; ``iterations`` is then 0,
    as for :func:`simulate_battery_sequential`).
    """
    if _jit.enabled():
        arrays = _jit.battery_trace(power_W, table, nominal_voltage_V, capacity_Ah, soc_initial,
                                    soc_min)
        if arrays is not None:
            return BatteryTrace(*arrays, 0)
    p = np.asarray(power_W, dtype=float)
    # The power axis cell is fixed across iterations: interpolate the table rows once.

    ip, fp = axis_cell(table.power_W, np.abs(p))
    t = table.voltage_drop_V
    rows = t[ip] + fp[:, None] * (t[ip + 1] - t[ip])  # dV(|P_i|, SOC axis), shape (N, n_soc)
    soc_axis = table.soc
    idx = np.arange(p.size)
    sign = np.sign(p)

    def drop(soc):
        j, fs = axis_cell(soc_axis, soc)
        z0 = rows[idx, j]
        return z0 + fs * (rows[idx, j + 1] - z0)

    dV = drop(np.full(p.size, soc_initial))
    for iteration in range(1, max_iterations + 1):
        v = nominal_voltage_V - sign * dV
        dQ = p / v / 3600.0
        q_start, recharge = _integrate_charge(dQ, capacity_Ah, soc_initial, soc_min)
        soc = q_start / capacity_Ah
        dV_new = drop(soc)
        if np.max(np.abs(dV_new - dV), initial=0.0) <= 1e-13:
            # this pass's trace is consistent: dV_i = dV(P_i, SOC_i) to 1e-13 V
            soc_eos = (q_start - dQ) / capacity_Ah
            soc_next = np.where(recharge > 0, soc_initial, soc_eos)
            return BatteryTrace(soc, q_start, dV, v, p / v, dQ, soc_eos, recharge, soc_next,
                                iteration)
        dV = dV_new
    return simulate_battery_sequential(p, table, nominal_voltage_V, capacity_Ah, soc_initial,
                                       soc_min)


def simulate_battery_sequential(power_W, table: VoltageDropTable, nominal_voltage_V, capacity_Ah,
                                soc_initial, soc_min) -> BatteryTrace:
    """The paper's steps 1-9 literally, one second after the other (reference implementation)."""
    p = np.asarray(power_W, dtype=float)
    n = p.size
    out = {k: np.empty(n) for k in ("soc", "q", "dV", "V", "I", "dQ", "eos", "rc", "next")}
    q = soc_initial * capacity_Ah
    for i in range(n):
        soc = q / capacity_Ah
        dV = float(table.drop_at(abs(p[i]), soc))
        v = nominal_voltage_V - np.sign(p[i]) * dV
        current = p[i] / v
        dq = current / 3600.0
        q_end = q - dq
        soc_end = q_end / capacity_Ah
        recharge = soc_end < soc_min
        for key, val in (("soc", soc), ("q", q), ("dV", dV), ("V", v), ("I", current),
                         ("dQ", dq), ("eos", soc_end), ("rc", float(recharge)),
                         ("next", soc_initial if recharge else soc_end)):
            out[key][i] = val
        q = soc_initial * capacity_Ah if recharge else q_end
    return BatteryTrace(out["soc"], out["q"], out["dV"], out["V"], out["I"], out["dQ"],
                        out["eos"], out["rc"], out["next"], 0)


def stationary_charging_losses_kWh(table: VoltageDropTable, charging_power_W, soc_initial,
                                   soc_min, soc_end, capacity_Ah, recharges):
    """SCL, the energy lost in all stationary recharges (paper 2.5; MODEL.md 5 and 9), kWh.

    ``SCL = n (dV(P_chg, SOC_0) + dV(P_chg, SOC_min))/2 (SOC_0 - SOC_min) Q_0 / 1000
    + (dV(P_chg, SOC_0) + dV(P_chg, SOC_end))/2 (SOC_0 - SOC_end) Q_0 / 1000``: the mean
    over-potential times the charge put back, for the n recharges within the cycle and the final
    one. (The paper's last factor is dQ_total, equal to this for n = 0: MODEL.md 9.)
    """
    dv0 = table.drop_at(charging_power_W, soc_initial)
    dv_min = table.drop_at(charging_power_W, soc_min)
    dv_end = table.drop_at(charging_power_W, soc_end)
    within = recharges * (dv0 + dv_min) / 2.0 * (soc_initial - soc_min) * capacity_Ah / 1000.0
    final = (dv0 + dv_end) / 2.0 * (soc_initial - soc_end) * capacity_Ah / 1000.0
    return within + final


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
