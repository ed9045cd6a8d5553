"""Energy reduction values ERV and their decomposition (paper 3.3, Tables 1 and 2; MODEL.md 7).

Vehicle 1 is the given vehicle, vehicle 2 the same vehicle ``delta_mass_kg`` lighter::

    ERV = (ED_1 - ED_2) / ((M_1 - M_2) / 100 kg)          MJ/(100 km 100 kg)

with ED the plug electricity ED_el in charge depleting (CD) mode and the fuel energy ED_f in charge
sustaining (CS, series PHEV) mode. "With resizing", vehicle 2's motor torque scale is the one that
restores vehicle 1's 0-60 mph time (paper 2.6, :func:`xlsim.simulate.resize_motor`); "without", the
motor is left as it is.

The decomposition (paper 3.3, the identity before Table 2), with eta = ED_T / ED::

    ED_1 - ED_2 = (ED_T1 - ED_T2) / eta_1  +  ED_T2 (1/eta_1 - 1/eta_2)

is reported per 100 kg: the first term is the change of the energy at the tire patch at fixed
powertrain efficiency, the second the change of the powertrain efficiency at fixed ED_T. Their sum is
the ERV exactly (up to rounding). With regenerative braking eta = ED_T / ED_el can exceed 1: ED_T
counts traction only, ED_el is net of the recovered energy (MODEL.md 5).

US combined (paper 3.3) is 0.55 UDDS + 0.45 HWFET applied to the energy per distance, for ED and ED_T
alike, and its eta is ED_T,comb / ED_comb.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from ..errors import ParameterError, XlsimError
from ..params import Parameters
from ..simulate import MODES, Resizing, VehicleData, acceleration_for, default_data, resize_motor
from ..simulate import simulate
from .output import progress_bar

US_COMBINED = "us_combined"
"""Name of the US combined cycle, 0.55 UDDS + 0.45 HWFET by energy per distance (paper 3.3)."""

US_COMBINED_WEIGHTS = {"udds": 0.55, "hwfet": 0.45}

DEFAULT_ERV_CYCLES = ("udds", "hwfet", US_COMBINED, "us06", "nedc", "wltc_3b", "artemis_urban",
                      "artemis_rural", "artemis_motorway_130")
"""Cycles of ``xlsim erv`` by default: the paper's Table 1 cycles (Artemis standing in for Hyzem)."""

DEFAULT_DELTA_MASS_KG = 100.0

RESIZING_LABELS = {False: "no resizing", True: "resized"}
MODE_LABELS = {"cd": "CD", "cs": "CS"}

ERV_UNIT = "MJ/(100 km 100 kg)"

ROW_COLUMNS = (
    "preset", "mode", "resized", "cycle", "M_1_kg", "M_2_kg", "torque_scale_1", "torque_scale_2",
    "ED_1_MJ_per_100km", "ED_2_MJ_per_100km", "ERV_MJ_per_100km_100kg",
    "ED_T1_MJ_per_100km", "ED_T2_MJ_per_100km", "eta_1", "eta_2",
    "tire_term_MJ_per_100km_100kg", "eta_term_MJ_per_100km_100kg", "decomposition_sum",
    "eta_change_pct", "t_0_60_1_s", "t_0_60_2_s", "seconds_over_capability_1",
    "seconds_over_capability_2",
)
"""Columns of :attr:`ErvAnalysis.rows`, one row per mode x resizing x cycle."""


def _pd():
    try:
        import pandas as pd
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise XlsimError("the analyses need pandas: pip install pandas") from exc
    return pd


@dataclass
class ErvAnalysis:
    """Result of :func:`erv`: the long table of rows and the vehicle, with the paper's tables.

    Attributes
    ----------
    rows : pandas.DataFrame
        One row per mode x resizing x cycle, columns :data:`ROW_COLUMNS`.
    vehicle : pandas.DataFrame
        Basic vehicle characteristics (quantity, value, unit), as in the paper's Table 1.
    resizing : xlsim.simulate.Resizing
        The goal seek's result for vehicle 2 (torque scale found, 0-60 times, tolerance).
    preset, delta_mass_kg, modes, cycles : as given.
    """

    rows: object
    vehicle: object
    resizing: Resizing
    preset: str
    delta_mass_kg: float
    modes: tuple[str, ...]
    cycles: tuple[str, ...]
    warnings: list[str] = field(default_factory=list)

    @property
    def table1(self):
        """Paper Table 1: ERV per cycle (rows) for each mode and resizing (columns)."""
        return table1(self.rows)

    @property
    def table2(self):
        """Paper Table 2: the decomposition of every ERV."""
        return table2(self.rows)

    def to_dict(self) -> dict:
        """Everything as plain JSON-ready data."""
        return {
            "preset": self.preset, "delta_mass_kg": self.delta_mass_kg,
            "modes": list(self.modes), "cycles": list(self.cycles),
            "unit": ERV_UNIT, "resizing": self.resizing.to_dict(),
            "vehicle": records(self.vehicle), "rows": records(self.rows),
            "warnings": list(self.warnings),
        }


def records(frame) -> list[dict]:
    """A DataFrame as a list of dicts with NaN as None and numpy scalars as Python numbers."""
    out = []
    for rec in frame.to_dict(orient="records"):
        clean = {}
        for k, v in rec.items():
            if isinstance(v, (np.floating, float)):
                v = None if not np.isfinite(v) else float(v)
            elif isinstance(v, np.integer):
                v = int(v)
            elif isinstance(v, np.bool_):
                v = bool(v)
            clean[str(k)] = v
        out.append(clean)
    return out


def resolve_cycles(names: Iterable[str] | None, default: Sequence[str]) -> tuple[list[str], dict]:
    """The requested cycle names and the loaded cycles they need (US combined needs UDDS, HWFET).

    Every name is loaded before any run, so an unknown cycle fails at once (CycleError).
    """
    from ..cycles import load_cycle

    wanted = list(default if names is None else names)
    if not wanted:
        raise XlsimError("no cycles given", where="--cycles")
    loaded: dict[str, object] = {}
    out: list[str] = []
    for spec in wanted:
        key = str(spec).strip()
        norm = key.lower().replace("-", "_")
        if norm in (US_COMBINED, "us_comb", "combined"):
            for part in US_COMBINED_WEIGHTS:
                if part not in loaded:
                    loaded[part] = load_cycle(part)
            name = US_COMBINED
        else:
            cyc = load_cycle(key)
            name = cyc.name
            if name in loaded and loaded[name].source != cyc.source:
                raise XlsimError(f"two different cycles are both called {name!r}",
                                 where="--cycles")
            loaded[name] = cyc
        if name not in out:
            out.append(name)
    return out, loaded


def check_modes(modes: Iterable[str]) -> tuple[str, ...]:
    """Modes as a tuple of "cd"/"cs"; XlsimError for anything else."""
    out = []
    for m in modes:
        m = str(m).strip().lower()
        if m not in MODES:
            raise XlsimError(f"unknown mode {m!r}: expected cd (charge depleting) or cs "
                             f"(charge sustaining)", where="--modes")
        if m not in out:
            out.append(m)
    if not out:
        raise XlsimError("no modes given", where="--modes")
    return tuple(out)


def energy_key(mode: str) -> str:
    """Summary key of the energy demand ED of a mode: ED_el in CD, ED_f in CS."""
    return "ED_el_MJ_per_100km" if mode == "cd" else "ED_f_MJ_per_100km"


def _vehicle(preset, params, data):
    from ..presets import get_preset

    pre = get_preset(preset) if isinstance(preset, str) else preset
    p = pre.parameters() if params is None else params
    d = data if data is not None else default_data(pre.battery_table)
    return pre, p, d


def peak_power_kW(motor_map, torque_scale: float) -> float:
    """Peak mechanical power of the motor at a torque scale, kW (max of k T_max(n) n 2 pi / 60)."""
    rpm = np.linspace(float(motor_map.max_torque_speed_rpm[0]),
                      float(motor_map.max_torque_speed_rpm[-1]), 4001)
    t = motor_map.max_torque_at(rpm, torque_scale)
    return float(np.max(t * rpm * 2.0 * np.pi / 60.0)) / 1000.0


def erv(preset="compact", *, params: Parameters | None = None, data: VehicleData | None = None,
        delta_mass_kg: float = DEFAULT_DELTA_MASS_KG, cycles: Iterable[str] | None = None,
        modes: Iterable[str] = MODES, progress: bool | None = None) -> ErvAnalysis:
    """Energy reduction values of ``preset`` (or ``params``/``data``) for a mass reduction (3.3).

    Parameters
    ----------
    preset : str or Preset
        Vehicle preset (``compact``, ``midsize``); supplies the parameters and data tables unless
        ``params`` / ``data`` are given.
    params : Parameters, optional
        Vehicle 1. Coast-down coefficients are resolved first (f_R is held when the mass changes).
    data : VehicleData, optional
        Motor, generator and battery tables (default: the preset's).
    delta_mass_kg : float
        M_1 - M_2, kg, positive and below M_1 (default 100).
    cycles : names, optional
        Bundled cycle names, CSV paths, or ``us_combined`` (default :data:`DEFAULT_ERV_CYCLES`).
    modes : "cd", "cs"
        Charge depleting (plug electricity) and/or charge sustaining (series PHEV, fuel).
    progress : bool, optional
        Show a progress bar on stderr (None: only on a terminal, and only after a second).

    Returns
    -------
    ErvAnalysis
        ``.rows`` (long DataFrame), ``.table1``, ``.table2``, ``.vehicle``, ``.resizing``.
    """
    pre, p1, d = _vehicle(preset, params, data)
    p1 = p1.resolve_road_load()
    modes = check_modes(modes)
    try:
        delta = float(delta_mass_kg)
    except (TypeError, ValueError):
        raise ParameterError(f"expected a number of kg, got {delta_mass_kg!r}",
                             where="--delta-mass-kg") from None
    if not (np.isfinite(delta) and 0.0 < delta < p1.mass_kg):
        raise ParameterError(f"the mass reduction must be positive and below the vehicle's mass "
                             f"({p1.mass_kg:g} kg), got {delta:g} kg", where="--delta-mass-kg")
    names, loaded = resolve_cycles(cycles, DEFAULT_ERV_CYCLES)
    p2 = p1.replace(mass_kg=p1.mass_kg - delta)
    res = resize_motor(p2, d.motor, baseline=p1)
    p2r = p2.replace(motor_torque_scale=res.torque_scale)
    variants = {"1": p1, "2": p2, "2r": p2r}
    runs: dict[tuple[str, str, str], dict] = {}
    warnings: list[str] = []
    total = len(modes) * len(variants) * len(loaded)
    with progress_bar(total, "erv", progress) as bar:
        for mode in modes:
            for vname, p in variants.items():
                for cname, cyc in loaded.items():
                    r = simulate(p, cyc, d, mode)
                    s = r.summary
                    runs[(mode, vname, cname)] = {
                        "ED": s[energy_key(mode)], "ED_T": s["ED_T_MJ_per_100km"],
                        "over": s["seconds_over_capability"], "range": s["range_km"]}
                    for w in r.warnings:
                        text = f"{cname}, vehicle {vname}, {mode.upper()}: {w}"
                        if text not in warnings:
                            warnings.append(text)
                    bar.update(1)

    def get(mode, vname, cname):
        if cname == US_COMBINED:
            parts = [runs[(mode, vname, c)] for c in US_COMBINED_WEIGHTS]
            w = list(US_COMBINED_WEIGHTS.values())
            return {"ED": sum(wi * x["ED"] for wi, x in zip(w, parts)),
                    "ED_T": sum(wi * x["ED_T"] for wi, x in zip(w, parts)),
                    "over": sum(x["over"] for x in parts), "range": None}
        return runs[(mode, vname, cname)]

    t1 = acceleration_for(p1, d.motor).t_0_60_s
    t2 = acceleration_for(p2, d.motor).t_0_60_s
    rows = []
    for mode in modes:
        for resized in (False, True):
            v2 = "2r" if resized else "2"
            for cname in names:
                a, b = get(mode, "1", cname), get(mode, v2, cname)
                rows.append(erv_row(
                    a["ED"], b["ED"], a["ED_T"], b["ED_T"], p1.mass_kg, variants[v2].mass_kg,
                    preset=pre.name, mode=mode, resized=resized, cycle=cname,
                    torque_scale_1=p1.motor_torque_scale,
                    torque_scale_2=variants[v2].motor_torque_scale, t_0_60_1_s=t1,
                    t_0_60_2_s=res.t_0_60_after_s if resized else t2,
                    seconds_over_capability_1=a["over"], seconds_over_capability_2=b["over"]))
    pd = _pd()
    frame = pd.DataFrame(rows, columns=list(ROW_COLUMNS))
    udds_range = runs.get(("cd", "1", "udds"), {}).get("range") if "cd" in modes else None
    vehicle = vehicle_characteristics(p1, d, delta, res, udds_range, t2)
    return ErvAnalysis(frame, vehicle, res, pre.name, delta, modes, tuple(names), warnings)


def erv_row(ed_1, ed_2, ed_t1, ed_t2, m_1, m_2, **labels) -> dict:
    """One row of the ERV table from the energy demands of vehicles 1 and 2 (MJ/100 km).

    ERV = (ED_1 - ED_2) / ((M_1 - M_2)/100); eta = ED_T / ED; tire term (ED_T1 - ED_T2)/eta_1 and
    efficiency term ED_T2 (1/eta_1 - 1/eta_2), both per 100 kg; eta change |(eta_1 - eta_2)/eta_1|
    in percent.
    """
    per = (m_1 - m_2) / 100.0
    eta_1 = ed_t1 / ed_1 if ed_1 else float("nan")
    eta_2 = ed_t2 / ed_2 if ed_2 else float("nan")
    value = (ed_1 - ed_2) / per
    tire = (ed_t1 - ed_t2) / eta_1 / per
    eff = ed_t2 * (1.0 / eta_1 - 1.0 / eta_2) / per
    row = dict(labels)
    row.update({
        "M_1_kg": m_1, "M_2_kg": m_2, "ED_1_MJ_per_100km": ed_1, "ED_2_MJ_per_100km": ed_2,
        "ERV_MJ_per_100km_100kg": value, "ED_T1_MJ_per_100km": ed_t1, "ED_T2_MJ_per_100km": ed_t2,
        "eta_1": eta_1, "eta_2": eta_2, "tire_term_MJ_per_100km_100kg": tire,
        "eta_term_MJ_per_100km_100kg": eff, "decomposition_sum": tire + eff,
        "eta_change_pct": abs((eta_1 - eta_2) / eta_1) * 100.0,
    })
    return row


def vehicle_characteristics(p1: Parameters, data: VehicleData, delta: float, res: Resizing,
                            udds_range_km=None, t_0_60_2_s=None):
    """Basic characteristics of vehicles 1 and 2 (paper Table 1's header block) as a DataFrame."""
    pd = _pd()
    t_peak = float(np.max(data.motor.max_torque_Nm))
    k1, k2 = p1.motor_torque_scale, res.torque_scale
    rows = [
        ("M_1", "vehicle 1 mass", p1.mass_kg, "kg"),
        ("M_2", "vehicle 2 mass (M_1 - delta)", p1.mass_kg - delta, "kg"),
        ("A_F", "frontal area", p1.frontal_area_m2, "m2"),
        ("c_D", "drag coefficient", p1.drag_coefficient, "-"),
        ("f_R", "rolling resistance coefficient", p1.rolling_resistance, "-"),
        ("r", "tire rolling radius", p1.tire_radius_m, "m"),
        ("E_bat", "battery energy V_nom Q_0", p1.battery_energy_kWh, "kWh"),
        ("range_UDDS", "range on UDDS (CD, vehicle 1)", udds_range_km, "km"),
        ("k_1", "motor torque scale, vehicle 1", k1, "-"),
        ("T_peak_1", "motor peak torque, vehicle 1", k1 * t_peak, "N m"),
        ("P_peak_1", "motor peak power, vehicle 1", peak_power_kW(data.motor, k1), "kW"),
        ("t_0_60_1", "0-60 mph, vehicle 1", res.target_t_0_60_s, "s"),
        ("t_0_60_2", "0-60 mph, vehicle 2, motor as is", t_0_60_2_s, "s"),
        ("k_2", "torque scale found (resized vehicle 2)", k2, "-"),
        ("T_peak_2", "motor peak torque, resized vehicle 2", k2 * t_peak, "N m"),
        ("P_peak_2", "motor peak power, resized vehicle 2", peak_power_kW(data.motor, k2), "kW"),
        ("t_0_60_2r", "0-60 mph, resized vehicle 2", res.t_0_60_after_s, "s"),
        ("tolerance", "goal seek tolerance on the 0-60 time", res.tolerance_s, "s"),
    ]
    return pd.DataFrame(rows, columns=["symbol", "quantity", "value", "unit"])


def column_label(mode: str, resized: bool) -> str:
    """Column name of Table 1: "CD no resizing", "CD resized", "CS ..."."""
    return f"{MODE_LABELS[mode]} {RESIZING_LABELS[bool(resized)]}"


def table1(rows):
    """Paper Table 1 from :attr:`ErvAnalysis.rows`: cycles as rows, "<mode> <resizing>" columns,
    ERV in MJ/(100 km 100 kg)."""
    pd = _pd()
    cycles = list(dict.fromkeys(rows["cycle"]))
    out = pd.DataFrame(index=pd.Index(cycles, name="cycle"))
    for (mode, resized), g in rows.groupby(["mode", "resized"], sort=False):
        out[column_label(mode, resized)] = g.set_index("cycle")["ERV_MJ_per_100km_100kg"]
    return out


TABLE2_COLUMNS = {
    "ED_T1_MJ_per_100km": "ED_T1", "ED_T2_MJ_per_100km": "ED_T2", "eta_1": "eta_1",
    "eta_2": "eta_2", "tire_term_MJ_per_100km_100kg": "(ED_T1-ED_T2)/eta_1",
    "eta_term_MJ_per_100km_100kg": "ED_T2(1/eta_1-1/eta_2)", "decomposition_sum": "sum = ERV",
    "eta_change_pct": "|d eta/eta_1| %",
}
"""Table 2's columns (paper 3.3) and their short headers; the two terms and their sum per 100 kg."""


def table2(rows):
    """Paper Table 2 from :attr:`ErvAnalysis.rows`: one row per mode, resizing and cycle."""
    t = rows.copy()
    t["mode"] = t["mode"].map(MODE_LABELS)
    t["resizing"] = t["resized"].map(RESIZING_LABELS)
    t = t.set_index(["mode", "resizing", "cycle"])[list(TABLE2_COLUMNS)]
    return t.rename(columns=TABLE2_COLUMNS)
