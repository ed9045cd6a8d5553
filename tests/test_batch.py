"""Tests of xlsim.runs.batch (vectorised runs), xlsim batch (CLI), dask distribution and Monte Carlo."""

import csv
import math

import numpy as np
import pytest

from xlsim.runs.batch import (RESULT_KEYS, BatchParameterError, parameter_table, resize_batch,
                              run_batch, summaries)
from xlsim.cli.app import main
from xlsim.core.cycles import cycle_from_arrays, load_cycle
from xlsim.core.errors import ParameterError
from xlsim.core.params import Parameters
from xlsim.core.result import SUMMARY_KEYS
from xlsim.runs.simulate import default_data, resize_motor, simulate

pd = pytest.importorskip("pandas")

REL = 1e-12


def random_table(n, seed=0):
    rng = np.random.default_rng(seed)
    t = {
        "mass_kg": rng.uniform(700, 3500, n),
        "frontal_area_m2": rng.uniform(1.6, 3.4, n),
        "drag_coefficient": rng.uniform(0.18, 0.5, n),
        "rolling_resistance": rng.uniform(0.004, 0.02, n),
        "motor_torque_scale": rng.uniform(0.3, 2.5, n),
        # a third of the batteries so small that the cycle needs stationary recharges
        "battery_capacity_Ah": np.where(rng.random(n) < 0.35, rng.uniform(1.0, 6.0, n),
                                        rng.uniform(20, 200, n)),
        "regen_max_fraction": np.where(rng.random(n) < 0.3, 0.0, rng.uniform(0.5, 1.0, n)),
        "tire_radius_m": rng.uniform(0.28, 0.36, n),
        "aux_power_W": np.where(rng.random(n) < 0.5, 0.0, rng.uniform(0, 2000, n)),
        "soc_initial": rng.uniform(0.8, 1.0, n),
    }
    return t


def close(a, b, rel=REL):
    if a is None:
        return b is None or (isinstance(b, float) and math.isnan(b))
    b = float(b)
    if a == 0:
        return abs(b) <= 1e-300
    return abs(a - b) <= rel * abs(a)


def single(row: dict, cycle, mode, preset_battery="compact"):
    return simulate(Parameters(**row), cycle, default_data(preset_battery), mode).summary


def rows_of(table, n):
    return [{k: float(v[i]) for k, v in table.items()} for i in range(n)]


@pytest.mark.parametrize("mode", ["cd", "cs"])
def test_batch_equals_single_runs_on_random_variants(mode):
    n = 50
    table = random_table(n, seed=1 if mode == "cd" else 2)
    cycles = ["udds", "us06"]
    df = run_batch(table, cycles, mode=mode)
    assert len(df) == n * len(cycles)
    assert list(df.columns) == list(table) + ["cycle"] + list(RESULT_KEYS)
    recharged = 0
    for i, row in enumerate(rows_of(table, n)):
        for j, name in enumerate(cycles):
            got = df.iloc[i * len(cycles) + j]
            assert got["cycle"] == name
            want = single(row, load_cycle(name), mode)
            for key in RESULT_KEYS:
                assert close(want[key], got[key]), (i, name, key, want[key], got[key])
            recharged += want["recharges"] > 0
    assert recharged >= 5  # the fallback path for recharges was exercised


def test_road_load_rows_and_mixed_rows():
    rows = [
        {"mass_kg": 1600.0},
        {"road_load_A_N": 130.0, "road_load_B_N_per_mps": 1.5, "road_load_C_N_per_mps2": 0.42},
        {"road_load_A_N": 150.0, "road_load_B_N_per_mps": 0.0, "road_load_C_N_per_mps2": 0.5,
         "mass_kg": 1800.0},
        {},
    ]
    df = run_batch(rows, "hwfet")
    for i, row in enumerate(rows):
        want = single(row, load_cycle("hwfet"), "cd")
        for key in RESULT_KEYS:
            assert close(want[key], df.iloc[i][key]), (i, key)


def test_undefined_values_are_nan():
    # never reaches 60 mph: tiny motor, heavy vehicle
    df = run_batch({"mass_kg": [1500.0, 30000.0], "motor_torque_scale": [1.0, 0.05]}, "udds",
                   mode="cs")
    assert math.isnan(df["range_km"].iloc[0])  # no range in CS mode
    assert math.isnan(df["t_0_60_s"].iloc[1])
    assert df["seconds_over_capability"].iloc[1] > 0
    want = single({"mass_kg": 30000.0, "motor_torque_scale": 0.05}, load_cycle("udds"), "cs")
    assert want["t_0_60_s"] is None
    assert close(want["ED_f_MJ_per_100km"], df["ED_f_MJ_per_100km"].iloc[1])
    # a cycle without distance: per-100-km values undefined
    still = cycle_from_arrays(np.arange(5.0), np.zeros(5), name="still")
    out = summaries({"mass_kg": [1500.0]}, still)
    s = simulate(Parameters(), still).summary
    for key in RESULT_KEYS:
        assert close(s[key], out[key][0]), key


def test_graded_cycle_and_chunking_do_not_change_results():
    t = np.arange(400.0)
    v = 12 + 8 * np.sin(t / 30)
    grade = 3 * np.sin(t / 50)
    cyc = cycle_from_arrays(t, v, grade=grade, name="hill")
    table = random_table(20, seed=5)
    a = summaries(table, cyc)
    b = summaries(table, cyc, chunk_elements=1000)  # 2 variants per chunk
    for key in RESULT_KEYS:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-14)
    for i, row in enumerate(rows_of(table, 20)):
        want = simulate(Parameters(**row), cyc).summary
        for key in RESULT_KEYS:
            assert close(want[key], a[key][i]), (i, key)


def test_inputs_dataframe_dict_and_list_agree_and_preset():
    table = {"mass_kg": [1400.0, 1700.0], "frontal_area_m2": [2.2, 2.6]}
    a = run_batch(table, "udds", as_frame=False)
    b = run_batch(pd.DataFrame(table), "udds", as_frame=False)
    c = run_batch([{"mass_kg": 1400.0, "frontal_area_m2": 2.2},
                   {"mass_kg": 1700, "frontal_area_m2": "2.6"}], "udds", as_frame=False)
    for key in RESULT_KEYS:
        np.testing.assert_array_equal(a[key], b[key])
        np.testing.assert_array_equal(a[key], c[key])
    # midsize preset: its values and its battery table
    from xlsim.powertrain.presets import get_preset

    pre = get_preset("midsize")
    m = run_batch({"mass_kg": [2000.0]}, "udds", preset="midsize")
    want = simulate(pre.parameters(mass_kg=2000.0), load_cycle("udds"),
                    default_data(pre.battery_table)).summary
    for key in RESULT_KEYS:
        assert close(want[key], m.iloc[0][key]), key


@pytest.mark.parametrize("table, row, column, text", [
    ({"mass_kg": [1500, 1600], "bogus": [1, 2]}, 0, "bogus", "unknown parameter column"),
    ({"mass_kg": [1500, -3]}, 1, "mass_kg", "out of range"),
    ({"mass_kg": [1500, "heavy"]}, 1, "mass_kg", "expected a number"),
    ({"mass_kg": [1500, float("inf")]}, 1, "mass_kg", "finite"),
    ({"road_load_A_N": [None, 120.0]}, 1, "road_load_B_N_per_mps", "go together"),
    ({"soc_initial": [0.9, 0.05]}, 1, "depth_of_discharge", "SOC_min"),
    ([{"mass_kg": 1500}, {"mass_kgg": 1}], 1, "mass_kgg", "did you mean mass_kg"),
])
def test_validation_names_row_and_column(table, row, column, text):
    with pytest.raises(BatchParameterError) as err:
        parameter_table(table)
    assert err.value.row == row and err.value.column == column
    assert text in str(err.value)
    assert f"row {row}" in str(err.value)


def test_missing_cells_take_the_preset_values():
    pt = parameter_table({"mass_kg": [None, "", float("nan"), 1200]})
    assert pt.columns["mass_kg"].tolist() == [1500.0, 1500.0, 1500.0, 1200.0]
    assert pt.parameters(3) == Parameters(mass_kg=1200.0)


def test_resize_batch_equals_resize_motor_per_row():
    rng = np.random.default_rng(3)
    n = 30
    table = {"mass_kg": rng.uniform(900, 2500, n), "frontal_area_m2": rng.uniform(1.8, 3.0, n),
             "rotational_inertia_factor": rng.uniform(0.0, 0.1, n)}
    base = Parameters()
    got = resize_batch(table, base)
    motor = default_data().motor
    for i, row in enumerate(rows_of(table, n)):
        want = resize_motor(Parameters(**row), motor, baseline=base).to_dict()
        for key, val in want.items():
            assert close(val, got.iloc[i][key], rel=1e-9), (i, key)
        assert abs(got.iloc[i]["t_0_60_after_s"] - want["target_t_0_60_s"]) <= 1e-9
    targets = resize_batch(table, target_t_0_60_s=np.full(n, 7.0), as_frame=False)
    np.testing.assert_allclose(targets["t_0_60_after_s"], 7.0, atol=1e-9)


# -- command line -----------------------------------------------------------------------------
def write_params(path, rows, header):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def test_cli_batch_writes_one_row_per_variant_and_cycle(tmp_path, capsys):
    src = tmp_path / "params.csv"
    write_params(src, [[1400, 2.3], [1600, ""], [2000, 2.7]], ["mass_kg", "frontal_area_m2"])
    out = tmp_path / "results.csv"
    assert main(["batch", str(src), "--cycles", "udds,hwfet", "-o", str(out)]) == 0
    assert "6 runs" in capsys.readouterr().err
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["mass_kg", "frontal_area_m2"] + list(SUMMARY_KEYS)
    assert [r["cycle"] for r in rows] == ["udds", "hwfet"] * 3
    assert [float(r["mass_kg"]) for r in rows] == [1400, 1400, 1600, 1600, 2000, 2000]
    want = simulate(Parameters(mass_kg=1600.0), load_cycle("hwfet")).summary
    for key in RESULT_KEYS:
        assert close(want[key], float(rows[3][key]) if rows[3][key] else None), key
    # CS mode leaves range empty
    assert main(["batch", str(src), "--cycles", "udds", "--mode", "cs", "-o", str(out)]) == 0
    with open(out, newline="") as fh:
        assert all(r["range_km"] == "" for r in csv.DictReader(fh))


@pytest.mark.parametrize("text, where", [
    ("mass_kg,bogus\n1500,1\n", "params.csv:1"),
    ("mass_kg\n1500\n# note\n-1\n", "params.csv:4"),
    ("mass_kg,frontal_area_m2\n1500\n", "params.csv:2"),
    ("", "params.csv"),
])
def test_cli_batch_bad_csv_is_one_line_with_file_and_line(tmp_path, capsys, text, where):
    src = tmp_path / "params.csv"
    src.write_text(text)
    out = tmp_path / "out.csv"
    assert main(["batch", str(src), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and where in err[0], err
    assert not out.exists()


# -- dask -----------------------------------------------------------------------------------
def test_dask_local_cluster_two_workers_equals_serial():
    pytest.importorskip("dask.distributed")
    from dask.distributed import Client, LocalCluster

    from xlsim.runs.batch import run_batch_dask

    table = random_table(40, seed=9)
    serial = run_batch(table, ["udds", "hwfet"], as_frame=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster) as client:
        dist = run_batch_dask(table, ["udds", "hwfet"], client=client, chunk_size=7,
                              as_frame=False)
    # equal to 1e-12, not bit for bit: a worker that compiles while the machine is loaded may
    # run the numpy path where this process runs the compiled one (the two agree to ~1e-15);
    # a chunk misplaced or mixed up differs by far more
    for key in list(table) + ["cycle"] + list(RESULT_KEYS):
        a, b = np.asarray(serial[key]), np.asarray(dist[key])
        if a.dtype.kind == "f":
            np.testing.assert_allclose(b, a, rtol=1e-12, atol=0.0, err_msg=key)
        else:
            np.testing.assert_array_equal(b, a, err_msg=key)


# -- Monte Carlo ----------------------------------------------------------------------------
def test_monte_carlo_degenerate_equals_single_run():
    from xlsim.analysis.montecarlo import monte_carlo

    mc = monte_carlo({"mass_kg": ("normal", 1450.0, 0.0), "frontal_area_m2": ("uniform", 2.5, 2.5),
                      "drag_coefficient": ("triangular", 0.3, 0.3, 0.3)}, n=8,
                     cycles="udds,hwfet", seed=1)
    assert len(mc.draws) == 8 and len(mc.results) == 16
    for name in ("udds", "hwfet"):
        want = simulate(Parameters(mass_kg=1450.0, frontal_area_m2=2.5, drag_coefficient=0.3),
                        load_cycle(name)).summary
        row = mc.summary[(mc.summary.cycle == name)
                         & (mc.summary.quantity == "ED_el_MJ_per_100km")].iloc[0]
        for stat in ("mean", "p5", "p50", "p95"):
            assert close(want["ED_el_MJ_per_100km"], row[stat], rel=1e-12)
        assert row["sd"] <= 1e-12 * want["ED_el_MJ_per_100km"]


def test_monte_carlo_uniform_mass_mean_and_range_checks():
    from xlsim.analysis.montecarlo import draw, monte_carlo

    n = 4000
    x = draw({"mass_kg": ("uniform", 1200.0, 1800.0)}, n, seed=7)["mass_kg"]
    sd = 600.0 / math.sqrt(12.0)
    assert abs(x.mean() - 1500.0) < 4 * sd / math.sqrt(n)
    assert abs(x.std() - sd) < 0.05 * sd
    mc = monte_carlo({"mass_kg": ("uniform", 1200.0, 1800.0)}, n=200, cycles="udds", seed=7)
    assert mc.draws["mass_kg"].between(1200, 1800).all()
    row = mc.summary.iloc[0]
    assert row["p5"] < row["p50"] < row["p95"] and row["n"] == 200
    with pytest.raises(ParameterError, match="outside the valid range"):
        draw({"mass_kg": ("normal", 100.0, 1000.0)}, 1000, seed=1)
    clipped = draw({"mass_kg": ("normal", 100.0, 1000.0)}, 1000, seed=1, out_of_range="clip")
    assert (clipped["mass_kg"] > 0).all()
    with pytest.raises(ParameterError):
        draw({"mass_kg": ("lognormal", 1, 2)}, 10)


@pytest.mark.parametrize("jit", [False, True])
def test_step_rule_column_mixed_rows_equal_single_runs(jit):
    """step_rule (MODEL.md 0) as a column of words: each row runs on its own rule, in input order,
    the output column keeps the words; the grouped rows equal single runs (graded cycle, recharges)."""
    t = np.arange(300.0)
    v = np.concatenate([np.linspace(0, 25, 80), np.full(140, 25.0), np.linspace(25, 0, 80)])
    hill = cycle_from_arrays(t, v, grade=3 * np.sin(t / 40), name="hill")
    table = random_table(12, seed=9)
    table["step_rule"] = ["paper", "midpoint", "MIDPOINT", None, "", "midpoint"] * 2
    df = run_batch(table, ["udds", hill], as_frame=False, jit=jit)
    rules = ["paper", "midpoint", "midpoint", "paper", "paper", "midpoint"] * 2
    assert list(df["step_rule"][::2]) == rules
    for i, row in enumerate(rows_of({k: v for k, v in table.items() if k != "step_rule"}, 12)):
        for j, cyc in enumerate([load_cycle("udds"), hill]):
            want = single({**row, "step_rule": rules[i]}, cyc, "cd")
            for key in RESULT_KEYS:
                assert close(want[key], df[key][2 * i + j]), (i, j, key)


def test_step_rule_bad_word_names_row_and_column():
    with pytest.raises(BatchParameterError) as exc:
        run_batch({"step_rule": ["paper", "trapezoid"]}, "udds")
    assert exc.value.row == 1 and exc.value.column == "step_rule"
    assert "paper, midpoint" in str(exc.value)
