"""The fused per-second loop of the compiled path (xlsim.runs.fused, issue 13): the same
per-second table, summary and batch results as the numpy path, to 1e-12 relative.

The numpy path is the reference here (it is checked against the workbook and the paper
elsewhere); the fused loop reaches its numbers through the same physics functions compiled for
scalars. Without numba every test is skipped, with the reason shown by ``pytest -ra``.
"""

import numpy as np
import pytest

from xlsim.runs.batch import parameter_table, prepare_cycle, summaries
from xlsim.core.cycles import cycle_from_arrays, load_cycle
from xlsim.core.params import Parameters
from xlsim.runs import fused, jit
from xlsim.physics.maps import MachineMap
from xlsim.runs.simulate import VehicleData, default_data, simulate, simulate_modes

from test_jit import _fresh, default_policy, needs_numba  # noqa: F401 (the autouse fixture)

REL = 1e-12
pytestmark = needs_numba


def close(a, b, scale=0.0):
    """Elementwise |a - b| <= 1e-12 max(|a|, scale); NaN where the other is NaN."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    assert (np.isnan(a) == np.isnan(b)).all()
    ok = np.isnan(a) | (np.abs(a - b) <= REL * np.maximum(np.abs(a), scale))
    return bool(ok.all())


def both(p, cycle, data=None, modes=("cd", "cs")):
    jit.enable(False)
    want = simulate_modes(p, cycle, data, modes)
    jit.enable(True)
    got = simulate_modes(p, cycle, data, modes)
    jit.enable(False)
    return want, got


def assert_runs_equal(want, got, what=""):
    for mode in want:
        a, b = want[mode], got[mode]
        assert list(a.per_second) == list(b.per_second), what
        for key, x in a.per_second.items():
            # values near zero (the forces of a standstill, a charge drifting by a rounding
            # difference of the SOC) are compared to the column's size
            scale = 1e-9 * float(np.max(np.abs(x), initial=0.0))
            assert close(x, b.per_second[key], scale), (what, mode, key)
        for key, x in a.summary.items():
            y = b.summary[key]
            if isinstance(x, float):
                assert close(x, y), (what, mode, key, x, y)
            else:
                assert x == y, (what, mode, key, x, y)
        assert a.warnings == b.warnings, what


def coarse_generator(data: VehicleData) -> VehicleData:
    """The default data with a generator map on other axes (every second speed point, its own
    max-torque curve axis): the loop then looks the generator up on its own axes."""
    g = data.generator
    speed = g.speed_rpm[::2]
    curve_speed = np.linspace(g.max_torque_speed_rpm[0], g.max_torque_speed_rpm[-1], 13)
    curve = np.interp(curve_speed, g.max_torque_speed_rpm, g.max_torque_Nm)
    gen = MachineMap(g.torque_Nm, speed, 0.97 * g.efficiency[:, ::2], curve_speed, curve,
                     "coarse")
    return VehicleData(data.motor, gen, data.battery)


def graded_udds():
    v = load_cycle("udds").speed_mps
    t = np.arange(v.size, dtype=float)
    return cycle_from_arrays(t, v, "m/s", grade=3.0 * np.sin(t / 90.0), name="graded")


CASES = {
    "paper": dict(),
    "midpoint": dict(step_rule="midpoint"),
    "road-load": dict(road_load_A_N=130.0, road_load_B_N_per_mps=-0.5,
                      road_load_C_N_per_mps2=0.42),
    "recharges": dict(battery_capacity_Ah=2.0),
    "no-regen-aux": dict(regen_max_fraction=0.0, aux_power_W=900.0),
    "over-capability": dict(motor_torque_scale=0.3, mass_kg=2600.0),
    "driveline": dict(differential_ratio=9.5, transmission_ratio=1.2,
                      transmission_efficiency=0.95, tire_radius_m=0.33),
    # battery power beyond the voltage-drop table on US06 (the warning counts the seconds)
    "beyond-table": dict(mass_kg=3500.0, motor_torque_scale=3.0),
}


@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("cycle", ["udds", "us06"])
def test_single_run_equals_numpy(name, cycle):
    p = Parameters(**CASES[name])
    assert fused.covers(p)
    want, got = both(p, load_cycle(cycle))
    assert_runs_equal(want, got, name)
    if name == "recharges":
        assert want["cd"].summary["recharges"] > 0
    if name == "over-capability":
        assert want["cd"].summary["seconds_over_capability"] > 0


def test_single_run_table_made_when_read():
    """With the compiled path a single run's summary comes from the loop's totals and its
    per-second table is made when first read (fused.LazyColumns): then every column equals the
    numpy path's; copies, pickles and JSON of it are plain dicts of the same columns."""
    import copy
    import json
    import pickle

    p = Parameters(mass_kg=1700.0)
    cycle = load_cycle("udds")
    jit.enable(True)
    got = simulate_modes(p, cycle)
    jit.enable(False)
    want = simulate_modes(p, cycle)
    for mode in ("cd", "cs"):
        cols = got[mode].per_second
        assert isinstance(cols, fused.LazyColumns) and cols._make is not None  # not made yet
        for key, x in want[mode].summary.items():
            y = got[mode].summary[key]
            assert close(x, y) if isinstance(x, float) else x == y, (mode, key, x, y)
        assert got[mode].warnings == want[mode].warnings
    cols = got["cd"].per_second
    assert len(cols) == len(want["cd"].per_second) and cols._make is None  # made once read
    plain = copy.copy(cols)
    assert type(plain) is dict and type(pickle.loads(pickle.dumps(cols))) is dict
    assert list(plain) == list(want["cd"].per_second) == list(got["cs"].per_second)
    assert json.loads(json.dumps({k: float(x[5]) for k, x in cols.items()}))["P_W"] == cols["P_W"][5]
    assert_runs_equal(want, got, "lazy")
    assert dict(got["cs"].per_second).keys() == want["cs"].per_second.keys()
    assert got["cs"].per_second["P_W"] is cols["P_W"]  # made once for both modes


def test_summary_run_leaves_unclean_runs_to_the_traced_loop():
    """fused.summary_run answers None (the caller then runs the traced loop, whose columns name
    the culprit) where its checks do not hold: a terminal voltage that is not positive, or a
    parameter outside the ranges in which the values it does not compute are finite."""
    data = default_data()
    v = load_cycle("udds").speed_mps
    assert fused.summary_run(Parameters(), v, None, data) is not None
    assert fused.summary_run(Parameters(battery_voltage_V=5.0), v, None, data) is None

    class Negative:  # an unvalidated parameter set with a negative regen_a
        def __getattr__(self, name):
            return -1.0 if name == "regen_a" else getattr(Parameters(), name)

    assert fused.summary_run(Negative(), v, None, data) is None


def test_kept_charging_drops_follow_the_parameter_set_and_table():
    """The recharge's over-potentials at SOC_0 and SOC_min that fused.summary_run keeps per
    parameter set (battery.charging_drops_V) are those of that set and table: runs alternating
    between sets with other charging powers and SOC bounds give the numpy path's SCL, and a
    table whose arrays can change is not kept."""
    cycle = load_cycle("udds")
    sets = [Parameters(charging_power_W=w, depth_of_discharge=1.0 - s, battery_capacity_Ah=2.0)
            for w, s in ((3300.0, 0.1), (6600.0, 0.1), (6600.0, 0.3), (11000.0, 0.2))]
    scl = set()
    for p in sets + sets[::-1]:
        want, got = both(p, cycle)
        assert_runs_equal(want, got, "drops")
        assert want["cd"].summary["recharges"] > 0  # the drop at SOC_min counts
        scl.add(got["cd"].summary["SCL_kWh"])
    assert len(scl) == len(sets)
    data = default_data()
    b = data.battery
    writable = type(b)(b.power_W.copy(), b.soc.copy(), b.voltage_drop_V.copy(), "copy")
    p = Parameters()
    assert fused.kept_charging_drops_V(p, writable) == fused.kept_charging_drops_V(p, b)
    assert ("drops", id(p), id(writable)) not in fused._SINGLE
    # a read-only view of arrays that can change is not kept either (numpy's path and the
    # compiled one share this function)
    base = b.voltage_drop_V.copy()
    view = base.view()
    view.flags.writeable = False
    viewed = type(b)(b.power_W, b.soc, view, "view")
    assert fused.kept_charging_drops_V(p, viewed) == fused.kept_charging_drops_V(p, b)
    assert ("drops", id(p), id(viewed)) not in fused._SINGLE
    assert ("drops", id(p), id(b)) in fused._SINGLE


@pytest.mark.parametrize("rule", ["paper", "midpoint"])
def test_graded_cycle_and_generator_on_its_own_axes(rule):
    p = Parameters(step_rule=rule)
    data = coarse_generator(default_data())
    for cycle, d in ((graded_udds(), None), (load_cycle("udds"), data), (graded_udds(), data)):
        want, got = both(p, cycle, d)
        assert_runs_equal(want, got, (rule, cycle.name))


def test_random_variants_single_runs():
    rng = np.random.default_rng(13)
    cyc = load_cycle("hwfet")
    for k in range(12):
        p = Parameters(mass_kg=rng.uniform(800, 3200), drag_coefficient=rng.uniform(0.2, 0.45),
                       rolling_resistance=rng.uniform(0.005, 0.015),
                       motor_torque_scale=rng.uniform(0.5, 2.0),
                       battery_capacity_Ah=rng.uniform(1.5, 150),
                       regen_max_fraction=rng.uniform(0, 1), aux_power_W=rng.uniform(0, 2000),
                       step_rule=("paper", "midpoint")[k % 2])
        want, got = both(p, cyc)
        assert_runs_equal(want, got, k)


def test_gears_fall_back_to_the_numpy_per_second_path():
    p = Parameters(transmission_ratio=2.0, transmission_ratio_2=1.0)
    assert not fused.covers(p)
    assert fused.single_run(p, load_cycle("udds").speed_mps, None, default_data()) is None
    want, got = both(p, load_cycle("udds"), modes=("cd",))
    assert_runs_equal(want, got, "gears")
    assert "gears" in got["cd"].extras


def random_table(n, seed):
    rng = np.random.default_rng(seed)
    table = {
        "mass_kg": rng.uniform(800, 3000, n), "drag_coefficient": rng.uniform(0.2, 0.45, n),
        "motor_torque_scale": rng.uniform(0.4, 2.0, n),
        "battery_capacity_Ah": np.where(np.arange(n) % 4 == 0, rng.uniform(1, 3, n),
                                        rng.uniform(20, 150, n)),
        "regen_max_fraction": np.where(np.arange(n) % 5 == 0, 0.0, rng.uniform(0.5, 1, n)),
        "step_rule": np.array(["paper", "midpoint"], dtype=object)[rng.integers(0, 2, n)],
        # a few rows with two gears (the batch runs them by the numpy per-second path)
        "transmission_ratio_2": np.where(np.arange(n) % 7 == 3, 0.7, np.nan),
    }
    return table


@pytest.mark.parametrize("mode", ["cd", "cs"])
def test_batch_fused_equals_single_numpy_runs(mode):
    n = 30
    pt = parameter_table(random_table(n, seed=21))
    for name in ("udds", "us06"):
        cyc = prepare_cycle(load_cycle(name))
        got = summaries(pt, cyc, mode=mode, jit=True)
        jit.enable(False)
        for r in range(n):
            want = simulate(pt.parameters(r), load_cycle(name), mode=mode).summary
            for key, x in want.items():
                if key == "cycle":
                    continue
                y = got[key][r]
                if x is None:
                    assert np.isnan(y), (name, r, key)
                else:
                    assert close(x, y), (name, r, key, x, y)
        assert (got["recharges"] > 0).sum() >= 3


def test_batch_fused_equals_numpy_batch_on_a_graded_cycle_and_other_maps():
    pt = parameter_table({k: v for k, v in random_table(40, seed=5).items()
                          if k != "transmission_ratio_2"})
    data = coarse_generator(default_data())
    cyc = prepare_cycle(graded_udds())
    a = summaries(pt, cyc, data=data, jit=False)
    b = summaries(pt, cyc, data=data, jit=True)
    for key in a:
        assert close(a[key], b[key]), key


@pytest.mark.parametrize("varied", ["mass_kg", "tire_radius_m", "regen_a", "differential_ratio"])
def test_speed_side_shared_by_variants_gives_the_same_bits(varied):
    """Variants sharing the tire radius and ratio (and SF_max, a, b) share the speed side of
    each second (``fused.machine_speed``, SF, looked up once per second): every row's totals
    are bit for bit those of the row run alone (no sharing), and within 1e-12 of the numpy
    batch; a column that varies turns the sharing of what depends on it off."""
    n = 20
    rng = np.random.default_rng(7)
    lo, hi = {"mass_kg": (900, 2600), "tire_radius_m": (0.28, 0.36), "regen_a": (2.0, 6.0),
              "differential_ratio": (6.0, 10.0)}[varied]
    table = {varied: rng.uniform(lo, hi, n), "drag_coefficient": rng.uniform(0.22, 0.4, n)}
    pt = parameter_table(table)
    from xlsim.runs.batch import _Variants

    rows = _Variants(pt.columns, shape="row", compact=False)
    data = default_data()
    for name in ("udds", "us06"):
        v = load_cycle(name).speed_mps
        together = fused.totals(rows, n, v, None, data)
        for r in range(n):
            alone = fused.totals(pt.parameters(r), 1, v, None, data)
            for key, x in together.items():
                assert x[r] == alone[key][0], (name, varied, r, key)
        want = summaries(pt, prepare_cycle(load_cycle(name)), data=data, jit=False)
        got = summaries(pt, prepare_cycle(load_cycle(name)), data=data, jit=True)
        for key in want:
            assert close(want[key], got[key]), (name, varied, key)


def test_a_second_process_loads_the_one_axis_loop_from_the_cache():
    """The loop compiled for maps on one speed axis (``jit.compiled``'s bind) has a cache entry
    of its own: a second process loads it from numba's cache instead of compiling (the single
    run's loop ``run_one``, compiled without reference counting, and the batch's, whose
    interleaved loop is compiled likewise)."""
    v = load_cycle("udds").speed_mps
    assert fused.summary_run(Parameters(), v, None, default_data()) is not None  # fills it
    assert fused.totals(Parameters(), 2, v, None, default_data()) is not None  # and the batch's
    code = ("from xlsim.runs import fused\n"
            "from xlsim.core.params import Parameters\n"
            "from xlsim.core.cycles import load_cycle\n"
            "from xlsim.runs.simulate import default_data\n"
            "d = default_data()\n"
            "fused.summary_run(Parameters(), load_cycle('udds').speed_mps, None, d)\n"
            "fused.totals(Parameters(), 2, load_cycle('udds').speed_mps, None, d)\n"
            "for s in (fused.loop_for(d, fused.run_one).stats, fused.loop_for(d).stats):\n"
            "    print(sum(s.cache_hits.values()), sum(s.cache_misses.values()))\n"
            "print(fused.loop_for(d) is not fused.loop_for())")
    *counts, other = _fresh(code).split()
    assert other == "True"
    for hits, misses in zip(counts[::2], counts[1::2]):
        assert int(hits) >= 1 and int(misses) == 0, counts


def test_the_loop_calls_the_physics_functions():
    """The compiled loops' globals are the physics modules' own functions (compiled), not
    functions of their own: every function they and their helpers (``variant_second``, one
    second of one variant, ``machine_speed``, ``_alike`` and the bookkeeping) name comes from
    xlsim.physics, and the helpers name no other function of the loops' module."""
    loop = jit.compiled(fused.run_variants)
    helpers = (fused.variant_second, fused.machine_speed, fused.machine_speed_one_axis,
               fused._alike, fused._row, fused._add_exactly, fused._seen, fused._put)
    names = set()
    for driver in (fused.run_variants, fused.run_interleaved, fused.run_one):
        names |= set(driver.__code__.co_names)
    for helper in helpers:
        names |= set(helper.__code__.co_names)
        assert not {n for n in helper.__code__.co_names
                    if getattr(fused.__dict__.get(n), "__module__", "") == fused.__name__}, helper
    called = {n for n in names if callable(fused.__dict__.get(n))
              and getattr(fused.__dict__[n], "__module__", "").startswith("xlsim.physics.")}
    assert {"battery_second", "battery_power_W", "cell_of", "interpolate_cell",
            "lerp", "rpm_from_rad_per_s"} <= called
    assert {"road_load", "driveline", "motor", "regen"} <= names
    assert loop is not None


def test_batch_of_rows_alike_in_every_value():
    """Rows whose every value is the same (a degenerate Monte Carlo): the batch passes floats,
    and every row still gets the run's values."""
    pt = parameter_table({"mass_kg": [1450.0] * 5, "drag_coefficient": [0.3] * 5})
    got = summaries(pt, "udds", jit=True)
    jit.enable(False)
    want = simulate(Parameters(mass_kg=1450.0, drag_coefficient=0.3), load_cycle("udds")).summary
    for key in ("dQ_total_Ah", "ED_el_MJ_per_100km", "ED_m_MJ_per_100km", "recharges"):
        assert close(np.full(5, want[key], dtype=float), got[key]), key


def edge_values():
    """Every numeric parameter at its range's edges and at tiny positive values (MODEL.md 10)."""
    import math

    from xlsim.core.params import PARAMETERS

    for spec in PARAMETERS:
        if spec.choices or spec.optional:
            continue
        lo = math.nextafter(spec.low, math.inf) if spec.low_open else spec.low
        hi = math.nextafter(spec.high, -math.inf) if spec.high_open else spec.high
        for x in {lo, hi, 5e-324, 1e-300}:
            if lo <= x <= hi and math.isfinite(x):
                yield spec.name, x


def test_non_finite_results_refused_as_the_numpy_path_refuses_them():
    """The loop's finiteness flag replaces check_finite's scan of the columns: every input the
    numpy path refuses (naming a parameter) is refused naming the same one, every other gives
    the same finite values."""
    from xlsim.core.errors import XlsimError

    t = np.arange(90.0)
    v = np.concatenate([np.linspace(0, 30, 30), np.full(30, 30.0), np.linspace(30, 0, 30)])
    hill = cycle_from_arrays(t, v, grade=8.0 * np.sin(t / 14.0), name="hill")
    refused = 0
    for name, x in edge_values():
        try:
            p = Parameters(**{name: x})
        except XlsimError:
            continue
        outcome = []
        for on in (False, True):
            jit.enable(on)
            try:
                r = simulate(p, hill)
                outcome.append(("ok", r.summary))
            except XlsimError as exc:
                outcome.append(("refused", exc.where))
        jit.enable(False)
        (kind_a, a), (kind_b, b) = outcome
        assert kind_a == kind_b, (name, x, outcome)
        if kind_a == "refused":
            refused += 1
            assert a == b, (name, x)
        else:
            for key, val in a.items():
                if isinstance(val, float):
                    assert close(val, b[key], 1e-300) or abs(val - b[key]) <= 1e-9, (name, x, key)
    assert refused >= 2
