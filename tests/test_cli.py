"""The command line (xlsim.cli.app.main): output formats, errors as one line and status 2, warnings."""

import json
import re
import sys

import pytest

from xlsim.cli.app import main
from xlsim.core.result import SUMMARY_KEYS


def test_main_can_be_called_twice(capsys, monkeypatch):
    """Extra commands are registered once per parser, however often main() runs in a process."""
    import types

    calls = []

    def register(sub):  # an ordinary, unguarded extra command
        calls.append(1)
        p = sub.add_parser("hello-test", help="test command")
        p.set_defaults(func=lambda args: 0)

    fake = types.ModuleType("xlsim.cli.batch")
    fake.register = register
    monkeypatch.setitem(sys.modules, "xlsim.cli.batch", fake)
    assert main(["hello-test"]) == 0
    assert main(["hello-test"]) == 0
    assert len(calls) == 2
    capsys.readouterr()


def run_cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def assert_one_line_error(rc, out, err, culprit):
    assert rc == 2
    assert "Traceback" not in err and "Traceback" not in out
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("xlsim: error:")
    assert culprit in lines[0], (culprit, lines[0])
    return lines[0]


def test_run_json_has_exactly_the_summary_keys(capsys):
    rc, out, err = run_cli(capsys, "run", "--cycle", "udds", "--json")
    assert rc == 0
    lines = out.strip().splitlines()
    assert len(lines) == 1
    obj = json.loads(lines[0])
    assert list(obj) == list(SUMMARY_KEYS)
    assert len(obj) == 16
    assert obj["cycle"] == "udds"
    assert obj["range_km"] == pytest.approx(178.85445914471066, rel=1e-9)
    assert err == ""


def test_run_table_mentions_ed_el(capsys):
    rc, out, err = run_cli(capsys, "run", "--cycle", "udds")
    assert rc == 0
    assert "ED_el" in out
    assert "kWh/100 km" in out and "MJ/100 km" in out
    assert "udds" in out


def test_run_cs_mode_json(capsys):
    rc, out, _ = run_cli(capsys, "run", "--cycle", "hwfet", "--mode", "cs", "--json",
                         "--preset", "midsize")
    assert rc == 0
    obj = json.loads(out)
    assert obj["ED_f_MJ_per_100km"] > 0 and obj["ED_el_MJ_per_100km"] == 0.0
    assert obj["range_km"] is None


@pytest.mark.parametrize("setting, culprit", [
    ("mass_kg=-1", "mass_kg"),
    ("differential_efficiency=1.5", "differential_efficiency"),
    ("differential_efficiency=0", "differential_efficiency"),
    ("transmission_efficiency=1.5", "transmission_efficiency"),
    ("depth_of_discharge=0", "depth_of_discharge"),
    ("depth_of_discharge=1.2", "depth_of_discharge"),
    ("tire_radius_m=0", "tire_radius_m"),
    ("mass_kg=heavy", "mass_kg"),
    ("mass_kg=nan", "mass_kg"),
    ("mass_kg=", "mass_kg"),
    ("road_load_A_N=100", "road_load"),
])
def test_bad_parameter(capsys, setting, culprit):
    rc, out, err = run_cli(capsys, "run", "--set", setting)
    assert_one_line_error(rc, out, err, culprit)


def test_unknown_parameter_suggests(capsys):
    rc, out, err = run_cli(capsys, "run", "--set", "mass_kgg=1400")
    line = assert_one_line_error(rc, out, err, "mass_kgg")
    assert "did you mean mass_kg" in line


def test_set_without_equals(capsys):
    rc, out, err = run_cli(capsys, "run", "--set", "mass_kg")
    line = assert_one_line_error(rc, out, err, "--set")
    assert "NAME=VALUE" in line


def test_unknown_preset(capsys):
    rc, out, err = run_cli(capsys, "run", "--preset", "suv")
    line = assert_one_line_error(rc, out, err, "suv")
    assert "compact" in line


def test_missing_cycle_file(capsys, tmp_path):
    missing = tmp_path / "nope.csv"
    rc, out, err = run_cli(capsys, "run", "--cycle", str(missing))
    assert_one_line_error(rc, out, err, "nope.csv")


def test_unknown_cycle_name(capsys):
    rc, out, err = run_cli(capsys, "run", "--cycle", "udds2")
    assert_one_line_error(rc, out, err, "udds2")


@pytest.mark.parametrize("text, expected", [
    ("", "empty"),
    ("time_s,speed_mps\n0,0\n1,-2\n2,0\n", "negative"),
    ("time_s,speed_mps\n0,0\n1,nan\n2,0\n", "nan"),
    ("time_s,speed_mps\n0,0\n2,1\n1,0\n", "increasing"),
    ("time_s,speed_mps\n0,0\n1,fast\n2,0\n", "fast"),
], ids=["empty", "negative", "nan", "non-increasing", "text"])
def test_bad_cycle_csv(capsys, tmp_path, text, expected):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    rc, out, err = run_cli(capsys, "run", "--cycle", str(path))
    line = assert_one_line_error(rc, out, err, "bad.csv")
    assert expected in line.lower()


def test_good_cycle_csv(capsys, tmp_path):
    path = tmp_path / "trip.csv"
    path.write_text("time_s,speed_kmh\n0,0\n1,10\n2,20\n3,20\n4,0\n")
    rc, out, err = run_cli(capsys, "run", "--cycle", str(path), "--json")
    assert rc == 0
    obj = json.loads(out)
    assert obj["distance_km"] == pytest.approx(50 / 3.6 / 1000)
    assert "converted" in err  # the unit conversion is reported


def test_resize_lighter(capsys):
    rc, out, err = run_cli(capsys, "resize", "--set", "mass_kg=1400")
    assert rc == 0
    m = re.search(r"resized motor_torque_scale:\s+([0-9.]+)", out)
    assert m and 0.9 < float(m.group(1)) < 1.0
    assert "5.3151 s" in out  # target and resized time
    assert "4.9552 s" in out  # the lighter vehicle before resizing
    assert out.count("5.3151 s") >= 2


def test_resize_json(capsys):
    rc, out, _ = run_cli(capsys, "resize", "--set", "mass_kg=1400", "--json", "--cycle", "udds")
    assert rc == 0
    obj = json.loads(out)
    assert obj["motor_torque_scale"] < 1
    assert abs(obj["t_0_60_after_s"] - obj["target_t_0_60_s"]) <= 1e-9
    assert obj["ED_el_MJ_per_100km_resized"] < obj["ED_el_MJ_per_100km_baseline"]


def test_resize_very_heavy_needs_a_bigger_motor(capsys):
    rc, out, err = run_cli(capsys, "resize", "--set", "mass_kg=30000", "--json")
    assert rc == 0
    obj = json.loads(out)
    assert obj["motor_torque_scale"] > 1
    assert obj["t_0_60_before_s"] > obj["target_t_0_60_s"]
    assert abs(obj["t_0_60_after_s"] - obj["target_t_0_60_s"]) <= 1e-9


def test_resize_baseline_that_cannot_reach_60(capsys):
    rc, out, err = run_cli(capsys, "resize", "--baseline-set", "mass_kg=100000")
    assert_one_line_error(rc, out, err, "60 mph")


def test_run_vehicle_that_cannot_reach_60(capsys):
    rc, out, err = run_cli(capsys, "run", "--set", "mass_kg=100000", "--json")
    assert rc == 0
    assert json.loads(out)["t_0_60_s"] is None
    assert "warning" in err and "never reaches 60 mph" in err
    assert "Traceback" not in err


def test_run_motor_cannot_follow_cycle(capsys):
    rc, out, err = run_cli(capsys, "run", "--set", "motor_torque_scale=0.3", "--cycle", "us06",
                           "--json")
    assert rc == 0
    over = json.loads(out)["seconds_over_capability"]
    assert over > 0
    assert "warning" in err and f"{over} s" in err and "cannot follow" in err


def test_cycles_lists_udds(capsys):
    rc, out, _ = run_cli(capsys, "cycles")
    assert rc == 0
    line = next(line for line in out.splitlines() if line.startswith("udds"))
    assert "1370" in line
    rc, out, _ = run_cli(capsys, "cycles", "--json")
    rows = json.loads(out)
    assert {"name": "udds", "duration_s": 1370}.items() <= next(
        r for r in rows if r["name"] == "udds").items()


def test_params_lists_mass(capsys):
    rc, out, _ = run_cli(capsys, "params")
    assert rc == 0 and "mass_kg" in out
    rc, out, _ = run_cli(capsys, "params", "--json")
    names = [r["name"] for r in json.loads(out)]
    assert "mass_kg" in names and "depth_of_discharge" in names
