"""One run of the model: parameters + cycle + data tables -> physics in the paper's order -> Result.

The order is the paper's: 2.1 forces at the tire patch, 2.2 driveline, 2.3 motor, 2.4 regenerative
braking, 2.5 battery, 2.6 performance. Every per-second quantity is kept (see
:data:`xlsim.core.result.PER_SECOND`), so the workbook can be checked against it cell by cell.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.cycles import cycle_arrays
from ..core.errors import ParameterError, XlsimError
from ..core.kept import MISSING, KeptByIdentity
from ..core.params import MJ_PER_KWH, Parameters
from ..physics import battery as bat
from ..physics import driveline, motor, regen, road_load
from . import fused as _fused
from . import jit as _jit
from ..physics.battery import VoltageDropTable
from ..physics.maps import (RAD_PER_S_PER_RPM, MachineMap, linear, rpm_from_rad_per_s, shares_axis,
                            unchangeable)
from ..physics.performance import (INCREMENTS_MPH, MEAN_SPEED_MPS, Acceleration,
                                   GearedAcceleration, acceleration_run, grip_force_of,
                                   increment_forces)
from ..core.records import frozen_record
from ..core.result import PER_SECOND_KEYS, SUMMARY_KEYS, Result

MODES = ("cd", "cs")
"""Charge depleting (plug electricity, BEV or PHEV on its battery) and charge sustaining (PHEV)."""


@frozen_record  # a frozen dataclass without generated code (start-up, issue 16)
class VehicleData:
    """The data tables of a vehicle: motor map, generator map, battery voltage-drop table."""

    motor: MachineMap
    generator: MachineMap
    battery: VoltageDropTable

    @classmethod
    def load(cls, motor: str | None = None, generator: str | None = None,
             battery: str = "compact") -> "VehicleData":
        """Tables by bundled name or CSV path (None or "default": the bundled default maps)."""
        from ..io import tables

        return cls(tables.machine_map_from(motor, "motor"),
                   tables.machine_map_from(generator, "generator"),
                   tables.voltage_drop_table_from(battery))


_DEFAULT_DATA: dict[str, VehicleData] = {}


def default_data(battery: str = "compact") -> VehicleData:
    """The bundled default tables (cached): default motor and generator, the named battery table."""
    if battery not in _DEFAULT_DATA:
        _DEFAULT_DATA[battery] = VehicleData.load(None, None, battery)
    return _DEFAULT_DATA[battery]


def acceleration_for(params: Parameters, motor_map: MachineMap, torque_scale: float | None = None
                     ) -> Acceleration:
    """The 0-60 mph run (paper 2.6) of a vehicle with this motor map at its (or the given) scale.

    One gear: :func:`xlsim.physics.performance.acceleration_run`, as the paper. Several gears
    (``params.n_gears > 1``): :func:`geared_acceleration_run`, each increment in the gear with the
    largest wheel force.
    """
    p = params
    if p.n_gears > 1:
        return geared_acceleration_run(p, motor_map, torque_scale)
    return acceleration_run(
        p.mass_kg, p.rotational_inertia_factor, p.rolling_resistance_used,
        p.air_density_kg_per_m3, p.drag_area_m2, p.spin_loss_used_N_per_mps, p.tire_radius_m,
        driveline.overall_ratio(p.differential_ratio, p.transmission_ratio),
        driveline.overall_efficiency(p.differential_efficiency, p.transmission_efficiency),
        motor_map.max_torque_speed_rpm, motor_map.max_torque_Nm,
        p.motor_torque_scale if torque_scale is None else torque_scale, grip_force_of(p))


_ACCELERATIONS = KeptByIdentity(32)


def _acceleration_of(params: Parameters, motor_map: MachineMap) -> Acceleration:
    """:func:`acceleration_for` of a single run, kept for the next run of the same vehicle (the
    same parameter set and motor map objects: several cycles, both modes). Both are immutable
    (frozen; a map whose arrays are writable is not kept), and the run's arrays are made
    read-only, so what a caller is handed cannot change a later result."""
    acc = _ACCELERATIONS.get2(params, motor_map)
    if acc is not MISSING:
        return acc
    acc = acceleration_for(params, motor_map)
    if isinstance(params, Parameters) and all(
            unchangeable(getattr(motor_map, k)) for k in ("max_torque_speed_rpm", "max_torque_Nm")):
        for value in vars(acc).values():
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
        _ACCELERATIONS.keep2(acc, params, motor_map)
    return acc


_T_0_60 = KeptByIdentity(32)


def _t_0_60_of(acc: Acceleration):
    """``acc.t_0_60_rows_s()``, kept with a run kept by :func:`_acceleration_of` (its arrays are
    read-only: the time cannot change); one time (a 0-d array) as a Python float (the same
    value: the summary's arithmetic on it then stays in floats)."""
    t = _T_0_60.get(acc)
    if t is not MISSING:
        return t
    t = acc.t_0_60_rows_s()
    if isinstance(t, np.ndarray) and t.ndim == 0:
        t = float(t)
    if unchangeable(acc.net_force_N) and unchangeable(acc.dt_s):
        if isinstance(t, np.ndarray):
            t.flags.writeable = False
        _T_0_60.keep(t, acc)
    return t


def gear_arrays(params: Parameters) -> tuple[np.ndarray, np.ndarray]:
    """Overall ratios R_D R_Gg and efficiencies eta_D eta_Gg of the gears present (paper 2.2),
    each of shape (n_gears, 1), gear 1 first."""
    ratio = _gear_axis([driveline.overall_ratio(params.differential_ratio, r)
                        for r in params.gear_ratios])
    eff = _gear_axis([driveline.overall_efficiency(params.differential_efficiency, e)
                      for e in params.gear_efficiencies])
    return ratio, eff


def _gear_axis(values) -> np.ndarray:
    """Per-gear values stacked along a new first axis: (n_gears, 1) for one vehicle, (n_gears, n,
    1) for the (n, 1) columns of n variants."""
    a = np.stack(np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in values)))
    return a[:, None] if a.ndim == 1 else a


def _in_gear(arr, index):
    """The values of ``arr`` (n_gears, ...) in gear ``index`` (0-based, the shape of one gear)."""
    arr = np.broadcast_to(arr, (arr.shape[0],) + np.shape(index))
    return np.take_along_axis(arr, np.asarray(index)[None], axis=0)[0]


def geared_acceleration_run(params: Parameters, motor_map: MachineMap,
                            torque_scale: float | None = None) -> GearedAcceleration:
    """The 0-60 mph run of a BEV with a gearbox (paper 2.6 with the gears of 2.2; docs/gears.md).

    For each one-mph increment at mean speed v (m/s) every gear g gives the wheel force
    ``F_g = k T_max(n_g) eta_D eta_Gg R_D R_Gg / r`` (N) at its motor speed
    ``n_g = 60/(2 pi) R_D R_Gg v / r`` (rpm). The increment uses the gear with the largest force
    among those with ``n_g <= n_max`` (the motor map's speed limit); where no gear is in the speed
    range, among all gears (the map clamped at its edge, as the one-gear run does). Then
    ``dt_x = M (1 + k_rot) dv / (F_max - F_R - F_D - F_S)`` as for one gear. Every force scales with
    k and the gear chosen does not depend on k, so the goal seek (:func:`resize_motor`) applies
    unchanged. Ideal shifts: no shift time, no torque interruption.
    """
    p = params
    k = p.motor_torque_scale if torque_scale is None else torque_scale
    v = MEAN_SPEED_MPS
    ratio, eff = gear_arrays(p)
    n_g = v / p.tire_radius_m * ratio / RAD_PER_S_PER_RPM
    t_max = k * linear(motor_map.max_torque_speed_rpm, motor_map.max_torque_Nm, n_g)
    force = t_max * eff * ratio / p.tire_radius_m
    allowed = n_g <= motor_map.max_speed_rpm
    allowed = np.where(allowed.any(axis=0)[None], allowed, True)
    from ..physics.driveline import tie_band

    usable = np.where(allowed, force, -np.inf)
    largest = np.max(usable, axis=0)
    best = np.argmax(usable >= largest - tie_band(largest), axis=0)  # ties: the lower gear
    f_machine = _in_gear(force, best)
    grip = grip_force_of(p)
    f_max = np.minimum(f_machine, grip)
    f_r, f_d, f_s, net, dt = increment_forces(p, f_max)
    return GearedAcceleration(INCREMENTS_MPH, v, _in_gear(n_g, best), _in_gear(t_max, best),
                              f_max, f_r, f_d, f_s, net, dt, grip_force_N=grip,
                              machine_force_N=f_machine, gear=(best + 1).astype(float))


TIRE_PATCH_KEYS = ("t_s", "v_mps", "v_s_mps", "grade_rad", "a_mps2", "F_R_N", "F_D_N", "F_S_N", "F_A_N",
                   "F_T_N", "P_T_W", "T_T_Nm", "Omega_T_rad_per_s")
"""Per-second columns of paper 2.1, the same for every powertrain."""


def tire_patch(params, speed_mps, grade_rad=None) -> dict[str, np.ndarray]:
    """Paper 2.1 for every second: forces at the tire patch, axle torque and tire speed.

    ``params`` is any parameter set with the road-load rows (BEV :class:`Parameters`, or the ICV's);
    the columns are :data:`TIRE_PATCH_KEYS`. The forces, the traction power and the tire speed
    of second i are evaluated at ``v_s_mps`` (:func:`xlsim.physics.road_load.evaluation_speed_mps`
    of the parameter set's ``step_rule``: v_i, or (v_{i-1} + v_i)/2; MODEL.md 0), the
    acceleration is the backward difference of the cycle's speeds either way.
    """
    p = params
    v = np.asarray(speed_mps, dtype=float)
    a, t, flat, _ = _speed_constants(v)
    v_s = road_load.evaluation_speed_mps(v, getattr(p, "step_rule", "paper"))
    f_r = road_load.rolling_resistance_force_N(p.mass_kg, p.rolling_resistance_used, v_s,
                                               grade_rad)
    f_d = road_load.aerodynamic_drag_force_N(p.air_density_kg_per_m3, p.drag_area_m2, v_s)
    f_s = road_load.spin_loss_force_N(p.spin_loss_used_N_per_mps, v_s)
    f_a = road_load.inertial_force_N(p.mass_kg, p.rotational_inertia_factor, a)
    f_t = road_load.tractive_force_N(f_r, f_d, f_a, f_s)
    grade = flat if grade_rad is None else np.asarray(grade_rad, dtype=float)
    return {"t_s": t, "v_mps": v, "v_s_mps": v_s,
            "grade_rad": grade, "a_mps2": a,
            "F_R_N": f_r, "F_D_N": f_d, "F_S_N": f_s, "F_A_N": f_a, "F_T_N": f_t,
            "P_T_W": road_load.traction_power_W(f_t, v_s),
            "T_T_Nm": road_load.wheel_torque_Nm(f_t, p.tire_radius_m),
            "Omega_T_rad_per_s": road_load.wheel_speed_rad_per_s(v_s, p.tire_radius_m)}


_CYCLES = KeptByIdentity(32)


def _cycle_inputs(cycle):
    """:func:`xlsim.core.cycles.cycle_arrays` of a cycle and its top speed (m/s): kept for a
    cycle whose arrays are read-only (a bundled or loaded cycle: frozen, they cannot change)."""
    out = _CYCLES.get(cycle)
    if out is not MISSING:
        return out
    v, grade = cycle_arrays(cycle)
    out = (v, grade, float(np.max(v)) if v.size else 0.0)
    if unchangeable(v) and v is getattr(cycle, "speed_mps", None) and (
            grade is None or unchangeable(grade)) and unchangeable(
            getattr(cycle, "grade_rad", None)):
        _CYCLES.keep(out, cycle)
    return out


_SPEED_CONSTANTS = KeptByIdentity(32)


def _speed_constants(v: np.ndarray) -> tuple[np.ndarray, ...]:
    """The columns of a speed trace that no parameter changes: the acceleration a_i (paper 2.1,
    :func:`xlsim.physics.road_load.acceleration_mps2`), the times t_i, a zero grade and gear 1
    everywhere (one gear). Kept for
    a read-only trace (a cycle's speeds, which a result's ``v_mps`` already shares), then made
    read-only themselves and shared by the results of every run on that trace."""
    const = _SPEED_CONSTANTS.get(v)
    if const is not MISSING:
        return const
    const = (road_load.acceleration_mps2(v), np.arange(v.size, dtype=float), np.zeros(v.size),
             np.ones(v.size))
    if unchangeable(v):
        for x in const:
            x.flags.writeable = False
        _SPEED_CONSTANTS.keep(const, v)
    return const


def per_second(params: Parameters, speed_mps, grade_rad=None, data: VehicleData | None = None,
               lean: bool = False) -> dict[str, np.ndarray]:
    """Paper 2.1-2.4 for every second: forces, torques, speeds, motor and regeneration (no battery).

    One gear (the paper): the chain below. ``params.n_gears > 1``: :func:`geared_per_second`
    (docs/gears.md), which also returns the per-gear arrays of :data:`GEAR_ARRAY_KEYS`.
    ``params`` may hold (n, 1) columns of variants (:mod:`xlsim.runs.batch`): arrays (n, N). ``lean``
    (the batch): ``eta_m`` and ``eta_gen`` hold the efficiency each second uses (the motor's
    where T_B > 0, the generator's elsewhere), not both maps everywhere (see :func:`_machine`).
    """
    p = params
    data = data or default_data()
    # 2.1 tire patch
    cols = tire_patch(p, speed_mps, grade_rad)
    if p.n_gears > 1:
        return geared_per_second(p, cols, data, lean)
    # 2.2 driveline
    ratio = driveline.overall_ratio(p.differential_ratio, p.transmission_ratio)
    eff = driveline.overall_efficiency(p.differential_efficiency, p.transmission_efficiency)
    machine = _machine(p, cols, data, ratio, eff, lean)  # 2.2-2.4
    cols.update({("over_capability" if key == "over" else key):
                 (arr.astype(float) if key == "over" else arr) for key, arr in machine.items()})
    cols["gear"] = _speed_constants(cols["v_mps"])[3]
    return cols


GEAR_ARRAY_KEYS = ("n_all_rpm", "T_all_Nm", "T_max_all_Nm", "ED_m_all_W", "E_regen_all_W",
                   "P_all_W", "feasible_all")
"""Per-gear arrays (shape (n_gears, N)) of a multi-gear run, in ``Result.extras["gears"]``."""


def _machine(p: Parameters, cols, data: VehicleData, ratio, eff, lean: bool = False
             ) -> dict[str, np.ndarray]:
    """Paper 2.2-2.4 after 2.1's ``cols``: motor speed and torque (2.2), T_max, efficiency,
    over capability and electricity of the motor (2.3), speed factor, generator capacity,
    regenerative torque, efficiency and electricity (2.4).

    ``ratio`` = R_D R_G and ``eff`` = eta_D eta_G are scalars (one gear: arrays of shape (N,)) or
    of shape (n_gears, 1) (every gear at once: arrays of shape (n_gears, N)); the operations are
    elementwise, so a gear's values are the same floats either way. ``SF`` depends on the speed
    only and stays of shape (N,); ``over`` is boolean.

    ``lean``: ED_m uses eta_m only where T_B > 0 and E_regen eta_gen only where T_reg > 0 (then
    T_B < 0), so when the two maps share their axes one lookup in both tables
    (:meth:`~xlsim.physics.maps.MachineMap.efficiency_with`) gives each second the efficiency it
    uses, the same numbers; ``eta_m`` and ``eta_gen`` are then that one array. Otherwise (both
    maps everywhere, a scalar torque scale) the same one lookup, and each map's value elsewhere
    is its value at torque 0 (T_reg = 0 where T_B > 0, max(T_B, 0) = 0 elsewhere): its
    zero-torque row at the speed (:func:`_zero_torque_rows`), bit for bit its lookup at 0.
    """
    k = p.motor_torque_scale
    v, t_t, w_t = cols["v_s_mps"], cols["T_T_Nm"], cols["Omega_T_rad_per_s"]
    w_b = driveline.machine_speed_rad_per_s(w_t, ratio)
    n_b = rpm_from_rad_per_s(w_b)
    if np.shape(t_t) != np.shape(w_b):  # every gear at once: T_T of each
        t_t = np.broadcast_to(t_t, np.broadcast_shapes(np.shape(t_t), np.shape(w_b)))
    t_b = driveline.machine_torque_Nm(t_t, ratio, eff)
    # 2.3 motor
    m = data.motor
    cell = m.speed_cell(n_b)  # one speed lookup serves every map on the same speed axis
    t_max = m.max_torque_at(n_b, k, m.curve_cell(n_b, cell))
    over = motor.over_capability(t_b, t_max, n_b, m.max_speed_rpm)
    # 2.4 regeneration
    g = data.generator
    gcell = cell if shares_axis(g.speed_rpm, m.speed_rpm) else g.speed_cell(n_b)
    sf = regen.speed_factor(v, p.regen_max_fraction, p.regen_a, p.regen_b)
    if shares_axis(g.max_torque_speed_rpm, m.max_torque_speed_rpm) and shares_axis(
            g.max_torque_Nm, m.max_torque_Nm):  # the same curve (the default maps): its values
        t_max_gen = t_max.copy()
    else:
        t_max_gen = g.max_torque_at(n_b, k, g.curve_cell(n_b, gcell))
    t_reg = regen.regen_torque_Nm(t_b, sf, t_max_gen)
    shared = m.shares_axes(g)
    # both maps everywhere (not lean): where a second uses one map, the other is at torque 0
    # (T_reg = 0 where T_B > 0, max(T_B, 0) = 0 elsewhere): its zero-torque row at the speed
    zero = _zero_torque_rows(m, g) if (
        not lean and shared and np.ndim(k) == 0 and np.ndim(t_b)) else None
    if (lean and shared) or zero is not None:
        # the efficiency each second's electricity uses: the motor's at T_B where T_B > 0, the
        # generator's at T_reg elsewhere (one lookup of both tables stacked)
        drive = t_b > 0
        eta_m = eta_gen = m.efficiency_with(g, drive, np.where(drive, t_b, t_reg), n_b, k, cell)
        if zero is not None:  # the other map's: the generator's row where T_B > 0 (second half)
            rows, size = zero
            j, f = cell
            other = linear(None, rows, None, (j + drive * size, f))
            eta_m = np.where(drive, eta_m, other)
            eta_gen = np.where(drive, other, eta_gen)
    else:
        eta_m = m.efficiency_at(np.maximum(t_b, 0.0), n_b, k, cell)
        eta_gen = g.efficiency_at(t_reg, n_b, k, gcell)
    ed_m = motor.motor_power_W(w_b, t_b, eta_m)
    e_regen = regen.regen_power_W(w_b, t_reg, eta_gen)
    return {"Omega_B_rad_per_s": w_b, "n_B_rpm": n_b, "T_B_Nm": t_b, "T_max_Nm": t_max,
            "over": over, "eta_m": eta_m, "ED_m_W": ed_m, "SF": sf,
            "T_max_gen_Nm": t_max_gen, "T_reg_Nm": t_reg, "eta_gen": eta_gen,
            "E_regen_W": e_regen}


def _zero_torque_rows(m: MachineMap, g: MachineMap):
    """The efficiency rows of two maps at torque 0 (their first rows) one after the other, and
    the length of one, where a lookup at torque 0 gives them bit for bit: the torque axis starts
    at 0 or above (0 is clamped to its first point: the cell's fraction is 0), and every
    efficiency is finite and within [-1e300, 1e300] (so z00 + 0 (z10 - z00) = z00,
    :func:`xlsim.physics.maps.interpolate_cell`). None otherwise. Kept for maps whose arrays are
    read-only."""
    rows = _KEPT.get2(m, g)
    if rows is not MISSING:
        return rows
    rows = None
    tables = [np.asarray(x.efficiency, dtype=float) for x in (m, g)]
    if all(float(x.torque_Nm[0]) >= 0.0 for x in (m, g)) and all(
            np.all(np.abs(t) <= 1e300) for t in tables):
        rows = (np.concatenate([t[0] for t in tables]), tables[0].shape[1])
    if all(unchangeable(x.efficiency) and unchangeable(x.torque_Nm) for x in (m, g)):
        _KEPT.keep2(rows, m, g)
    return rows


def choose_gears(p_all_W, feasible, speed_ok, torque_margin_Nm) -> tuple[np.ndarray, np.ndarray]:
    """The shift strategy of a multi-gear BEV for every second (docs/gears.md; the ICV's rule,
    :mod:`xlsim.physics.gearbox`, with electricity instead of fuel). Inputs have shape (n_gears, N).

    The feasible gear with the lowest battery-side power ``P_g = ED_m,g - E_regen,g + P_aux`` (W)
    is engaged (ties, within :func:`xlsim.physics.driveline.tie_band`: the lower gear); when braking that is the gear recovering most. Where no gear
    is feasible, the gear with the largest torque margin ``T_max,g - T_g`` among those in the speed
    range, or the top gear (lowest motor speed) when none is, and the second is over capability.
    Returns ``(index, over)``: the 0-based gear index per second and the over-capability mask.
    """
    n_gears = p_all_W.shape[0]
    any_feasible = feasible.any(axis=0)
    from ..physics.driveline import tie_band

    p_ok = np.where(feasible, p_all_W, np.inf)
    lowest = np.min(p_ok, axis=0)
    with np.errstate(invalid="ignore"):  # no feasible gear: inf - inf, handled by the fallback
        best = np.argmax(p_ok <= lowest + tie_band(lowest), axis=0)
    margin = np.where(speed_ok, torque_margin_Nm, -np.inf)
    fallback = np.where(speed_ok.any(axis=0), np.argmax(margin, axis=0), n_gears - 1)
    return np.where(any_feasible, best, fallback), ~any_feasible


def geared_per_second(p: Parameters, cols: dict[str, np.ndarray], data: VehicleData,
                      lean: bool = False) -> dict[str, np.ndarray]:
    """Paper 2.2-2.4 for a BEV with ``p.n_gears > 1`` gears (docs/gears.md), after 2.1's ``cols``.

    Every gear's motor speed, torque, T_max, ED_m and E_regen is computed
    (:func:`_machine`), the gear of each second is chosen by :func:`choose_gears` and its
    values become the per-second columns (plus ``gear``, 1-based). The arrays of every gear are
    returned under the keys of :data:`GEAR_ARRAY_KEYS` as well (popped into ``Result.extras``).
    """
    ratio, eff = gear_arrays(p)
    allg = _machine(p, cols, data, ratio, eff, lean)
    p_all = bat.battery_power_W(allg["ED_m_W"], allg["E_regen_W"], p.aux_power_W)
    feasible = ~allg["over"]
    speed_ok = allg["n_B_rpm"] <= data.motor.max_speed_rpm
    idx, over = choose_gears(p_all, feasible, speed_ok, allg["T_max_Nm"] - allg["T_B_Nm"])
    for key, arr in allg.items():
        if key == "SF":
            cols[key] = arr
        elif key != "over":
            cols[key] = np.ascontiguousarray(_in_gear(arr, idx))
    cols["over_capability"] = over.astype(float)
    cols["gear"] = (idx + 1).astype(float)
    cols.update({"n_all_rpm": allg["n_B_rpm"], "T_all_Nm": allg["T_B_Nm"],
                 "T_max_all_Nm": allg["T_max_Nm"], "ED_m_all_W": allg["ED_m_W"],
                 "E_regen_all_W": allg["E_regen_W"], "P_all_W": p_all, "feasible_all": feasible})
    return cols


def simulate(params: Parameters, cycle, data: VehicleData | None = None, mode: str = "cd"
             ) -> Result:
    """Drive ``params`` through ``cycle`` (an :class:`xlsim.core.cycles.Cycle`) and report (MODEL.md 0-6).

    ``mode`` is "cd" (charge depleting: plug electricity ED_el) or "cs" (charge sustaining, series
    PHEV: fuel ED_f; the battery's charge throughput is the same, the engine puts it back).
    """
    return simulate_modes(params, cycle, data, (mode,))[mode]


def simulate_modes(params: Parameters, cycle, data: VehicleData | None = None,
                   modes=MODES) -> dict[str, Result]:
    """:func:`simulate` in each of ``modes`` ("cd", "cs") from one drive through ``cycle``.

    Paper 2.1-2.5 (the per-second physics and the battery) do not depend on the mode, only the
    summary does (2.6: plug electricity in CD, fuel in CS), so they are computed once and each
    mode's summary from them: ``{mode: Result}``, each equal to ``simulate(params, cycle, data,
    mode)``. The results share their per-second arrays (each has its own dict of them).
    """
    modes = tuple(modes)
    for mode in modes:
        if mode not in MODES:
            raise XlsimError(f"unknown mode {mode!r}: expected 'cd' (charge depleting) or 'cs' "
                             f"(charge sustaining)", where="mode")
    p = params
    data = data or default_data()
    v, grade, top = _cycle_inputs(cycle)
    p.check_road_load_positive(top)  # MODEL.md 1
    check_tire_radius(p, top)  # MODEL.md 10
    # the compiled path (jit.enabled()): paper 2.1-2.5 in one compiled loop where it covers p,
    # the totals first; the per-second table is made when it is read (fused.LazyColumns)
    compiled = _jit.enabled()
    totals = _fused.summary_run(p, v, grade, data) if compiled else None
    if totals is not None:
        return _lazy_results(p, cycle, v, grade, data, modes, totals)
    fused = _fused.single_run(p, v, grade, data) if compiled else None
    if fused is not None:
        cols, trace, finite = fused
        gears, power = {}, cols["P_W"]
    else:
        finite = False  # not known: check_finite looks at every column
        with np.errstate(all="ignore"):  # non-finite values are found and named below
            cols = per_second(p, v, grade, data)
            gears = {k: cols.pop(k) for k in GEAR_ARRAY_KEYS if k in cols}
            # 2.5 battery
            power = bat.battery_power_W(cols["ED_m_W"], cols["E_regen_W"], p.aux_power_W)
            trace = bat.simulate_battery(power, data.battery, p.battery_voltage_V,
                                         p.battery_capacity_Ah, p.soc_initial, p.soc_min,
                                         compiled=compiled)
        cols.update({"P_W": power, "SOC": trace.soc, "Q_Ah": trace.charge_Ah,
                     "dV_V": trace.voltage_drop_V, "V_V": trace.voltage_V,
                     "A_A": trace.current_A, "dQ_Ah": trace.dQ_Ah,
                     "SOC_end": trace.soc_end_of_second, "recharge": trace.recharge,
                     "SOC_next": trace.soc_next})
    check_terminal_voltage(p, power, trace)
    acc = _acceleration_of(p, data.motor)
    out = {}
    for n, mode in enumerate(modes):
        summary, warnings = summarise(p, cycle, cols, trace, acc, data, mode)
        # the columns once (the same arrays), unless the fused loop found them finite
        check_finite(cols if n == 0 and not finite else {}, summary, p)
        extras = {"battery_iterations": trace.iterations}
        if gears:
            extras["gears"] = dict(gears)
        out[mode] = Result(dict(cols) if n else cols, summary, acc, mode, p, warnings,
                           extras=extras)
    return out


def _lazy_results(p, cycle, v, grade, data, modes, totals) -> dict[str, Result]:
    """:func:`simulate_modes` from the compiled loop's totals (:func:`xlsim.runs.fused.summary_run`,
    which checked every value and the terminal voltage): each mode's summary now, its
    per-second table when it is first read (:class:`xlsim.runs.fused.LazyColumns`)."""
    acc = _acceleration_of(p, data.motor)
    made = []

    def table():  # made once for all modes (they share the arrays, as the eager path's)
        if not made:
            made.append(_fused.single_run(p, v, grade, data)[0])
        return dict(made[0])

    out = {}
    for mode in modes:
        summary, warnings = summarise_totals(p, cycle, totals, acc, data, mode)
        check_finite({}, summary, p)
        out[mode] = Result(_fused.LazyColumns(table), summary, acc, mode, p, warnings,
                           extras={"battery_iterations": 0})
    return out


def summarise(p: Parameters, cycle, cols, trace, acc: Acceleration, data: VehicleData, mode: str):
    """The summary of one run (keys of :data:`xlsim.core.result.SUMMARY`) and the user's warnings."""
    power = cols["P_W"]
    p_max = float(np.abs(power).max()) if power.size else 0.0
    edge = data.battery.power_W[-1]
    # the arrays' own sum and max (np.sum's and np.max's, without their wrappers)
    totals = {"distance_km": _distance_km_of(cols["v_s_mps"]),  # MODEL.md 0
              "P_T_W": cols["P_T_W"].sum(), "ED_m_W": cols["ED_m_W"].sum(),
              "E_regen_W": cols["E_regen_W"].sum(), "dQ_Ah": float(trace.dQ_Ah.sum()),
              "recharges": trace.recharges, "soc_end": trace.soc_end,
              "over": int(cols["over_capability"].sum()), "max_abs_power_W": p_max,
              "seconds_beyond_table": int(np.sum(np.abs(power) > edge)) if p_max > edge else 0,
              "soc_max": float(trace.soc_next.max()) if trace.soc_next.size else 0.0,
              "charging_drops_V": _fused.kept_charging_drops_V(p, data.battery)}
    return summarise_totals(p, cycle, totals, acc, data, mode)


# a single run's values of read-only inputs (below): a map pair's zero-torque rows (get2) and a
# speed array's distance (get) in one store, forgotten together
_KEPT = KeptByIdentity(64)


def _distance_km_of(v_s) -> float:
    """L_DC of the evaluation speeds (:func:`xlsim.physics.road_load.cycle_distance_km`, km),
    kept for a read-only array (a cycle's speeds under the paper's step rule)."""
    distance = _KEPT.get(v_s)
    if distance is not MISSING:
        return distance
    distance = float(road_load.cycle_distance_km(v_s))
    if unchangeable(v_s):
        _KEPT.keep(distance, v_s)
    return distance


def summarise_totals(p: Parameters, cycle, totals: dict, acc: Acceleration, data: VehicleData,
                     mode: str):
    """:func:`summarise` from a run's totals (the compiled path's single run has no per-second
    table to sum: :func:`xlsim.runs.fused.summary_run`): ``distance_km``; the sums along time
    ``P_T_W``, ``ED_m_W``, ``E_regen_W`` (W s), ``dQ_Ah``; ``recharges``, ``soc_end``, ``over``
    (seconds over capability), ``max_abs_power_W`` (the largest |P_i|),
    ``seconds_beyond_table`` (|P_i| beyond the voltage-drop table) and ``soc_max`` (the largest
    SOC_{i+1}); optionally ``charging_drops_V`` (the recharge's over-potentials at SOC_0 and
    SOC_min, :func:`xlsim.physics.battery.charging_drops_V`, where the caller keeps them, and
    at SOC_end where it has that too)."""
    warnings = list(getattr(cycle, "notes", ()))
    distance = totals["distance_km"]
    dq_total = totals["dQ_Ah"]
    n = totals["recharges"]
    soc_end = totals["soc_end"]
    over = totals["over"]
    if over:
        warnings.append(
            f"the vehicle cannot follow the cycle in {over} s: the motor's maximum torque (or speed "
            f"range) is exceeded there{' in every gear' if p.n_gears > 1 else ''}; those seconds "
            f"are computed with the clamped efficiency")
    p_max = totals["max_abs_power_W"]
    if p_max > data.battery.power_W[-1]:
        beyond = totals["seconds_beyond_table"]
        warnings.append(
            f"battery power exceeds the voltage-drop table ({data.battery.power_W[-1] / 1000:g} kW) "
            f"in {beyond} s (peak {p_max / 1000:.1f} kW); the table's edge value is used there")
    t_0_60 = _t_0_60_of(acc)  # NaN where 60 mph is never reached (Acceleration.t_0_60_s)
    if t_0_60 != t_0_60:  # NaN
        warnings.append(
            f"the vehicle never reaches 60 mph: the net force is not positive from "
            f"{acc.stall_speed_mph:g} mph on")
    values, defined = summary_columns(
        p, distance, totals["P_T_W"], totals["ED_m_W"], totals["E_regen_W"], dq_total, n,
        soc_end, over, t_0_60, data.battery, mode, totals.get("charging_drops_V"))
    summary = {"cycle": getattr(cycle, "name", "cycle")}
    for k, v in values.items():
        summary[k] = (int(v) if k in _COUNT_KEYS else float(v)) if defined[k] else None
    if distance <= 0:
        warnings.append("the cycle covers no distance: values per 100 km are undefined (null)")
    ed = summary["ED_el_MJ_per_100km" if mode == "cd" else "ED_f_MJ_per_100km"]
    if ed is not None and ed < 0:
        warnings.append(
            f"the energy demand is negative ({ed:.4g} MJ/100 km): the cycle recovers more than the "
            f"vehicle uses (a long downhill?); per-100-km values and the efficiency are not "
            f"comparable with those of a closed cycle")
    soc_max = totals["soc_max"]
    if soc_max > 1.0:
        warnings.append(
            f"the state of charge rises above 1 (to {soc_max:.4g}): regeneration puts in more "
            f"charge than the battery holds (MODEL.md 5 does not cap SOC)")
    return summary, warnings


_COUNT_KEYS = frozenset(("recharges", "seconds_over_capability"))  # integers in a summary
_PER_100KM = frozenset(k for k in SUMMARY_KEYS if k.endswith("per_100km"))
_DEFINED_SCALAR = {d: {k: d if k in _PER_100KM else True for k in SUMMARY_KEYS[1:]}
                   for d in (True, False)}  # _summary_columns' defined, one run, by L_DC > 0


def summary_columns(p, distance_km, traction_W_s, motor_W_s, regen_W_s, dQ_total_Ah, recharges,
                    soc_end, seconds_over_capability, t_0_60_s, table: VoltageDropTable,
                    mode: str, drops_V=None):
    """The summary's values (paper 2.3-2.6; MODEL.md 5-6) from a run's totals, and where each is
    defined: ``(values, defined)``, two dicts keyed by :data:`xlsim.core.result.SUMMARY_KEYS` less
    ``cycle``. Broadcasts: ``p`` a parameter set of scalars (one run) or of (n,) columns, the
    totals scalars or (n,) (a batch of variants, :mod:`xlsim.runs.batch`).

    ``traction_W_s``, ``motor_W_s``, ``regen_W_s``: sum_i P_T,i, ED_m,i, E_regen,i (J);
    ``t_0_60_s`` NaN where 60 mph is never reached. Undefined (None in a single run's summary,
    NaN in a batch): per-100-km values of a cycle without distance, the efficiencies where their
    denominator is 0, the range in charge-sustaining mode or without charge used, t_0_60_s.
    ``drops_V``: the recharge's over-potentials at SOC_0 and SOC_min where the caller has them
    (:func:`xlsim.physics.battery.charging_drops_V`).
    """
    # one run: plain Python floats (the same IEEE arithmetic as numpy's, at a fifth of the cost
    # of numpy scalars), and where a division by zero raises there, numpy float scalars (numpy's
    # inf or NaN, as 0-d arrays give); a batch: (n,) arrays
    totals = (traction_W_s, motor_W_s, regen_W_s, dQ_total_Ah)
    if type(dQ_total_Ah) is float or np.ndim(dQ_total_Ah) == 0:
        try:
            return _summary_columns(p, distance_km, *map(float, totals), recharges, soc_end,
                                    seconds_over_capability, t_0_60_s, table, mode, drops_V, 0.0)
        except ZeroDivisionError:
            return _summary_columns(p, distance_km, *map(np.float64, totals), recharges, soc_end,
                                    seconds_over_capability, t_0_60_s, table, mode, drops_V,
                                    np.float64(0.0))
    return _summary_columns(p, distance_km, *(np.asarray(x, dtype=float) for x in totals),
                            recharges, soc_end, seconds_over_capability, t_0_60_s, table, mode,
                            drops_V, None)


def _summary_columns(p, distance_km, traction_W_s, motor_W_s, regen_W_s, dQ_total_Ah, recharges,
                     soc_end, seconds_over_capability, t_0_60_s, table, mode, drops_V, zero):
    """:func:`summary_columns` of totals that are Python floats or numpy float scalars (one run:
    ``zero`` 0.0 of their type) or (n,) arrays (a batch: ``zero`` None)."""
    scalar = zero is not None
    has_distance = distance_km > 0
    scale = 0.01 * distance_km if distance_km > 0 else 1.0
    if not scalar:
        zero = np.zeros(np.shape(dQ_total_Ah))

    def per_100km(total_W_s):
        return total_W_s / scale / 1e6

    with np.errstate(all="ignore"):  # non-finite values are found and named by check_finite
        if mode == "cd":
            scl = bat.stationary_charging_losses_kWh(
                table, p.charging_power_W, p.soc_initial, p.soc_min, soc_end,
                p.battery_capacity_Ah, recharges, drops_V)
            ed_el_kwh = bat.plug_energy_kWh_per_100km(p.battery_voltage_V, dQ_total_Ah, scl,
                                                      distance_km, p.charger_efficiency)
            ed_f = zero
        else:
            scl = ed_el_kwh = zero
            ed_f = MJ_PER_KWH * bat.fuel_energy_kWh_per_100km(
                p.battery_voltage_V, dQ_total_Ah, distance_km, p.cs_generator_efficiency,
                p.cs_gear_efficiency, p.engine_efficiency)
        ed_t, ed_m = per_100km(traction_W_s), per_100km(motor_W_s)
        ed_el = MJ_PER_KWH * ed_el_kwh
        ed = ed_el if mode == "cd" else ed_f
        efficiency = ed_t / ed
        traction = ed_t / ed_m
        range_km = (p.soc_initial - p.soc_min) * p.battery_capacity_Ah / dQ_total_Ah * distance_km
        e_regen = per_100km(regen_W_s)
    always = True if scalar else np.ones(np.shape(dQ_total_Ah), dtype=bool)
    with_distance = always & has_distance
    values = {"distance_km": zero + distance_km, "ED_T_MJ_per_100km": ed_t,
              "ED_m_MJ_per_100km": ed_m, "E_regen_MJ_per_100km": e_regen,
              "dQ_total_Ah": dQ_total_Ah, "recharges": recharges, "SCL_kWh": scl,
              "ED_el_MJ_per_100km": ed_el, "ED_el_kWh_per_100km": ed_el_kwh,
              "ED_f_MJ_per_100km": ed_f, "efficiency": efficiency, "traction_efficiency": traction,
              "range_km": range_km, "seconds_over_capability": seconds_over_capability,
              "t_0_60_s": t_0_60_s}
    if scalar:  # the same as below, from a kept dict (one run: Python bools)
        defined = dict(_DEFINED_SCALAR[bool(has_distance)])
    else:
        defined = {k: with_distance if k in _PER_100KM else always for k in values}
    defined.update(efficiency=with_distance & (ed != 0),
                   traction_efficiency=with_distance & (ed_m != 0),
                   range_km=with_distance & (mode == "cd") & (dQ_total_Ah > 0),
                   t_0_60_s=always & (t_0_60_s == t_0_60_s))  # not NaN
    assert tuple(values) == SUMMARY_KEYS[1:]
    return values, defined


# -- finite results (MODEL.md 10) ----------------------------------------------------------------
NON_FINITE_CULPRITS = {
    "F_R_N": "mass_kg", "F_A_N": "mass_kg", "F_T_N": "mass_kg", "P_T_W": "mass_kg",
    "SOC_end": "battery_capacity_Ah", "SOC_next": "battery_capacity_Ah",
    "Omega_T_rad_per_s": "tire_radius_m", "T_T_Nm": "tire_radius_m",
    "Omega_B_rad_per_s": "differential_ratio", "n_B_rpm": "differential_ratio",
    "T_B_Nm": "differential_efficiency", "eta_m": "motor map", "eta_gen": "generator map",
    "dV_V": "battery table", "V_V": "battery_voltage_V", "A_A": "battery_voltage_V",
    "dQ_Ah": "battery_voltage_V", "Q_Ah": "battery_capacity_Ah", "SOC": "battery_capacity_Ah",
}
"""The input most likely responsible when a per-second column is not finite (MODEL.md 10)."""

FINITE_COLUMNS = frozenset({"t_s", "gear", "over_capability", "recharge"})
"""Per-second columns finite whatever the inputs: times, gear numbers and 0/1 flags."""

FLOWS_INTO = {
    "v_mps": ("v_s_mps", "v_s,i = v_i, or (v_{i-1} + v_i) / 2"),
    "v_s_mps": ("F_S_N", "F_S = c_spin v_s"),
    "a_mps2": ("F_A_N", "F_A = M (1 + k_rot) a"),
    "F_R_N": ("F_T_N", "F_T = F_R + F_D + F_A + F_S"),
    "F_D_N": ("F_T_N", "F_T = F_R + F_D + F_A + F_S"),
    "F_S_N": ("F_T_N", "F_T = F_R + F_D + F_A + F_S"),
    "F_A_N": ("F_T_N", "F_T = F_R + F_D + F_A + F_S"),
    "F_T_N": ("T_T_Nm", "T_T = r F_T"),
    "T_T_Nm": ("T_B_Nm", "T_B = T_T / (eta R) where T_T > 0, else T_T eta / R"),
    "Omega_T_rad_per_s": ("Omega_B_rad_per_s", "Omega_B = R Omega_T"),
    "Omega_B_rad_per_s": ("E_regen_W", "E_regen = Omega_B |T_reg| eta_gen"),
    "T_reg_Nm": ("E_regen_W", "E_regen = Omega_B |T_reg| eta_gen"),
    "eta_gen": ("E_regen_W", "E_regen = Omega_B |T_reg| eta_gen"),
    "P_W": ("A_A", "A = P / V"),
    "A_A": ("dQ_Ah", "dQ = A / 3600 s/h"),
    "dV_V": ("V_V", "V = V_nominal - sign(P) dV"),
}
"""Per-second columns of a one-gear BEV run whose every non-finite value makes the column named
non-finite in the same second, whatever the other operands: the formula given takes it through
a sum, a difference, a product or the numerator of a quotient (NaN and +-inf always give NaN or
+-inf there: inf - inf and 0 inf are NaN; only a divisor can turn inf into 0). Following them
every chain ends in a column of :data:`SINK_COLUMNS`, so :func:`check_finite` sums only those
on its first look (tests/test_numpy_paths.py checks each flow with the physics function that
computes it)."""

SINK_COLUMNS = tuple(k for k in PER_SECOND_KEYS if k not in FLOWS_INTO and k not in FINITE_COLUMNS)
"""The per-second columns of a one-gear BEV run that :func:`check_finite` looks at first: finite
there means finite everywhere (:data:`FLOWS_INTO`)."""

_BEV_KEYS = frozenset(PER_SECOND_KEYS)

SUMMARY_CULPRITS = {
    "ED_m_MJ_per_100km": ("differential_efficiency", "transmission_efficiency"),
    "E_regen_MJ_per_100km": ("differential_ratio", "motor_torque_scale"),
    "ED_f_MJ_per_100km": ("engine_efficiency", "cs_generator_efficiency", "cs_gear_efficiency"),
    "ED_el_MJ_per_100km": ("charger_efficiency",), "ED_el_kWh_per_100km": ("charger_efficiency",),
    "efficiency": ("engine_efficiency", "cs_generator_efficiency", "cs_gear_efficiency",
                   "charger_efficiency"),
}
"""The inputs (the smallest of them is named) when a summary value is not finite (MODEL.md 10)."""


def tire_radius_overflows(differential_ratio, tire_radius_m, top_speed_mps):
    """True where v R / r (machine speed) or T R / r (wheel force) can overflow: v up to the top
    speed or 60 mph, R up to R_D times the largest gear ratio allowed (100), T up to 1e6 N m.
    Broadcasts (one row per batch variant)."""
    if isinstance(differential_ratio, float) and isinstance(tire_radius_m, float):
        ratio = max(differential_ratio, 1.0) * 100.0  # one run: the same arithmetic on floats
        try:
            speed = max(top_speed_mps, 60 * 0.44704) * ratio / tire_radius_m
            force = 1e6 * ratio / tire_radius_m
        except ZeroDivisionError:  # numpy: inf
            return True
        return not (math.isfinite(speed) and math.isfinite(force))
    ratio = np.maximum(np.asarray(differential_ratio, dtype=float), 1.0) * 100.0
    with np.errstate(all="ignore"):
        speed = max(top_speed_mps, 60 * 0.44704) * ratio / np.asarray(tire_radius_m, dtype=float)
        force = 1e6 * ratio / np.asarray(tire_radius_m, dtype=float)
    return ~(np.isfinite(speed) & np.isfinite(force))


def check_tire_radius(p, top_speed_mps: float) -> None:
    """Refuse a tire radius so small that the wheel or motor speed, or the 0-60 wheel force,
    overflows to infinity (a subnormal radius, MODEL.md 10): ParameterError naming it."""
    if tire_radius_overflows(p.differential_ratio, p.tire_radius_m, top_speed_mps):
        raise ParameterError(
            f"{p.tire_radius_m:g} m is too small: the wheel and motor speeds v R / r overflow "
            f"(results would be infinite or NaN)", where="tire_radius_m",
            hint="give the tire's rolling radius in m (a car's is about 0.3)")


def check_terminal_voltage(p, power_W, trace) -> None:
    """Refuse a pack whose voltage drop reaches its nominal voltage (MODEL.md 10): the terminal
    voltage V_i = V_nom - dV_i must stay positive while discharging, else current and charge are
    meaningless (a 5 V pack on the 363-V voltage-drop table). ParameterError naming
    battery_voltage_V, the second and the drop."""
    v = np.asarray(trace.voltage_V)
    if v.size and not v.min() > 0:  # (NaN too)
        positive = v > 0
        i = int(np.argmax(~positive))
        raise ParameterError(
            f"the voltage drop {trace.voltage_drop_V[i]:.4g} V at {power_W[i] / 1000:.4g} kW "
            f"(second {i}) reaches the nominal voltage {p.battery_voltage_V:g} V: the terminal "
            f"voltage would be {trace.voltage_V[i]:.4g} V", where="battery_voltage_V",
            hint="give the pack's nominal voltage, or a voltage-drop table for this pack")


def most_extreme_input(p) -> str:
    """The numeric input farthest from its default, in orders of magnitude: the one to name when
    no rule says which input made a value non-finite."""
    best, far = "parameters", -1.0
    for spec in getattr(p, "SPECS", None) or _specs_of(p):
        x = getattr(p, spec.name, None)
        if spec.choices or not isinstance(x, float) or not spec.default or x == 0:
            continue
        d = abs(math.log10(abs(x)) - math.log10(abs(spec.default)))
        if d > far:
            best, far = spec.name, d
    return best


def _specs_of(p):
    from ..core.params import PARAMETERS

    try:
        from ..core.icv_params import ICV_PARAMETERS, ICVParameters
        if isinstance(p, ICVParameters):
            return ICV_PARAMETERS
    except ImportError:  # pragma: no cover
        pass
    return PARAMETERS


def _non_finite_suspects(cols, one_gear=False) -> list:
    """The columns of ``cols`` whose sum is not finite (:func:`check_finite`). ``one_gear``: a
    one-gear BEV run's table, whose :data:`SINK_COLUMNS` are summed first (every other column
    is finite when they are, :data:`FLOWS_INTO`)."""
    with np.errstate(over="ignore", invalid="ignore"):
        if one_gear and len(cols) == len(_BEV_KEYS) and cols.keys() == _BEV_KEYS:
            try:
                sinks = np.concatenate([cols[k] for k in SINK_COLUMNS])  # the engine's 1-D arrays
            except ValueError:  # arrays of several dimensions: the full look below
                sinks = None
            if sinks is not None and sinks.dtype.kind == "f" and math.isfinite(sinks.sum()):
                return []
        # a finite sum means every value is finite (inf and NaN propagate); only a column whose
        # sum is not (a non-finite value, or an overflow of finite ones) is looked at closely.
        # First all columns of one shape at once (one sum, the usual case: nothing to find)
        floats = {k: a for k, a in ((k, v if type(v) is np.ndarray else np.asarray(v))
                                    for k, v in cols.items()) if a.dtype.kind == "f"}
        shapes = {a.shape for a in floats.values()}
        # each array once (v_s_mps is v_mps under the paper's step rule), less the columns
        # finite by construction (times, 0/1 flags, gear numbers)
        arrays = list({id(a): a for k, a in floats.items() if k not in FINITE_COLUMNS}.values())
        if len(shapes) == 1 and len(next(iter(shapes))) == 1 and (
                not arrays or math.isfinite(np.concatenate(arrays).sum())):
            suspects = []
        else:
            suspects = [key for key, arr in floats.items() if not math.isfinite(arr.sum())]
    return suspects


def check_finite(cols, summary, p) -> None:
    """Every per-second value and every summary value finite (None where undefined); else a
    ParameterError naming the input responsible (:data:`NON_FINITE_CULPRITS`), MODEL.md 10."""
    if not cols:  # the summary only (a compiled run's loop checked every per-second value)
        suspects = ()
    else:
        suspects = _non_finite_suspects(cols, getattr(p, "n_gears", 0) == 1)
    for key in suspects:
        a = np.asarray(cols[key])
        if not np.isfinite(a).all():
            i = int(np.argmax(~np.isfinite(a.reshape(-1))))
            where = NON_FINITE_CULPRITS.get(key) or most_extreme_input(p)
            raise ParameterError(
                f"these inputs make {key} non-finite ({a.reshape(-1)[i]}) at second {i}: xlsim "
                f"reports finite results only", where=where)
    for key, val in summary.items():
        if isinstance(val, float) and not math.isfinite(val):
            names = [n for n in SUMMARY_CULPRITS.get(key, ()) if hasattr(p, n)]
            where = min(names, key=lambda n: getattr(p, n)) if names else most_extreme_input(p)
            raise ParameterError(f"{getattr(p, where, '')} makes {key} non-finite ({val}): "
                                 f"xlsim reports finite results only", where=where)


@frozen_record
class Resizing:
    """Result of a machine resizing (paper 2.6): the torque scale that restores a 0-60 mph time.

    ``scale_name`` is the parameter that was set: motor_torque_scale (BEV) or engine_torque_scale
    (ICV, :mod:`xlsim.icv`).
    """

    target_t_0_60_s: float
    t_0_60_before_s: float | None
    torque_scale_before: float
    torque_scale: float
    t_0_60_after_s: float
    tolerance_s: float
    scale_name: str = "motor_torque_scale"

    def to_dict(self) -> dict:
        return {"target_t_0_60_s": self.target_t_0_60_s,
                "t_0_60_before_s": self.t_0_60_before_s,
                f"{self.scale_name}_before": self.torque_scale_before,
                self.scale_name: self.torque_scale,
                "t_0_60_after_s": self.t_0_60_after_s,
                "tolerance_s": self.tolerance_s}


def goal_seek_torque_scale(changed, machine, acceleration, scale_name: str, *, baseline=None,
                           target_t_0_60_s: float | None = None,
                           tolerance_s: float | None = None, what: str = "vehicle") -> Resizing:
    """The torque scale (``scale_name``) giving ``changed`` the baseline's 0-60 mph time.

    Paper 2.6: "use the Excel goal seek function to set the 0-60 mph time back to the baseline value
    by changing the torque scaling factor". ``acceleration(params, machine, torque_scale=None)``
    is the 0-60 run of the powertrain (:func:`acceleration_for` for a BEV); every increment's full
    force scales with k, so :func:`xlsim.physics.performance.resize_torque_scale` (safeguarded
    Newton on a bracket) finds k until the time is within ``tolerance_s`` (default 1e-9 s).
    """
    from ..core.errors import PerformanceError
    from ..physics.performance import DEFAULT_RESIZE_TOLERANCE_S, resize_torque_scale

    tol = DEFAULT_RESIZE_TOLERANCE_S if tolerance_s is None else tolerance_s
    if target_t_0_60_s is None:
        if baseline is None:
            raise ValueError("give a baseline vehicle or a target 0-60 mph time")
        base_run = acceleration(baseline, machine)
        if base_run.t_0_60_s is None:
            raise PerformanceError(
                f"the baseline {what} never reaches 60 mph (net force not positive from "
                f"{base_run.stall_speed_mph:g} mph): there is no 0-60 time to restore",
                where="baseline")
        target_t_0_60_s = base_run.t_0_60_s
    elif not target_t_0_60_s > 0:
        raise PerformanceError(f"the target 0-60 mph time must be positive, got {target_t_0_60_s:g}",
                               where="target_t_0_60_s")
    before = acceleration(changed, machine)
    at_one = acceleration(changed, machine, torque_scale=1.0)
    inertial = changed.mass_kg * (1.0 + changed.rotational_inertia_factor)
    try:
        k = resize_torque_scale(target_t_0_60_s, at_one, inertial, tol)
    except ValueError as exc:
        raise PerformanceError(str(exc), where=scale_name) from None
    after = acceleration(changed, machine, torque_scale=k)
    return Resizing(target_t_0_60_s, before.t_0_60_s, getattr(changed, scale_name), k,
                    after.t_0_60_s, tol, scale_name)


def resize_motor(changed: Parameters, motor_map: MachineMap, *, baseline: Parameters | None = None,
                 target_t_0_60_s: float | None = None,
                 tolerance_s: float | None = None) -> Resizing:
    """Find motor_torque_scale for ``changed`` so that its 0-60 mph time equals the baseline's.

    Paper 2.6 (MODEL.md 6). The target is ``baseline``'s 0-60 time, or ``target_t_0_60_s``
    directly; see :func:`goal_seek_torque_scale` for the method and tolerance.
    """
    return goal_seek_torque_scale(changed, motor_map, acceleration_for, "motor_torque_scale",
                                  baseline=baseline, target_t_0_60_s=target_t_0_60_s,
                                  tolerance_s=tolerance_s)
