"""The fused per-second loop of the compiled path (issue 13): paper 2.1-2.5 of one variant, one
second after the other, by the physics functions themselves.

For each variant and each second the loop :func:`run_variants` calls
:func:`variant_second`, which calls the functions of
:mod:`xlsim.physics` on that second's floats, in the order of :func:`xlsim.runs.simulate.per_second`
and :func:`xlsim.runs.simulate.simulate_modes`: 2.1 :mod:`~xlsim.physics.road_load`, 2.2
:mod:`~xlsim.physics.driveline`, 2.3 :mod:`~xlsim.physics.motor` with the map lookups of
:mod:`~xlsim.physics.maps` (:func:`~xlsim.physics.maps.cell_of`, for the max-torque curves
:func:`~xlsim.physics.maps.lerp` at the cell as :func:`~xlsim.physics.maps.linear`, and
:func:`~xlsim.physics.maps.interpolate_cell` at the cells as
:func:`~xlsim.physics.maps.bilinear_at` and ``bilinear_value``), 2.4
:mod:`~xlsim.physics.regen`, 2.5 :func:`~xlsim.physics.battery.battery_second`. No equation of
the model is written here: :mod:`xlsim.runs.jit` compiles this loop with numba together with
the functions it calls, each as it stands (their ``np.where`` and ``np.asarray`` are scalar
there, :func:`xlsim.runs.jit._numpy_for_scalars`). What is left to numpy, once per cycle for
all variants: the evaluation speeds and accelerations (:func:`~xlsim.physics.road_load.
evaluation_speed_mps`, :func:`~xlsim.physics.road_load.acceleration_mps2`, MODEL.md 0), the summary
and the 0-60 run. The sums along time are the loop's own (in the order of the seconds; dQ
compensated, see :func:`run_variants`), within 1e-12 relative of numpy's pairwise sums.

Covered: one gear, flat or graded cycles, both step rules, the paper's or the coast-down road
load, any motor and generator maps (calibrated ones included; maps on other axes are looked up
on their own axes), charge depleting and charge sustaining (the mode changes the summary only).
Not covered (the callers use the numpy per-second path there, with the compiled battery):
gearboxes (the shift strategy :func:`xlsim.runs.simulate.choose_gears` compares gears across a
second's arrays) and the ICV.

Four things make it fast without changing a number (tests/test_fused.py):

* variants sharing the tire radius and ratio share the speed side of each second
  (:func:`machine_speed`: tire and machine speed, the speed cells, the max-torque curves), and
  those sharing SF_max, a and b share SF: looked up once per second for all of them
  (:func:`run_variants`), bit for bit what each would get alone;
* maps on one speed axis get the loop compiled with :func:`machine_speed_one_axis` (one
  lookup for the four axes, chosen when numba compiles, :func:`loop_for`), others with
  :func:`machine_speed` (each axis on its own);
* a single run (:func:`xlsim.runs.simulate.simulate` with the compiled path) takes its
  summary from the loop's totals (:func:`summary_run`, which also answers the checks of
  MODEL.md 10 that the table would) and makes the per-second table when it is first read
  (:class:`LazyColumns`, by :func:`single_run`);
* that single run has a loop of its own, :func:`run_one`: the same seconds
  (:func:`variant_second`) with its state in local variables, not in the interleaved arrays
  of :func:`run_interleaved` (the batch's); both loops are compiled without numba's reference
  counting (``no_nrt``, :func:`xlsim.runs.jit.compiled`).

The results equal the numpy path to rounding (tests/test_fused.py asks 1e-12 relative; most
values are bit-for-bit: the same operations in the same order on the same floats).
"""

from __future__ import annotations

import numpy as np

from ..core.kept import MISSING, KeptByIdentity
from ..core.params import Parameters
from ..physics import driveline, motor, regen, road_load
from . import jit as _jit
from ..physics.battery import (BatteryTrace, battery_power_W, battery_second,
                               charging_drops_V)
from ..physics.maps import (bilinear_value, cell_of, interpolate_cell, lerp, rpm_from_rad_per_s,
                            shares_axis, unchangeable)

PARAMS = ("mass_kg", "rolling_resistance_used", "air_density_kg_per_m3", "drag_area_m2",
          "spin_loss_used_N_per_mps", "rotational_inertia_factor", "tire_radius_m", "ratio",
          "efficiency", "motor_torque_scale", "regen_max_fraction", "regen_a", "regen_b",
          "aux_power_W", "battery_voltage_V", "battery_capacity_Ah", "soc_initial", "soc_min")
"""The per-variant values of the loop, in the order of a row of its parameter matrix (``ratio``
R_D R_G and ``efficiency`` eta_D eta_G: :func:`xlsim.physics.driveline.overall_ratio` and
``overall_efficiency``; the rest the parameter set's attributes of these names)."""

TRACE = ("F_R_N", "F_D_N", "F_S_N", "F_A_N", "F_T_N", "P_T_W", "T_T_Nm", "Omega_T_rad_per_s",
         "Omega_B_rad_per_s", "n_B_rpm", "T_B_Nm", "T_max_Nm", "over_capability", "eta_m",
         "ED_m_W", "SF", "T_max_gen_Nm", "T_reg_Nm", "eta_gen", "E_regen_W", "P_W", "SOC",
         "Q_Ah", "dV_V", "V_V", "A_A", "dQ_Ah", "SOC_end", "recharge", "SOC_next")
"""The per-second columns a traced run writes (rows of ``trace_out``), named as in
:data:`xlsim.core.result.PER_SECOND`."""

# where the loops find the values they count and sum in a second's columns (variant_second's
# order, TRACE's): compile-time constants to the compiled loops
(_OVER, _P_T, _ED_M, _E_REGEN, _POWER, _DQ, _RECHARGE, _SOC_NEXT) = (
    TRACE.index(k) for k in ("over_capability", "P_T_W", "ED_m_W", "E_regen_W", "P_W", "dQ_Ah",
                             "recharge", "SOC_next"))

LAST = ("soc_end", "peak_power_W", "max_abs_power_W", "seconds_beyond_table", "soc_max",
        "seconds_not_clean", "drop_end_V")
"""Per variant, the columns of ``last_out``: SOC at the end of the cycle, the largest P_i (W);
a single run's untraced checks only (``last_out`` (1, 7)): the largest |P_i| (W), the seconds
with |P_i| beyond the voltage-drop table's |P| axis, the largest SOC_{i+1}, 1 where a
value computed is not finite (or their sum overflows) or a terminal voltage is not positive,
else 0, and the over-potential dV(P_chg, SOC_end) of the final recharge (V, paper 2.5,
:func:`xlsim.physics.battery.stationary_charging_losses_kWh`: the caller puts the charging
power P_chg (W) there before the call)."""

SUMS = ("P_T_W", "ED_m_W", "E_regen_W", "dQ_Ah")
"""The per-second values an untraced run sums along time (rows of ``sums_out``)."""

INTERLEAVE = 16
"""Variants :func:`run_variants` advances together, second by second (their recursions are
independent, so the CPU overlaps them; :data:`xlsim.physics.battery.INTERLEAVE`, 8, is the
compiled battery's): 16 measured 1.5 % faster than 8 on 10,000 x UDDS with the loop's seconds
in :func:`variant_second` (the same numbers: the same operations per variant)."""

_NO_TRACE = np.empty((len(TRACE), 0))  # ``trace_out`` of an untraced run
_NO_SUMS = np.empty((len(SUMS), 0))  # ``sums_out`` of a traced run


def machine_speed(v, radius, ratio, m_speed, m_curve_speed, m_curve, g_speed, g_curve_speed,
                  g_curve, per_unit):
    """The speed side of one second (one variant, floats): 2.1's tire speed Omega_T (rad/s),
    2.2's machine speed Omega_B (rad/s) and n_B (rpm), and 2.3-2.4's lookups at n_B: the motor
    map's speed cell (j, f), the motor's max-torque curve at unit scale (N m), the generator
    map's speed cell and its curve at unit scale (k times each is T_max and T_max,gen, as
    :func:`xlsim.physics.maps.linear`). Arguments as :func:`run_variants`'s. None of it depends
    on the forces, so variants sharing r and R share it (:func:`run_variants` then looks it up
    once per second for all of them)."""
    w_t = road_load.wheel_speed_rad_per_s(v, radius)
    w_b = driveline.machine_speed_rad_per_s(w_t, ratio)
    n_b = rpm_from_rad_per_s(w_b)
    # each axis looked up on its own (where all are the same points the loop is compiled with
    # machine_speed_one_axis instead: choosing lookups by a flag every second made the compiled
    # loop 2.5x slower)
    cell = cell_of(m_speed, n_b, per_unit[0])
    curve = cell_of(m_curve_speed, n_b, per_unit[1])
    curve_m = lerp(m_curve[curve[0]], m_curve[curve[0] + 1], curve[1])
    gcell = cell_of(g_speed, n_b, per_unit[2])
    gcurve = cell_of(g_curve_speed, n_b, per_unit[3])
    curve_g = lerp(g_curve[gcurve[0]], g_curve[gcurve[0] + 1], gcurve[1])
    return w_t, w_b, n_b, cell[0], cell[1], curve_m, gcell[0], gcell[1], curve_g


def machine_speed_one_axis(v, radius, ratio, m_speed, m_curve_speed, m_curve, g_speed,
                           g_curve_speed, g_curve, per_unit):
    """:func:`machine_speed` where the motor's curve, the generator's map and its curve are on
    the motor map's speed axis (the same points: :func:`xlsim.physics.maps.shares_axis`): one
    lookup serves all four, the same cells (:meth:`~xlsim.physics.maps.MachineMap.curve_cell`)."""
    w_t = road_load.wheel_speed_rad_per_s(v, radius)
    w_b = driveline.machine_speed_rad_per_s(w_t, ratio)
    n_b = rpm_from_rad_per_s(w_b)
    j, f = cell_of(m_speed, n_b, per_unit[0])
    return (w_t, w_b, n_b, j, f, lerp(m_curve[j], m_curve[j + 1], f), j, f,
            lerp(g_curve[j], g_curve[j + 1], f))


_speed_side = machine_speed
"""The speed side of a second in :func:`run_variants`: :func:`machine_speed`, or in the loop
compiled for maps on one speed axis :func:`machine_speed_one_axis` (:func:`loop_for`)."""


def _alike(prm, c):
    """Every row of ``prm`` has the same value in column ``c`` (compared as floats: a NaN is
    like nothing)."""
    x = prm[0, c]
    for r in range(1, prm.shape[0]):
        if prm[r, c] != x:
            return False
    return x == x


def variant_second(i, speed_mps, accel_mps2, grade_rad, row, q, side, sf_given, sf_pre, full,
                   m_torque, m_eff, g_torque, g_eff, max_speed_rpm, b_power, b_soc, b_drop,
                   per_unit):
    """Paper 2.1-2.5 of one variant in second i, floats, by the physics functions: what
    :func:`run_variants` and :func:`run_one` repeat for each variant and second.

    ``row``: the variant's values in the order of :data:`PARAMS` (:func:`_row`); ``q``: Q_i (Ah,
    the charge at the start of the second); ``side``: the second's speed side
    (:func:`machine_speed`'s tuple); ``sf_pre``: SF where ``sf_given`` (looked up once for all
    variants sharing it). Untraced (``full`` False), SF is computed only where braking and
    each efficiency only where its electricity uses it (1.0 elsewhere, which gives those the
    same zeros; :func:`summary_run` says why the checks hold all the same). The other arguments
    as :func:`run_variants`'s. Returns ``(values, Q_{i+1})``: ``values`` the second's columns
    in the order of :data:`TRACE`, floats (the two flags 1.0 or 0.0)."""
    (mass, f_r, rho, cda, c_spin, k_rot, radius, ratio, eff, k, sf_max, reg_a, reg_b, aux,
     v_nom, cap, soc0, soc_min) = row
    w_t, w_b, n_b, j, fj, curve_m, gj, fg, curve_g = side
    v = speed_mps[i]
    # 2.1 tire patch
    if grade_rad is None:
        f_roll = road_load.rolling_resistance_force_N(mass, f_r, v)
    else:
        f_roll = road_load.rolling_resistance_force_N(mass, f_r, v, grade_rad[i])
    f_drag = road_load.aerodynamic_drag_force_N(rho, cda, v)
    f_spin = road_load.spin_loss_force_N(c_spin, v)
    f_acc = road_load.inertial_force_N(mass, k_rot, accel_mps2[i])
    f_t = road_load.tractive_force_N(f_roll, f_drag, f_acc, f_spin)
    p_t = road_load.traction_power_W(f_t, v)
    t_t = road_load.wheel_torque_Nm(f_t, radius)
    # 2.2 driveline
    t_b = driveline.machine_torque_Nm(t_t, ratio, eff)
    # 2.3 motor
    t_max = k * curve_m  # linear() at n_B
    over = motor.over_capability(t_b, t_max, n_b, max_speed_rpm)
    # 2.4 regeneration
    sf = 0.0  # untraced, only where braking (T_reg is 0 elsewhere whatever SF is)
    if sf_given:
        sf = sf_pre
    elif full or t_b < 0:
        sf = regen.speed_factor(v, sf_max, reg_a, reg_b)
    t_max_gen = k * curve_g
    t_reg = regen.regen_torque_Nm(t_b, sf, t_max_gen)
    # the efficiencies: untraced, only where ED_m or E_regen uses them
    eta_m = 1.0
    if full or t_b > 0:
        ti, tf = cell_of(m_torque, np.maximum(t_b, 0.0) / k, per_unit[6])
        eta_m = interpolate_cell(m_eff[ti, j], m_eff[ti, j + 1], m_eff[ti + 1, j],
                                 m_eff[ti + 1, j + 1], tf, fj)
    eta_gen = 1.0
    if full or t_reg > 0:
        ti, tf = cell_of(g_torque, t_reg / k, per_unit[7])
        eta_gen = interpolate_cell(g_eff[ti, gj], g_eff[ti, gj + 1], g_eff[ti + 1, gj],
                                   g_eff[ti + 1, gj + 1], tf, fg)
    ed_m = motor.motor_power_W(w_b, t_b, eta_m)
    e_regen = regen.regen_power_W(w_b, t_reg, eta_gen)
    # 2.5 battery
    power = battery_power_W(ed_m, e_regen, aux)
    soc, dv, volt, current, dq, soc_end, recharged, q_next = battery_second(
        power, q, cap, v_nom, soc_min, soc0 * cap, b_power, b_soc, b_drop, per_unit[4],
        per_unit[5])
    last = soc0 if recharged else soc_end
    return ((f_roll, f_drag, f_spin, f_acc, f_t, p_t, t_t, w_t, w_b, n_b, t_b, t_max,
             1.0 if over else 0.0, eta_m, ed_m, sf, t_max_gen, t_reg, eta_gen, e_regen, power,
             soc, q, dv, volt, current, dq, soc_end, 1.0 if recharged else 0.0, last), q_next)


def _row(prm, r):
    """Row ``r`` of the parameter matrix as a tuple of floats (no row view ``prm[r]``: a view
    costs a reference count each time)."""
    return (prm[r, 0], prm[r, 1], prm[r, 2], prm[r, 3], prm[r, 4], prm[r, 5], prm[r, 6],
            prm[r, 7], prm[r, 8], prm[r, 9], prm[r, 10], prm[r, 11], prm[r, 12], prm[r, 13],
            prm[r, 14], prm[r, 15], prm[r, 16], prm[r, 17])


def _add_exactly(total, compensation, x):
    """``total + x`` and the compensation plus its rounding error (Knuth's two-sum, an
    error-free transformation: the new total plus the error is exactly ``total + x``)."""
    s = total + x
    bb = s - total
    return s, compensation + ((total - (s - bb)) + (x - bb))


SEEN_START = (-np.inf, 0.0, -np.inf, np.inf, 0.0)
"""What an untraced single run has seen before its first second (:func:`_seen`)."""


def _seen(seen, values, speed_mps, accel_mps2, grade_rad, i, p_edge):
    """The running checks of an untraced single run after second i (``values`` its columns,
    :func:`variant_second`): the largest |P_i| (W), the seconds with |P_i| beyond ``p_edge``
    (the voltage-drop table's last |P|), the largest SOC_{i+1}, the smallest V_i, and the sum
    of every value computed (not finite if one is not, or if the finite ones overflow: then the
    traced run decides). Starts from :data:`SEEN_START`."""
    (f_roll, f_drag, f_spin, f_acc, f_t, p_t, t_t, w_t, w_b, n_b, t_b, t_max, _, _, ed_m, _,
     t_max_gen, t_reg, _, e_regen, power, soc, q, dv, volt, current, dq, soc_end, _,
     last) = values
    p_abs = abs(power)
    every = seen[4] + ((((speed_mps[i] + accel_mps2[i]) + (f_roll + f_drag))
                        + ((f_spin + f_acc) + (f_t + p_t)))
                       + (((t_t + w_t) + (w_b + n_b)) + ((t_b + t_max) + (ed_m + t_max_gen))))
    every += ((((t_reg + e_regen) + (power + soc)) + ((q + dv) + (current + dq)))
              + (soc_end + last))
    if grade_rad is not None:
        every += grade_rad[i]
    return (max(seen[0], p_abs), seen[1] + 1.0 if p_abs > p_edge else seen[1],
            max(seen[2], last), min(seen[3], volt), every)


def _put(r, counts_out, last_out, sums_out, over, recharges, last, peak, seen, stats, sums,
         summed, n_seconds, b_power, b_soc, b_drop, per_unit):
    """Writes variant r's results (see :func:`run_variants`): the counts, the last SOC and the
    peak P_i; where ``stats`` the checks of :func:`_seen` (``seen``) and dV(P_chg, SOC_end);
    where ``summed`` the four sums along time (``sums``: P_T, ED_m, E_regen and dQ, and dQ's
    compensation, added unless it is not finite)."""
    counts_out[r, 0] = over
    counts_out[r, 1] = recharges
    last_out[r, 0] = last
    last_out[r, 1] = peak
    if stats:
        for c in range(3):
            last_out[r, 2 + c] = seen[c]
        total = seen[4]
        clean = total - total == 0.0 and (n_seconds == 0 or seen[3] > 0)
        last_out[r, 5] = 0.0 if clean else 1.0
        # VoltageDropTable.drop_at(P_chg, SOC_end): the same lookup, compiled
        last_out[r, 6] = bilinear_value(b_power, b_soc, b_drop, abs(last_out[r, 6]), last,
                                        per_unit[4], per_unit[5])
    if summed:
        for c in range(3):
            sums_out[c, r] = sums[c]
        e = sums[4]
        sums_out[3, r] = sums[3] + e if e - e == 0.0 else sums[3]


def run_variants(prm, speed_mps, accel_mps2, grade_rad, m_torque, m_speed, m_eff, m_curve_speed,
                 m_curve, g_torque, g_speed, g_eff, g_curve_speed, g_curve, max_speed_rpm,
                 b_power, b_soc, b_drop, per_unit, sums_out, counts_out, last_out,
                 trace_out):
    """Paper 2.1-2.5 of every variant (rows of ``prm``, (n, len(:data:`PARAMS`))) on one cycle.

    ``speed_mps`` (N,): the evaluation speeds v_s,i (m/s); ``accel_mps2`` (N,): a_i (m/s2);
    ``grade_rad`` (N,) or None (flat). Motor map: torque axis (N m), speed axis (rpm), efficiency
    table, max-torque curve (rpm, N m); the generator's likewise; ``max_speed_rpm`` the motor's
    speed limit (each axis looked up on its own by :func:`machine_speed`, or once for all four
    by :func:`machine_speed_one_axis` in the loop compiled for maps on one speed axis).
    Voltage-drop table: |P| axis (W), SOC axis, values (V). ``per_unit`` (8,): the cells per unit
    of the motor's speed and curve axes, the generator's, the table's |P| and SOC axes, and the
    two torque axes (:func:`xlsim.physics.maps.cell_of`).

    Writes, per variant r: ``counts_out[r]`` = (seconds over capability, recharges, traced
    seconds with a value that is not finite; the caller sets the last to 0),
    ``last_out[r]`` = (SOC at the end of the cycle, largest P_i in W: the peak discharge when
    positive; an untraced single run with the checks of :data:`LAST` after them is
    :func:`run_one`); ``sums_out[:, r]`` (len(:data:`SUMS`), n) the sums along time of the per-second
    values when ``trace_out`` is (len(:data:`TRACE`), 0), else ``trace_out[:, i]`` every column
    of second i (one variant). The sums are added in the order of the seconds, in the loop (no
    per-second array is written): P_T, ED_m and E_regen are never negative, so their rounding
    error is at most N eps relative (1.5e-13 for UDDS); dQ, of either sign, is summed with an
    error-free transformation (:func:`_add_exactly`, the compensation added at the end unless
    it is not finite), so all four are within 1e-12 relative of numpy's pairwise sums.
    :data:`INTERLEAVE` variants advance together, second by second
    (their recursions are independent, so the CPU overlaps them; the same operations per
    variant, so the same numbers as one after the other). Each second of each variant is
    :func:`variant_second`; an untraced single run is :func:`run_one` (the same seconds, its
    state in local variables, and the single run's checks).

    What depends on the speed only is looked up once per second for all variants when they
    share it (untraced, more than one variant): :func:`machine_speed` where every row has the
    same tire radius and ratio, SF (:func:`xlsim.physics.regen.speed_factor`) where every row
    has the same SF_max, a and b; the same functions on the same floats, so the same numbers.
    """
    n = prm.shape[0]
    N = speed_mps.shape[0]
    full = trace_out.shape[1] > 0
    # the speed side of each second, once for all variants where they share it
    speed_alike = not full and n > 1 and _alike(prm, 6) and _alike(prm, 7)
    sf_alike = not full and n > 1 and _alike(prm, 10) and _alike(prm, 11) and _alike(prm, 12)
    n_pre = N if speed_alike else 0
    n_sf = N if sf_alike else 0
    B = INTERLEAVE
    run_interleaved(prm, speed_mps, accel_mps2, grade_rad, m_torque, m_speed, m_eff,
                    m_curve_speed, m_curve, g_torque, g_speed, g_eff, g_curve_speed, g_curve,
                    max_speed_rpm, b_power, b_soc, b_drop, per_unit, sums_out, counts_out,
                    last_out, trace_out, np.empty((n_pre, 7)),
                    np.empty((n_pre, 2), dtype=np.int64), np.empty(n_sf), np.empty(B),
                    np.empty(B, dtype=np.int64), np.empty(B, dtype=np.int64), np.empty(B),
                    np.empty(B), np.empty((5, B)))


def run_interleaved(prm, speed_mps, accel_mps2, grade_rad, m_torque, m_speed, m_eff,
                    m_curve_speed, m_curve, g_torque, g_speed, g_eff, g_curve_speed, g_curve,
                    max_speed_rpm, b_power, b_soc, b_drop, per_unit, sums_out, counts_out,
                    last_out, trace_out, pre, pre_cell, pre_sf, qs, over_counts,
                    recharge_counts, lasts, peaks, acc):
    """The loop of :func:`run_variants`, which gives it its work arrays: ``pre`` (N, 7) and
    ``pre_cell`` (N, 2), the speed side of each second where the variants share it (else
    (0, 7) and (0, 2)), ``pre_sf`` (N,) their SF (else (0,)), and the interleaved variants'
    state, each (:data:`INTERLEAVE`,): Q_i, the seconds over
    capability, the recharges, the last SOC, the peak P_i, and (5, INTERLEAVE) the sums (those
    of :data:`SUMS`, then dQ's compensation). Compiled without
    numba's reference counting (``no_nrt``, see :func:`xlsim.runs.jit.compiled`): it makes no
    array, and the arrays it hands to :func:`variant_second` are borrowed for the call."""
    n = prm.shape[0]
    N = speed_mps.shape[0]
    full = trace_out.shape[1] > 0
    speed_alike = pre.shape[0] > 0
    sf_alike = pre_sf.shape[0] > 0
    for i in range(pre.shape[0]):
        w_t, w_b, n_b, j, fj, curve_m, gj, fg, curve_g = _speed_side(
            speed_mps[i], prm[0, 6], prm[0, 7], m_speed, m_curve_speed, m_curve, g_speed,
            g_curve_speed, g_curve, per_unit)
        pre[i, 0], pre[i, 1], pre[i, 2], pre[i, 3] = w_t, w_b, n_b, fj
        pre[i, 4], pre[i, 5], pre[i, 6] = curve_m, fg, curve_g
        pre_cell[i, 0], pre_cell[i, 1] = j, gj
    for i in range(pre_sf.shape[0]):
        pre_sf[i] = regen.speed_factor(speed_mps[i], prm[0, 10], prm[0, 11], prm[0, 12])
    B = INTERLEAVE  # (qs.shape[0]; a constant to the compiler)
    for r0 in range(0, n, B):
        nb = min(B, n - r0)
        for kk in range(nb):
            qs[kk] = prm[r0 + kk, 16] * prm[r0 + kk, 15]  # SOC_0 Q_0
            over_counts[kk] = 0
            recharge_counts[kk] = 0
            lasts[kk] = np.nan
            peaks[kk] = -np.inf
            for c in range(5):
                acc[c, kk] = 0.0
        for i in range(N):
            for kk in range(nb):
                r = r0 + kk
                row = _row(prm, r)
                if speed_alike:
                    side = (pre[i, 0], pre[i, 1], pre[i, 2], pre_cell[i, 0], pre[i, 3],
                            pre[i, 4], pre_cell[i, 1], pre[i, 5], pre[i, 6])
                else:
                    side = _speed_side(speed_mps[i], row[6], row[7], m_speed,
                                       m_curve_speed, m_curve, g_speed, g_curve_speed, g_curve,
                                       per_unit)
                values, q_next = variant_second(
                    i, speed_mps, accel_mps2, grade_rad, row, qs[kk], side, sf_alike,
                    pre_sf[i] if sf_alike else 0.0, full, m_torque, m_eff, g_torque, g_eff,
                    max_speed_rpm, b_power, b_soc, b_drop, per_unit)
                if values[_OVER] != 0.0:
                    over_counts[kk] += 1
                if values[_RECHARGE] != 0.0:
                    recharge_counts[kk] += 1
                lasts[kk] = values[_SOC_NEXT]
                peaks[kk] = max(peaks[kk], values[_POWER])
                if full:
                    finite = ((speed_mps[i] - speed_mps[i] == 0.0)
                              & (accel_mps2[i] - accel_mps2[i] == 0.0))
                    for c, x in enumerate(values):
                        trace_out[c, i] = x
                        finite &= x - x == 0.0  # False for inf and NaN (no branch)
                    if not finite:
                        counts_out[r, 2] += 1
                else:
                    acc[0, kk] += values[_P_T]
                    acc[1, kk] += values[_ED_M]
                    acc[2, kk] += values[_E_REGEN]
                    acc[3, kk], acc[4, kk] = _add_exactly(acc[3, kk], acc[4, kk], values[_DQ])
                qs[kk] = q_next
        for kk in range(nb):
            _put(r0 + kk, counts_out, last_out, sums_out, over_counts[kk], recharge_counts[kk],
                 lasts[kk], peaks[kk], SEEN_START, False,
                 (acc[0, kk], acc[1, kk], acc[2, kk], acc[3, kk], acc[4, kk]), not full, N,
                 b_power, b_soc, b_drop, per_unit)


def run_one(prm, speed_mps, accel_mps2, grade_rad, m_torque, m_speed, m_eff, m_curve_speed,
            m_curve, g_torque, g_speed, g_eff, g_curve_speed, g_curve, max_speed_rpm, b_power,
            b_soc, b_drop, per_unit, sums_out, counts_out, last_out, trace_out):
    """:func:`run_variants` of one variant (``prm`` (1, len(:data:`PARAMS`))), untraced, with
    the checks of a single run (``last_out`` (1, len(:data:`LAST`)); ``trace_out`` is not
    written): :func:`summary_run`'s loop. The same seconds (:func:`variant_second`), sums
    (:func:`_add_exactly`) and checks (:func:`_seen`), so the same numbers, bit for bit; its
    state (Q_i, the sums, the counts, the checks) in local variables instead of
    :func:`run_variants`'s interleaved arrays, which the compiler keeps in registers (about 8 %
    of the loop's time on UDDS)."""
    N = speed_mps.shape[0]
    row = _row(prm, 0)
    radius, ratio = row[6], row[7]
    q = row[16] * row[15]  # SOC_0 Q_0
    over = recharges = 0
    last, peak = np.nan, -np.inf
    p_t = ed_m = e_regen = dq = dq_error = 0.0
    seen = SEEN_START
    p_edge = b_power[b_power.shape[0] - 1]
    for i in range(N):
        side = _speed_side(speed_mps[i], radius, ratio, m_speed, m_curve_speed, m_curve,
                           g_speed, g_curve_speed, g_curve, per_unit)
        values, q = variant_second(i, speed_mps, accel_mps2, grade_rad, row, q, side, False,
                                   0.0, False, m_torque, m_eff, g_torque, g_eff, max_speed_rpm,
                                   b_power, b_soc, b_drop, per_unit)
        over += values[_OVER] != 0.0
        recharges += values[_RECHARGE] != 0.0
        last = values[_SOC_NEXT]
        peak = max(peak, values[_POWER])
        p_t += values[_P_T]
        ed_m += values[_ED_M]
        e_regen += values[_E_REGEN]
        dq, dq_error = _add_exactly(dq, dq_error, values[_DQ])
        seen = _seen(seen, values, speed_mps, accel_mps2, grade_rad, i, p_edge)
    _put(0, counts_out, last_out, sums_out, over, recharges, last, peak, seen, True,
         (p_t, ed_m, e_regen, dq, dq_error), True, N, b_power, b_soc, b_drop, per_unit)


# ------------------------------------------------------------------------------------------------
# calling the compiled loop
# ------------------------------------------------------------------------------------------------

def covers(params) -> bool:
    """The loop computes this parameter set (one gear; a BEV's parameters)."""
    return getattr(params, "n_gears", 2) == 1


# the three tables of a VehicleData -> (the loop's table arguments, both efficiency maps finite,
# the maps on one speed axis); cleared above 16
_TABLES = KeptByIdentity(17)


def _tables(data) -> tuple:
    """The loop's table arguments of a :class:`xlsim.runs.simulate.VehicleData` (cached by the
    identity of its three tables: the batch makes a VehicleData per chunk)."""
    return _table_facts(data)[0]


def _table_facts(data) -> tuple:
    """``(`` :func:`_tables` ``, both efficiency maps finite, the maps on one speed axis)`` of a
    :class:`xlsim.runs.simulate.VehicleData`, kept by the identity of its three tables."""
    m, g, b = data.motor, data.generator, data.battery
    facts = _TABLES.get_tuple((m, g, b))
    if facts is not MISSING:
        return facts
    ro = _jit.readonly
    args = (ro(m.torque_Nm), ro(m.speed_rpm), ro(m.efficiency), ro(m.max_torque_speed_rpm),
            ro(m.max_torque_Nm), ro(g.torque_Nm), ro(g.speed_rpm), ro(g.efficiency),
            ro(g.max_torque_speed_rpm), ro(g.max_torque_Nm), float(m.max_speed_rpm),
            ro(b.power_W), ro(b.soc), ro(b.voltage_drop_V),
            ro([_per_unit(x) for x in (m.speed_rpm, m.max_torque_speed_rpm, g.speed_rpm,
                                       g.max_torque_speed_rpm, b.power_W, b.soc, m.torque_Nm,
                                       g.torque_Nm)]))
    finite = bool(np.isfinite(m.efficiency).all() and np.isfinite(g.efficiency).all())
    one_axis = (shares_axis(m.max_torque_speed_rpm, m.speed_rpm)
                and shares_axis(g.speed_rpm, m.speed_rpm)
                and shares_axis(g.max_torque_speed_rpm, g.speed_rpm))
    facts = (args, finite, one_axis)
    if all(unchangeable(x) for t in (m, g) for x in (t.torque_Nm, t.speed_rpm, t.efficiency,
                                                      t.max_torque_speed_rpm, t.max_torque_Nm)) \
            and all(unchangeable(x) for x in (b.power_W, b.soc, b.voltage_drop_V)):
        _TABLES.keep_tuple(facts, (m, g, b))  # maps and table that cannot change (else made anew)
    return facts


def _per_unit(axis) -> float:
    """(n - 1) / (x_{n-1} - x_0): :func:`xlsim.physics.maps.cell_of`'s ``cells_per_unit``."""
    a = np.asarray(axis, dtype=float)
    return (a.size - 1) / (a[-1] - a[0])


def parameter_matrix(params, n: int) -> np.ndarray:
    """The rows (n, len(:data:`PARAMS`)) of a parameter set whose values are floats or (n,) or
    (n, 1) columns (a batch's :class:`xlsim.runs.batch._Variants`)."""
    p = params
    values = []
    for name in PARAMS:
        if name == "ratio":
            values.append(driveline.overall_ratio(p.differential_ratio, p.transmission_ratio))
        elif name == "efficiency":
            values.append(driveline.overall_efficiency(p.differential_efficiency,
                                                       p.transmission_efficiency))
        else:
            values.append(getattr(p, name))
    if all(isinstance(x, (float, int)) for x in values) or all(np.ndim(x) == 0 for x in values):
        row = np.array([values], dtype=float)  # one run, or rows alike in every value
        return row if n == 1 else np.repeat(row, n, axis=0)
    out = np.empty((n, len(PARAMS)))
    for c, x in enumerate(values):
        out[:, c] = np.reshape(x, -1) if np.ndim(x) else x
    return out


def loop_for(data=None, loop=None):
    """The compiled :func:`run_variants` (numba, ``cache=True``; ``loop``: the loop to compile
    instead, :func:`run_one`, which takes the same arguments) for the tables of ``data`` (a
    :class:`xlsim.runs.simulate.VehicleData`; None: any tables), or None without numba. Maps on
    one speed axis get the loop compiled with :func:`machine_speed_one_axis`."""
    loop = run_variants if loop is None else loop
    if data is not None and _table_facts(data)[2]:  # the maps on one speed axis (kept)
        return _jit.compiled(loop, (("_speed_side", machine_speed_one_axis),))
    return _jit.compiled(loop)


# The last parameter sets' rows and cycles' speeds of summary_run: the rule of
# xlsim.core.kept.KeptByIdentity inlined by hand (identity, not equality; kept only for a frozen
# Parameters and read-only arrays; cleared above 32), for two reasons: one store holds four kinds
# of value under tagged keys (a row, charging drops, a cycle's speeds under a step rule, a whole
# call), which _single_call's membership tests read together; and the call's lookup, six
# identities, is the compiled single run's hot path (inline ~0.35 us, get_tuple ~0.75 us).
_SINGLE: dict = {}


def _single_row(params) -> np.ndarray:
    """:func:`parameter_matrix` of one run, read-only, kept for the same (frozen)
    :class:`~xlsim.core.params.Parameters` object (several cycles, both modes, a benchmark)."""
    key = ("row", id(params))
    hit = _SINGLE.get(key)
    if hit is not None and hit[0] is params:
        return hit[1]
    row = _jit.readonly(parameter_matrix(params, 1))
    if isinstance(params, Parameters):
        if len(_SINGLE) > 32:
            _SINGLE.clear()
        _SINGLE[key] = (params, row)
    return row


def kept_charging_drops_V(params, table):
    """:func:`xlsim.physics.battery.charging_drops_V` of one run's parameter set and battery
    table (V), kept for the same frozen :class:`~xlsim.core.params.Parameters` and table objects
    whose arrays cannot change (:func:`~xlsim.physics.maps.unchangeable`): they do not depend
    on the cycle, so several cycles and both modes share them. Used by both single-run paths."""
    key = ("drops", id(params), id(table))
    hit = _SINGLE.get(key)
    if hit is not None and hit[0] is params and hit[1] is table:
        return hit[2]
    drops = charging_drops_V(table, params.charging_power_W, params.soc_initial, params.soc_min)
    if isinstance(params, Parameters) and all(
            unchangeable(x) for x in (table.power_W, table.soc, table.voltage_drop_V)):
        if len(_SINGLE) > 32:
            _SINGLE.clear()
        _SINGLE[key] = (params, table, drops)
    return drops


def _single_cycle(params, speed_mps):
    """The evaluation speeds (read-only), accelerations (read-only) and the length L_DC (km) of
    a cycle's speeds for one run (MODEL.md 0), kept for the same read-only speed array and step
    rule (a :class:`~xlsim.core.cycles.Cycle`'s)."""
    rule = getattr(params, "step_rule", "paper")
    key = ("cycle", id(speed_mps), rule)
    hit = _SINGLE.get(key)
    if hit is not None and hit[0] is speed_mps:
        return hit[1]
    _, v_s, a, _ = _cycle(params, speed_mps, None)
    out = (_jit.readonly(v_s), _jit.readonly(a), float(road_load.cycle_distance_km(v_s)))
    if isinstance(speed_mps, np.ndarray) and unchangeable(speed_mps):
        if len(_SINGLE) > 32:
            _SINGLE.clear()
        _SINGLE[key] = (speed_mps, out)
    return out


def _cycle(params, speed_mps, grade_rad):
    v = np.ascontiguousarray(speed_mps, dtype=float)
    v_s = road_load.evaluation_speed_mps(v, getattr(params, "step_rule", "paper"))
    a = road_load.acceleration_mps2(v)
    g = None if grade_rad is None else _jit.readonly(grade_rad)
    return v, v_s, a, g


def totals(params, n: int, speed_mps, grade_rad, data):
    """The sums of n variants on one cycle (the batch, :func:`xlsim.runs.batch.summaries`), or None
    where the loop does not cover them or numba is absent: a dict of (n,) arrays ``P_T_W``,
    ``ED_m_W``, ``E_regen_W``, ``dQ_Ah`` (sums along time, by the loop), ``over`` (seconds over
    capability), ``recharges``, ``soc_end`` and ``peak_power_W`` (the largest P_i)."""
    loop = loop_for(data) if covers(params) else None
    if loop is None:
        return None
    _, v_s, a, g = _cycle(params, speed_mps, grade_rad)
    ro = _jit.readonly
    prm = ro(parameter_matrix(params, n))
    v_s, a, tables = ro(v_s), ro(a), _tables(data)
    totals = np.empty((len(SUMS), n))
    counts = np.zeros((n, 3), dtype=np.int64)
    last = np.empty((n, 2))
    loop(prm, v_s, a, g, *tables, totals, counts, last, _NO_TRACE)
    out = dict(zip(SUMS, totals))
    out.update(over=counts[:, 0], recharges=counts[:, 1], soc_end=last[:, 0],
               peak_power_W=last[:, 1])
    return out


def summary_run(params, speed_mps, grade_rad, data):
    """One run's totals without its per-second table (a single run on the compiled path: the
    table, :func:`single_run`, is made when it is asked for, :class:`LazyColumns`), or None
    where the loop does not cover the parameters, numba is absent, or a check of MODEL.md 10
    fails (a value that is not finite, a terminal voltage that is not positive: the caller then
    runs :func:`single_run`, whose table names the culprit as the numpy path does).

    A dict with the keys :func:`xlsim.runs.simulate.summarise_totals` takes (``distance_km``,
    the sums of :data:`SUMS`, ``recharges``, ``soc_end``, ``over``, ``max_abs_power_W``,
    ``seconds_beyond_table``, ``soc_max``), ``v_s_mps`` (the evaluation speeds) and
    ``charging_drops_V`` (:func:`xlsim.physics.battery.charging_drops_V`, kept for the
    parameter set, and dV(P_chg, SOC_end), looked up by the loop).

    Untraced, the loop computes SF only where braking and each efficiency only where its
    electricity uses it; those not computed are finite when the rest are (and the loop checks
    every value it computes): eta_m and eta_gen interpolate a finite map at a clamped cell of
    max(T_B, 0) / k and T_reg / k with T_B and T_reg finite and k > 0; SF = SF_max / (1 + a
    exp(-b (v_mph + 1))) with a, b >= 0 and v >= 0 lies in [0, SF_max]. Where a condition of
    these does not hold, None (the traced run decides).
    """
    call = _single_call(params, speed_mps, grade_rad, data)
    if call is None:
        return None
    loop, args, n_seconds, distance_km, drops = call
    sums = np.empty((len(SUMS), 1))
    counts = np.zeros((1, 3), dtype=np.int64)
    last = np.empty((1, len(LAST)))
    last[0, 6] = params.charging_power_W  # in: P_chg; out: dV(P_chg, SOC_end)
    loop(*args, sums, counts, last, _NO_TRACE)
    (soc_end, _, p_abs, beyond, soc_max, not_clean, drop_end), = last.tolist()
    if not_clean:
        return None
    (p_t,), (ed_m,), (e_regen,), (dq,) = sums.tolist()
    (over, recharges, _), = counts.tolist()
    return {"distance_km": distance_km, "P_T_W": p_t, "ED_m_W": ed_m, "E_regen_W": e_regen,
            "dQ_Ah": dq, "recharges": recharges, "soc_end": soc_end, "over": over,
            "max_abs_power_W": p_abs if n_seconds else 0.0, "seconds_beyond_table": int(beyond),
            "soc_max": soc_max if n_seconds else 0.0, "v_s_mps": args[1],
            "charging_drops_V": drops + (drop_end,)}


def _single_call(params, speed_mps, grade_rad, data):
    """What :func:`summary_run` passes to the loop, or None where it does not answer (see
    there): ``(loop, arguments before the outputs, N, L_DC in km, charging drops)``, kept for
    the same (frozen) parameter set, read-only cycle arrays and tables (several cycles, both
    modes, a benchmark: nothing of it depends on anything else)."""
    m, g, bt = data.motor, data.generator, data.battery
    key = ("call", id(params), id(speed_mps), id(grade_rad), id(m), id(g), id(bt))
    hit = _SINGLE.get(key)
    if hit is not None:
        was = hit[0]
        if (was[0] is params and was[1] is speed_mps and was[2] is grade_rad and was[3] is m
                and was[4] is g and was[5] is bt):
            return hit[1]
    p = params
    tables = _tables(data) if covers(p) else None
    loop = None if tables is None else loop_for(data, run_one)
    if loop is None:
        return None
    k, a, b, sf_max = p.motor_torque_scale, p.regen_a, p.regen_b, p.regen_max_fraction
    if not (0 < k < np.inf and 0 <= a < np.inf and 0 <= b < np.inf and abs(sf_max) < np.inf):
        return None
    if not _table_facts(data)[1]:  # both efficiency maps finite (kept)
        return None
    v_s, acc, distance_km = _single_cycle(p, speed_mps)
    grade = None if grade_rad is None else _jit.readonly(grade_rad)
    call = (loop, (_single_row(p), v_s, acc, grade, *tables), v_s.size, distance_km,
            kept_charging_drops_V(p, bt))
    # kept only where every input was kept above (the same objects, not only their ids: an id
    # is reused once its object dies) and the grade cannot change either
    seen = _SINGLE.get(("cycle", id(speed_mps), getattr(p, "step_rule", "paper")))
    drops = _SINGLE.get(("drops", id(p), id(bt)))
    if (seen is not None and seen[0] is speed_mps and drops is not None and drops[0] is p
            and drops[1] is bt and isinstance(p, Parameters) and (
                grade_rad is None or (isinstance(grade_rad, np.ndarray)
                                      and unchangeable(grade_rad)))):
        # kept: the compiled function for these arguments' types, called without numba's
        # dispatch (the types of ~23 arguments resolved on each call, about 1.3 us)
        outputs = (np.empty((len(SUMS), 1)), np.zeros((1, 3), dtype=np.int64),
                   np.empty((1, len(LAST))), _NO_TRACE)
        call = (_jit.entry_point(loop, call[1] + outputs),) + call[1:]
        if len(_SINGLE) > 32:
            _SINGLE.clear()
        _SINGLE[key] = ((params, speed_mps, grade_rad, m, g, bt), call)
    return call


class LazyColumns(dict):
    """A run's per-second columns (:data:`xlsim.core.result.PER_SECOND`), made on first use:
    a dict that fills itself from ``make()`` (a dict of the columns, e.g. :func:`single_run`'s)
    the first time it is read, iterated, measured or changed, so a run whose table nobody reads
    never makes it. Copies (``copy``, ``copy.copy``, pickling) are plain dicts."""

    __slots__ = ("_make",)

    def __init__(self, make):
        super().__init__()
        self._make = make

    def _fill(self):
        make = self._make
        if make is not None:  # (two threads at once both make it, the same columns)
            dict.update(self, make())
            self._make = None
        return self

    def __getitem__(self, key):
        return dict.__getitem__(self._fill(), key)

    def __iter__(self):
        return dict.__iter__(self._fill())

    def __len__(self):
        return dict.__len__(self._fill())

    def __contains__(self, key):
        return dict.__contains__(self._fill(), key)

    def __eq__(self, other):
        return dict.__eq__(self._fill(), other)

    def __ne__(self, other):
        return dict.__ne__(self._fill(), other)

    __hash__ = None

    def __repr__(self):
        return dict.__repr__(self._fill())

    def __reversed__(self):
        return dict.__reversed__(self._fill())

    def __setitem__(self, key, value):
        dict.__setitem__(self._fill(), key, value)

    def __delitem__(self, key):
        dict.__delitem__(self._fill(), key)

    def __or__(self, other):
        return dict(self._fill()) | other

    def __ror__(self, other):
        return other | dict(self._fill())

    def __ior__(self, other):
        dict.update(self._fill(), other)
        return self

    def __reduce__(self):
        return dict, (dict(self._fill()),)

    def keys(self):
        return dict.keys(self._fill())

    def values(self):
        return dict.values(self._fill())

    def items(self):
        return dict.items(self._fill())

    def get(self, key, default=None):
        return dict.get(self._fill(), key, default)

    def copy(self):
        return dict(self._fill())

    def pop(self, key, *default):
        return dict.pop(self._fill(), key, *default)

    def popitem(self):
        return dict.popitem(self._fill())

    def setdefault(self, key, default=None):
        return dict.setdefault(self._fill(), key, default)

    def update(self, *args, **kw):
        dict.update(self._fill(), *args, **kw)

    def clear(self):
        self._make = None
        dict.clear(self)


def single_run(params, speed_mps, grade_rad, data):
    """One run's per-second columns (in the order and under the names of
    :func:`xlsim.runs.simulate.per_second` followed by the battery's of
    :func:`xlsim.runs.simulate.simulate_modes`), its :class:`~xlsim.physics.battery.BatteryTrace`
    and whether every value of the columns is finite (found by the loop: MODEL.md 10's check
    then needs no second pass), or None where the loop does not cover the parameters or numba
    is absent."""
    loop = loop_for(data) if covers(params) else None
    if loop is None:
        return None
    v, v_s, a, g = _cycle(params, speed_mps, grade_rad)
    N = v.size
    trace = np.empty((len(TRACE), N))
    counts = np.zeros((1, 3), dtype=np.int64)
    last = np.empty((1, 2))
    loop(_jit.readonly(parameter_matrix(params, 1)), _jit.readonly(v_s), _jit.readonly(a), g,
         *_tables(data), _NO_SUMS, counts, last, trace)
    cols = {"t_s": np.arange(N, dtype=float), "v_mps": v, "v_s_mps": v_s,
            "grade_rad": np.zeros(N) if grade_rad is None else np.asarray(grade_rad, float),
            "a_mps2": a}
    rows = dict(zip(TRACE, trace))
    for key in TRACE[:20]:
        cols[key] = rows[key]
    cols["gear"] = np.ones(N)
    for key in TRACE[20:]:
        cols[key] = rows[key]
    battery = BatteryTrace(rows["SOC"], rows["Q_Ah"], rows["dV_V"], rows["V_V"], rows["A_A"],
                           rows["dQ_Ah"], rows["SOC_end"], rows["recharge"], rows["SOC_next"], 0)
    finite = counts[0, 2] == 0 and (grade_rad is None or bool(np.isfinite(grade_rad).all()))
    return cols, battery, finite


run_one.no_nrt = True
run_interleaved.no_nrt = True
