"""The optional compiled path (xlsim.runs.jit, numba): same numbers as numpy, and the policy.

Without numba the comparisons are skipped (with the reason shown by ``pytest -ra``); the policy
tests that need no numba (nothing imports it, XLSIM_JIT=0) run either way.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from xlsim.runs.batch import parameter_table, prepare_cycle, summaries
from xlsim.core.cycles import load_cycle
from xlsim.core.params import Parameters
from xlsim.physics import battery as bat
from xlsim.runs import jit
from xlsim.physics import maps
from xlsim.physics.maps import axis_cell
from xlsim.runs.simulate import default_data, per_second, simulate

ROOT = Path(__file__).resolve().parents[1]
REL = 1e-12

try:
    import numba  # noqa: F401
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - depends on the environment
    HAVE_NUMBA = False

needs_numba = pytest.mark.skipif(
    not HAVE_NUMBA or os.environ.get("XLSIM_JIT", "").strip() == "0",
    reason=("numba is not installed (pip install 'xlsim[fast]')" if not HAVE_NUMBA else
            "XLSIM_JIT=0 in the environment") + ": the compiled path is not tested")


@pytest.fixture(autouse=True)
def default_policy():
    """Every test starts and ends with the default policy (enable() not called)."""
    jit._state = None
    yield
    jit._state = None


def rel_close(a, b, rel=REL):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    same_nan = np.isnan(a) == np.isnan(b)
    assert same_nan.all()
    ok = np.isnan(a) | (np.abs(a - b) <= rel * np.maximum(np.abs(a), 1e-300))
    return bool(ok.all())


def random_rows(n, seed):
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n):
        rows.append({
            "mass_kg": rng.uniform(700, 3500),
            "frontal_area_m2": rng.uniform(1.6, 3.4),
            "drag_coefficient": rng.uniform(0.18, 0.5),
            "rolling_resistance": rng.uniform(0.004, 0.02),
            "motor_torque_scale": rng.uniform(0.3, 2.5),
            # a third so small that the cycle needs stationary recharges (step 8)
            "battery_capacity_Ah": rng.uniform(1.0, 4.0) if k % 3 == 0 else rng.uniform(20, 200),
            # regeneration off in a third (some of them with recharges)
            "regen_max_fraction": 0.0 if k % 5 < 2 else rng.uniform(0.5, 1.0),
            "aux_power_W": 0.0 if rng.random() < 0.5 else rng.uniform(0, 2000),
            "soc_initial": rng.uniform(0.8, 1.0),
            "depth_of_discharge": rng.uniform(0.6, 0.95),
        })
    return rows


def powers(row, cycle="udds"):
    p = Parameters(**row)
    cols = per_second(p, load_cycle(cycle).speed_mps, None, default_data())
    return p, bat.battery_power_W(cols["ED_m_W"], cols["E_regen_W"], p.aux_power_W)


# ------------------------------------------------------------------------------------------------
# policy
# ------------------------------------------------------------------------------------------------

def _fresh(code: str, **env) -> str:
    e = dict(os.environ, PYTHONPATH=str(ROOT / "src"), **env)
    out = subprocess.run([sys.executable, "-c", code], env=e, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().splitlines()[-1]


def test_nothing_imports_numba_at_import_nor_in_a_single_run():
    code = ("import sys, io, contextlib\n"
            "import xlsim, xlsim.runs.simulate, xlsim.runs.batch, xlsim.cli.app, xlsim.analysis.montecarlo\n"
            "from xlsim.runs import jit\n"
            "jit.available(); jit.enabled()\n"
            "from xlsim.cli.app import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    main(['run', '--json'])\n"
            "print('numba' in sys.modules)")
    assert _fresh(code, XLSIM_JIT="") == "False"  # the default (a suite run with XLSIM_JIT=1 too)


def test_xlsim_jit_0_turns_it_off(monkeypatch):
    monkeypatch.setenv("XLSIM_JIT", "0")
    assert not jit.available()
    assert not jit.enable()
    assert not jit.enabled() and not jit.batch_default()
    assert "XLSIM_JIT=0" in jit.reason()


def test_single_runs_off_by_default_batch_on_when_available(monkeypatch):
    monkeypatch.delenv("XLSIM_JIT", raising=False)
    assert not jit.enabled()
    assert jit.batch_default() == jit.available()
    monkeypatch.setenv("XLSIM_JIT", "1")
    assert jit.enabled() == jit.available()
    monkeypatch.delenv("XLSIM_JIT")
    jit.enable(False)
    assert not jit.enabled() and not jit.batch_default()
    assert jit.enable(True) == jit.available()


@needs_numba
def test_second_process_loads_the_kernels_from_the_cache():
    p, power = powers({})
    bat.simulate_battery(power, default_data().battery, 363.0, 60.0, 0.95, 0.1,
                         compiled=True)  # fills the cache
    code = ("from xlsim.physics import battery as bat; from xlsim.runs import jit\n"
            "from xlsim.runs.simulate import default_data\n"
            "import numpy as np\n"
            "k = jit.compiled(bat.sequential_battery)\n"
            "bat.simulate_battery(np.ones(5), default_data().battery, 363.0, 60.0, 0.95, 0.1,"
            " compiled=True)\n"
            "s = k.stats\n"
            "print(sum(s.cache_hits.values()), sum(s.cache_misses.values()))")
    hits, misses = (int(x) for x in _fresh(code).split())
    assert hits >= 1 and misses == 0


# ------------------------------------------------------------------------------------------------
# equality with the numpy path
# ------------------------------------------------------------------------------------------------

@needs_numba
def test_axis_cell_is_match_type_1_clamped():
    cell = jit.compiled(maps.cell_of)  # the physics function, compiled as it stands
    axis = np.array([0.0, 0.1, 0.25, 0.5, 0.9, 1.0])
    for x in [-1.0, 0.0, 0.05, 0.1, 0.25, 0.2499999, 0.5, 0.9, 0.95, 1.0, 1.0000001, 7.0]:
        assert cell(axis, x) == axis_cell(axis, x), x


@needs_numba
@pytest.mark.parametrize("cycle", ["udds", "us06"])
def test_trace_equals_sequential_and_fixed_point(cycle):
    table = default_data().battery
    fields = ("soc", "charge_Ah", "voltage_drop_V", "voltage_V", "current_A", "dQ_Ah",
              "soc_end_of_second", "recharge", "soc_next")
    recharged = 0
    for row in random_rows(12, seed=3):
        p, power = powers(row, cycle)
        args = (table, p.battery_voltage_V, p.battery_capacity_Ah, p.soc_initial, p.soc_min)
        compiled = bat.simulate_battery(power, *args, compiled=True)
        seq = bat.simulate_battery_sequential(power, *args)
        fixed = bat.simulate_battery(power, *args, compiled=False)
        assert compiled.iterations == 0 and fixed.iterations > 0
        for name in fields:
            got = getattr(compiled, name)
            # the same operations in the same order as the reference loop: the same bits
            np.testing.assert_array_equal(got, getattr(seq, name), err_msg=name)
            assert rel_close(getattr(fixed, name), got), name
        recharged += seq.recharges > 0
    assert recharged >= 2  # step 8 was exercised


@needs_numba
def test_simulate_with_jit_equals_numpy_on_random_variants():
    data = default_data()
    recharged = 0
    for cycle in ("udds", "hwfet"):
        cyc = load_cycle(cycle)
        for row in random_rows(15, seed=5):
            p = Parameters(**row)
            jit.enable(False)
            want = simulate(p, cyc, data)
            jit.enable(True)
            got = simulate(p, cyc, data)
            assert got.extras["battery_iterations"] == 0  # the compiled sequential loop ran
            for key, a in want.summary.items():
                b = got.summary[key]
                if isinstance(a, float):
                    assert rel_close(a, b), (cycle, key, a, b)
                else:
                    assert a == b, (cycle, key, a, b)
            recharged += want.summary["recharges"] > 0
    assert recharged >= 3


@needs_numba
def test_totals_2d_equal_the_1d_solver():
    table = default_data().battery
    rows = random_rows(19, seed=7)  # not a multiple of the interleave width
    ps = [powers(r) for r in rows]
    P = np.stack([pw for _, pw in ps])
    col = lambda name: np.array([getattr(p, name) for p, _ in ps])  # noqa: E731
    dq, rc, se = bat.battery_totals(P, table, col("battery_voltage_V"),
                                    col("battery_capacity_Ah")[:, None], col("soc_initial"),
                                    col("soc_min"), compiled=True)
    for r, (p, pw) in enumerate(ps):
        tr = bat.simulate_battery(pw, table, p.battery_voltage_V, p.battery_capacity_Ah,
                                  p.soc_initial, p.soc_min, compiled=False)
        assert rel_close(np.sum(tr.dQ_Ah), dq[r])
        assert rc[r] == tr.recharges
        assert rel_close(tr.soc_end, se[r])
    assert (rc > 0).sum() >= 2


@needs_numba
def test_compiled_bilinear_value_equals_numpy_bilinear():
    """The compiled voltage-drop lookup is maps.bilinear_value itself: the same bits as the
    vectorised maps.bilinear, inside, on and outside the grid."""
    rng = np.random.default_rng(2)
    t = default_data().battery
    value = jit.compiled(maps.bilinear_value)
    p = np.concatenate([rng.uniform(-1e4, 1.2 * t.power_W[-1], 300), t.power_W])
    s = np.concatenate([rng.uniform(-0.1, 1.1, 300), np.resize(t.soc, p.size - 300)])
    want = maps.bilinear(t.power_W, t.soc, t.voltage_drop_V, p, s)
    got = np.array([value(t.power_W, t.soc, t.voltage_drop_V, a, b) for a, b in zip(p, s)])
    np.testing.assert_array_equal(got, want)


@needs_numba
@pytest.mark.parametrize("mode", ["cd", "cs"])
def test_batch_with_jit_equals_numpy_batch(mode):
    rows = random_rows(60, seed=11)
    table = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    pt = parameter_table(table)
    for name in ("udds", "us06"):
        cyc = prepare_cycle(load_cycle(name))
        a = summaries(pt, cyc, mode=mode, jit=False)
        b = summaries(pt, cyc, mode=mode, jit=True)
        for key in a:
            assert rel_close(a[key], b[key]), (name, key)
        assert (a["recharges"] > 0).sum() >= 5


def test_batch_default_follows_the_policy(monkeypatch):
    pt = parameter_table({"mass_kg": [1400.0, 1600.0]})
    calls = []
    real = jit.compiled
    monkeypatch.setattr(jit, "compiled", lambda *a, **k: calls.append(1) or real(*a, **k))
    summaries(pt, "udds")
    assert bool(calls) == jit.available()
    calls.clear()
    jit.enable(False)
    summaries(pt, "udds")
    assert not calls


def test_report():
    """Say in the test log which path ran (visible with -rA or -s)."""
    print(json.dumps({"numba": HAVE_NUMBA, "available": jit.available(),
                      "reason": jit.reason()}))


def _a_loop(x):
    return x + 1.0


_a_loop.no_nrt = True


@pytest.mark.parametrize("has_option", [True, False])
def test_no_nrt_loops_fall_back_where_numba_lacks_the_private_option(monkeypatch, has_option):
    """``_nrt=False`` is a private numba option: asked for only where this numba declares it
    (the installed one does), else the loop compiles with the ordinary options."""
    pytest.importorskip("numba")
    import numba

    assert jit._accepts_no_nrt(numba)  # the numba installed here (CI's too) has it
    asked = []

    class FakeNumba:
        @staticmethod
        def njit(**opts):
            asked.append(opts)
            return lambda f: f
    monkeypatch.setattr(jit, "_accepts_no_nrt", lambda _numba: has_option)
    monkeypatch.setattr(jit, "_compiled", {})
    assert jit._njit(FakeNumba, _a_loop)(1.0) == 2.0
    assert asked == [dict(jit._OPTS, _nrt=False) if has_option else jit._OPTS]
