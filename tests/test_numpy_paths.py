"""The shortcuts of the numpy path (issue 13 speed) give the numbers of the plain lookups, and its
caches cannot be changed from the user's side."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from xlsim.core.cycles import Cycle, load_cycle
from xlsim.core.params import Parameters
from xlsim.physics import battery as bat
from xlsim.physics.maps import Axis, MachineMap, bilinear, cell_of, shares_axis
from xlsim.runs.simulate import acceleration_for, default_data, simulate

SRC = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "src")


def _points(axis, rng):
    a = np.asarray(axis, dtype=float)
    return np.concatenate([a, np.nextafter(a, -np.inf), np.nextafter(a, np.inf),
                           rng.uniform(a[0] - 1, a[-1] + 1, 2000), [np.nan, np.inf, -np.inf]])


@pytest.mark.parametrize("axis", [np.linspace(0, 8000, 33), np.linspace(0, 1, 11),
                                  [0, 5, 10, 20, 30, 40, 50, 100, 150, 200, 250.0],
                                  [-3.0, -1, 2, 2.5, 7], [0.0, 0.3, 0.31, 1.7, 2.0]])
def test_axis_cell_is_the_binary_search(axis):
    """Axis.cell (guess, corrections only where needed) = cell_of, the plain binary search
    (MATCH type 1, clamped), value by value: grid points, their neighbours, outside, NaN."""
    x = _points(axis, np.random.default_rng(3))
    i, f = Axis(axis).cell(x)
    want = [cell_of(np.asarray(axis, dtype=float), float(v)) for v in x]
    assert np.array_equal(i, [w[0] for w in want])
    assert np.array_equal(f, [w[1] for w in want], equal_nan=True)


def _drop(table, P, soc):
    """dV(|P|, SOC) as the battery recursion looks it up (MODEL.md 5): along the power axis at
    the two SOC grid points of the cell, then along SOC (drop_at interpolates in the other
    order: the same to rounding)."""
    ip, fp = Axis(table.power_W).cell(np.abs(P))
    j, fs = Axis(table.soc).cell(soc)
    T = table.voltage_drop_V
    z0 = T[ip, j] + fp * (T[ip + 1, j] - T[ip, j])
    z1 = T[ip, j + 1] + fp * (T[ip + 1, j + 1] - T[ip, j + 1])
    return z0 + fs * (z1 - z0)


def test_drop_lookup_rows_equal_the_bilinear_lookup():
    """The battery's per-row SOC cells (one or two per row, cached between passes) give the
    bilinear lookup exactly: rows within one cell, across a grid point, on grid points, at the
    axis' top (SOC 1), and after the rows move to other cells."""
    table = default_data().battery
    rng = np.random.default_rng(5)
    n, N = 6, 400
    P = rng.uniform(-60e3, 250e3, (n, N))
    lookup = bat._DropLookup(table, P)
    starts = np.array([0.95, 0.9, 0.85, 0.62, 1.0, 0.31])[:, None]
    for shift in (0.0, 0.004, 0.03, 0.1, 0.1):  # the last repeats the cells: the cached columns
        soc = np.clip(starts - shift - np.linspace(0, 0.04, N) * rng.uniform(0, 1, (n, 1)),
                      0, 1)
        soc[1, ::50] = 0.9 - shift  # exactly on a grid point (for shift 0)
        got = lookup.drop(soc)
        assert np.array_equal(got, _drop(table, P, soc)), shift
        assert np.allclose(got, table.drop_at(P, soc), rtol=1e-13, atol=0)
    assert lookup.rows is not None  # the per-row path was taken


@pytest.mark.parametrize("start", [0.9, 0.95, 0.55, 1.0, 0.3])
def test_one_row_drop_lookup_equals_the_bilinear_lookup(start):
    """One row (a single run: its SOC bounds and cells as floats): the bilinear lookup exactly,
    at SOC_0 everywhere, within one cell, across a grid point (two cells: one selection), on
    grid points, and again in the cells of the last call (the cached columns)."""
    table = default_data().battery
    rng = np.random.default_rng(11)
    N = 500
    P = rng.uniform(-60e3, 250e3, (1, N))
    lookup = bat._DropLookup(table, P)
    for shift in (0.0, 0.004, 0.03, 0.06, 0.06, 0.2):
        soc = np.clip(start - shift - np.linspace(0, 0.04, N)[None] * rng.uniform(0, 1), 0, 1)
        soc[0, ::50] = np.clip(start - shift, 0, 1)
        got = lookup.drop(soc)
        assert np.array_equal(got, _drop(table, P, soc)), shift


@pytest.mark.parametrize("capacity_Ah", [60.0, 3.0])
def test_one_variant_battery_equals_the_sequential_loop(capacity_Ah):
    """The fixed point of one variant (its float convergence test) gives the second-by-second
    loop's trace to rounding; when it does not converge (max_iterations=1) it is that loop's,
    exactly; with recharges (a 3 Ah pack) too."""
    data = default_data()
    p = Parameters(battery_capacity_Ah=capacity_Ah)
    r = simulate(p, load_cycle("udds"), data)
    args = (r.per_second["P_W"], data.battery, p.battery_voltage_V, p.battery_capacity_Ah,
            p.soc_initial, p.soc_min)
    seq = bat.simulate_battery_sequential(*args)
    fast = bat.simulate_battery(*args, compiled=False)
    fallback = bat.simulate_battery(*args, max_iterations=1, compiled=False)
    assert fast.iterations > 1 and fallback.iterations == 0
    assert fast.recharges == seq.recharges == fallback.recharges
    assert (seq.recharges > 0) == (capacity_Ah < 10)
    for key in ("soc", "charge_Ah", "voltage_drop_V", "voltage_V", "current_A", "dQ_Ah",
                "soc_end_of_second", "recharge", "soc_next"):
        want = getattr(seq, key)
        assert np.array_equal(getattr(fallback, key), want), key
        assert np.allclose(getattr(fast, key), want, rtol=1e-12, atol=0), key


def test_one_point_voltage_drop_is_the_array_lookup():
    """drop_at of one point (the charging losses of a single run: the scalar lookup) = the
    array lookup at that point, edges and outside the table included."""
    t = default_data().battery
    for power, soc in ((1e4, 0.55), (0.0, 0.9), (t.power_W[-1] * 2, 1.2), (3e3, -0.1),
                       (-2e4, 0.3), (7, 1)):
        want = bilinear(t.power_W, t.soc, t.voltage_drop_V, np.abs(np.array([power])),
                        np.array([soc]))[0]
        assert t.drop_at(power, soc) == want


def test_kept_cycle_constants_are_read_only_and_a_writable_cycle_is_not_kept(monkeypatch):
    """A bundled cycle's parameter-free columns (a_i, t_i, grade, gear) are kept and handed out
    read-only, like its speeds; a cycle built on writable arrays and changed between runs is
    computed afresh (no stale speeds, acceleration or top speed). The numpy path's (with
    XLSIM_JIT=1 in the environment too)."""
    monkeypatch.delenv("XLSIM_JIT", raising=False)
    r = simulate(Parameters(), load_cycle("udds"), default_data())
    ps = r.per_second
    for key in ("v_mps", "a_mps2", "t_s", "grade_rad", "gear"):
        with pytest.raises(ValueError):
            ps[key][0] = 1.0
    assert np.array_equal(ps["t_s"], np.arange(ps["v_mps"].size))
    assert np.array_equal(ps["a_mps2"][1:], np.diff(ps["v_mps"])) and ps["a_mps2"][0] == 0
    v = np.array(load_cycle("udds").speed_mps)
    mine = Cycle("mine", v, np.zeros(v.size))
    before = simulate(Parameters(), mine, default_data())
    v *= 0.8
    after = simulate(Parameters(), mine, default_data())
    fresh = simulate(Parameters(), Cycle("fresh", v.copy(), np.zeros(v.size)), default_data())
    assert after.summary == {**fresh.summary, "cycle": "mine"}
    assert after.summary["dQ_total_Ah"] < before.summary["dQ_total_Ah"]
    assert np.array_equal(after.per_second["a_mps2"], fresh.per_second["a_mps2"])


def test_axis_comparison_is_kept_only_for_read_only_axes():
    """shares_axis: two read-only axes compared once; writable ones compared each time."""
    a, b = np.linspace(0, 1, 5), np.linspace(0, 1, 5)
    assert shares_axis(a, b)
    b[2] = 0.7
    assert not shares_axis(a, b)
    c, d = np.linspace(0, 2, 5), np.linspace(0, 2, 5)
    c.flags.writeable = d.flags.writeable = False
    assert shares_axis(c, d) and shares_axis(c, d)
    base = np.linspace(0, 2, 5)
    view = base[:]
    view.flags.writeable = False
    assert shares_axis(c, view)
    base[1] = 9.0  # a read-only view of a writable array can change: not kept
    assert not shares_axis(c, view)


def test_single_run_efficiencies_are_each_maps_own_lookup():
    """One lookup of both maps (simulate._machine) = each map's efficiency_at."""
    data = default_data()
    r = simulate(Parameters(), load_cycle("udds"), data)
    ps = r.per_second
    k = r.parameters.motor_torque_scale
    assert np.array_equal(ps["eta_m"], data.motor.efficiency_at(np.maximum(ps["T_B_Nm"], 0.0),
                                                                ps["n_B_rpm"], k))
    assert np.array_equal(ps["eta_gen"], data.generator.efficiency_at(ps["T_reg_Nm"],
                                                                      ps["n_B_rpm"], k))


def test_kept_acceleration_cannot_be_changed_by_the_user():
    """The 0-60 run kept for the next run of the same vehicle is read-only: a user writing into
    what a result hands out gets an error, and later runs equal a fresh computation."""
    data = default_data()
    p = Parameters(mass_kg=1733.0)
    first = simulate(p, load_cycle("udds"), data)
    with pytest.raises(ValueError):
        first.acceleration.dt_s[0] = 0.0
    with pytest.raises(ValueError):
        first.acceleration.net_force_N[:] = 1.0
    second = simulate(p, load_cycle("hwfet"), data, mode="cs")
    fresh = acceleration_for(p, data.motor)
    assert second.summary["t_0_60_s"] == fresh.t_0_60_s
    assert np.array_equal(second.acceleration.dt_s, fresh.dt_s)


def test_a_writable_map_is_not_kept():
    """A motor map built with writable arrays and changed between runs: the second run sees the
    change (no stale 0-60 time)."""
    m = default_data().motor
    curve = np.array(m.max_torque_Nm, dtype=float)
    mine = MachineMap(m.torque_Nm, m.speed_rpm, m.efficiency, m.max_torque_speed_rpm, curve)
    data = default_data()
    data = type(data)(mine, data.generator, data.battery)
    p = Parameters()
    before = simulate(p, load_cycle("udds"), data).summary["t_0_60_s"]
    curve *= 0.5
    after = simulate(p, load_cycle("udds"), data).summary["t_0_60_s"]
    assert after > before
    assert after == acceleration_for(p, mine).t_0_60_s


def test_malloc_setting_can_be_left_alone():
    """keep_freed_memory: XLSIM_MALLOC=default leaves the allocator alone (False)."""
    code = "from xlsim.runs.batch import keep_freed_memory as k; print(k(), k())"
    env = {**os.environ, "PYTHONPATH": SRC, "XLSIM_MALLOC": "default"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.split() == ["False", "False"], out.stderr


@pytest.mark.parametrize("mode", ["cd", "cs"])
@pytest.mark.parametrize("distance_km, dq_Ah, motor_W_s",
                         [(11.99, 3.7, 5.1e6), (0.0, 0.4, 2.0e5), (5.0, 0.0, 0.0),
                          (5.0, -0.3, 1.0e5)])
def test_one_run_summary_in_floats_is_the_array_arithmetic(distance_km, dq_Ah, motor_W_s, mode):
    """A single run's summary arithmetic (Python floats; numpy scalars where a division by zero
    raises: no distance, no charge used, no motor energy) gives bit for bit the values and the
    definedness of the batch's (n,) arrays, whose formulas are the same function's."""
    from xlsim.runs.simulate import summary_columns
    p = Parameters()
    table = default_data().battery
    args = (4.2e6, motor_W_s, 1.1e6, dq_Ah)
    one, one_ok = summary_columns(p, distance_km, *args, 1, 0.6, 3, 9.5, table, mode)
    many, many_ok = summary_columns(p, distance_km, *(np.array([x]) for x in args), 1, 0.6, 3,
                                    9.5, table, mode)
    for key, value in one.items():
        assert bool(one_ok[key]) == bool(np.all(many_ok[key])), key
        if one_ok[key]:
            assert np.array_equal(np.float64(value), np.reshape(many[key], -1)[0]), key


def _flow_targets(p):
    """Each target column of simulate.FLOWS_INTO from the columns of a run's table ``c``, by the
    physics function the engine computes it with (one gear)."""
    from xlsim.physics import driveline, regen, road_load

    ratio = driveline.overall_ratio(p.differential_ratio, p.transmission_ratio)
    eff = driveline.overall_efficiency(p.differential_efficiency, p.transmission_efficiency)
    return {
        "v_s_mps": lambda c: road_load.evaluation_speed_mps(c["v_mps"], p.step_rule),
        "F_S_N": lambda c: road_load.spin_loss_force_N(p.spin_loss_used_N_per_mps, c["v_s_mps"]),
        "F_A_N": lambda c: road_load.inertial_force_N(p.mass_kg, p.rotational_inertia_factor,
                                                      c["a_mps2"]),
        "F_T_N": lambda c: road_load.tractive_force_N(c["F_R_N"], c["F_D_N"], c["F_A_N"],
                                                      c["F_S_N"]),
        "T_T_Nm": lambda c: road_load.wheel_torque_Nm(c["F_T_N"], p.tire_radius_m),
        "T_B_Nm": lambda c: driveline.machine_torque_Nm(c["T_T_Nm"], ratio, eff),
        "Omega_B_rad_per_s": lambda c: driveline.machine_speed_rad_per_s(
            c["Omega_T_rad_per_s"], ratio),
        "E_regen_W": lambda c: regen.regen_power_W(c["Omega_B_rad_per_s"], c["T_reg_Nm"],
                                                   c["eta_gen"]),
        "A_A": lambda c: bat.current_A(c["P_W"], c["V_V"]),
        "dQ_Ah": lambda c: bat.charge_Ah(c["A_A"]),
        "V_V": lambda c: bat.terminal_voltage_V(c["P_W"], c["dV_V"], p.battery_voltage_V),
    }


@pytest.mark.parametrize("values", [{}, {"step_rule": "midpoint", "spin_loss_N_per_mps": 0.0},
                                    {"road_load_A_N": 120.0, "road_load_B_N_per_mps": -1.5,
                                     "road_load_C_N_per_mps2": 0.4, "differential_ratio": 9.0}])
def test_every_flow_of_check_finite_propagates_non_finite_values(values):
    """check_finite sums only SINK_COLUMNS first: each column of FLOWS_INTO makes its target
    non-finite in the same second for NaN, inf and -inf, whatever the other operands there
    (0, negative, tiny, huge, non-finite), computed by the physics function that gives the
    engine's column (checked bit for bit on the run's own table first)."""
    from xlsim.runs.simulate import FINITE_COLUMNS, FLOWS_INTO, SINK_COLUMNS
    from xlsim.core.result import PER_SECOND_KEYS

    p = Parameters(**values)
    table = simulate(p, load_cycle("us06"), default_data()).per_second
    targets = _flow_targets(p)
    assert set(targets) == {t for t, _ in FLOWS_INTO.values()}
    for target, fn in targets.items():
        assert np.array_equal(fn(table), table[target]), target
    # every chain ends in a sink
    for key in FLOWS_INTO:
        seen = key
        while seen in FLOWS_INTO:
            seen = FLOWS_INTO[seen][0]
        assert seen in SINK_COLUMNS, key
    assert set(SINK_COLUMNS) | set(FLOWS_INTO) | FINITE_COLUMNS == set(PER_SECOND_KEYS)
    others = [0.0, -0.0, -3.5, 2.0, 5e-324, 1e308, -1e308, np.inf, -np.inf, np.nan]
    i = 200
    with np.errstate(all="ignore"):
        for source, (target, _) in FLOWS_INTO.items():
            fn = targets[target]
            for bad in (np.nan, np.inf, -np.inf):
                for other in others:
                    c = {k: np.array(a, dtype=float) for k, a in table.items()}
                    for k in c:  # every other operand at second i (and before it) set to other
                        if k != source:
                            c[k][i - 1:i + 1] = other
                    c[source][i] = bad
                    assert not np.isfinite(fn(c)[i]), (source, target, bad, other)


@pytest.mark.parametrize("key", ["F_R_N", "v_s_mps", "T_T_Nm", "T_B_Nm", "eta_gen", "dV_V", "SOC",
                                 "SOC_next", "Q_Ah", "A_A"])
def test_check_finite_names_the_column_when_only_sinks_are_summed(key):
    """A table whose non-finite values follow FLOWS_INTO (the value and each column it flows
    into) is refused naming the first of them in table order, as the full scan names it."""
    from xlsim.core.errors import ParameterError
    from xlsim.runs.simulate import FLOWS_INTO, NON_FINITE_CULPRITS, check_finite

    p = Parameters()
    r = simulate(p, load_cycle("udds"), default_data())
    cols = {k: np.array(a, dtype=float) for k, a in r.per_second.items()}
    seen = key
    while True:
        cols[seen][33] = np.inf
        if seen not in FLOWS_INTO:
            break
        seen = FLOWS_INTO[seen][0]
    first = next(k for k in cols if not np.isfinite(cols[k]).all())
    with pytest.raises(ParameterError) as exc:
        check_finite(cols, r.summary, p)
    assert f"make {first} non-finite (inf) at second 33" in str(exc.value)
    assert exc.value.where == (NON_FINITE_CULPRITS.get(first) or exc.value.where)


def test_kept_charging_drops_follow_a_writable_table():
    """The recharge's over-potentials kept per parameter set are kept only for a table whose
    arrays are read-only: a table changed in place gives the SCL of a fresh table."""
    from xlsim.runs.simulate import VehicleData

    d = default_data()
    t = d.battery
    mine = bat.VoltageDropTable(t.power_W.copy(), t.soc.copy(), t.voltage_drop_V.copy(), "mine")
    data = VehicleData(d.motor, d.generator, mine)
    p = Parameters()
    before = simulate(p, load_cycle("udds"), data).summary["SCL_kWh"]
    assert before == simulate(p, load_cycle("udds"), d).summary["SCL_kWh"]
    mine.voltage_drop_V[...] *= 2.0
    after = simulate(p, load_cycle("udds"), data).summary["SCL_kWh"]
    fresh = bat.VoltageDropTable(t.power_W.copy(), t.soc.copy(), 2.0 * t.voltage_drop_V, "fresh")
    assert after != before
    assert after == simulate(p, load_cycle("udds"),
                             VehicleData(d.motor, d.generator, fresh)).summary["SCL_kWh"]


@pytest.mark.parametrize("shift_Nm, writable", [(0.0, True), (5.0, False), (-10.0, False)])
def test_zero_torque_rows_are_each_maps_lookup_at_zero(shift_Nm, writable):
    """Where a second uses the other map, its efficiency is that map's zero-torque row at the
    speed (simulate._zero_torque_rows): bit for bit each map's own lookup, for a torque axis
    starting at 0, above 0 (0 clamped to its first point) and below 0 (then the lookups)."""
    from xlsim.runs.simulate import VehicleData

    d = default_data()

    def moved(m):
        arrays = [np.array(x, dtype=float) for x in (m.torque_Nm + shift_Nm, m.speed_rpm,
                                                     m.efficiency, m.max_torque_speed_rpm,
                                                     m.max_torque_Nm)]
        for x in arrays:
            x.flags.writeable = writable
        return MachineMap(*arrays, name="moved")

    data = VehicleData(moved(d.motor), moved(d.generator), d.battery)
    r = simulate(Parameters(motor_torque_scale=1.3), load_cycle("us06"), data)
    ps = r.per_second
    assert np.array_equal(ps["eta_m"], data.motor.efficiency_at(np.maximum(ps["T_B_Nm"], 0.0),
                                                                ps["n_B_rpm"], 1.3))
    assert np.array_equal(ps["eta_gen"], data.generator.efficiency_at(ps["T_reg_Nm"],
                                                                      ps["n_B_rpm"], 1.3))


@pytest.mark.parametrize("factor", [1.0, 0.8])
def test_generator_curve_is_its_own_lookup(factor):
    """T_max,gen: the motor's values copied where both curves are the same (the default maps),
    the generator's own lookup otherwise: bit for bit MachineMap.max_torque_at either way, and an
    array of its own."""
    from xlsim.runs.simulate import VehicleData

    d = default_data()
    g = d.generator
    curve = np.array(g.max_torque_Nm, dtype=float) * factor
    curve.flags.writeable = False
    gen = MachineMap(g.torque_Nm, g.speed_rpm, g.efficiency, g.max_torque_speed_rpm, curve,
                     name="scaled")
    data = VehicleData(d.motor, gen, d.battery)
    ps = simulate(Parameters(motor_torque_scale=1.2), load_cycle("us06"), data).per_second
    assert np.array_equal(ps["T_max_gen_Nm"], gen.max_torque_at(ps["n_B_rpm"], 1.2))
    assert np.array_equal(ps["T_max_Nm"], d.motor.max_torque_at(ps["n_B_rpm"], 1.2))
    assert not np.shares_memory(ps["T_max_gen_Nm"], ps["T_max_Nm"])
    assert (factor == 1.0) == np.array_equal(ps["T_max_gen_Nm"], ps["T_max_Nm"])
