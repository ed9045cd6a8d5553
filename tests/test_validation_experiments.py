"""The physics of docs/validation_experiments.py's later candidates (issue 12, the UDDS goal):
the maps less the zero-torque losses, each car's own final drive and the tyre radius that lets
the default machine follow the cycles. Checked against values by hand and the single-run engine;
no fit is run here (the harness's cross-validated figures are in docs/validation.md)."""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from xlsim.core.cycles import load_cycle
from xlsim.core.params import Parameters
from xlsim.physics.loss_model import default_machine_maps
from xlsim.runs.simulate import simulate

pytest.importorskip("scipy")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs"))
X = pytest.importorskip("validation_experiments")

COEFFS = {"k_c": 0.03, "k_i": 0.1, "k_m": 0.4, "P_0": 50.0}


def test_net_maps_are_the_loss_model_less_its_zero_torque_mechanical_losses():
    motor, gen = X.net_machine_maps(COEFFS)
    # 20 N m (row 3), 3000 rpm (column 12): w = 100 pi rad/s, P = 2000 pi W; less k_i w^1.5 and
    # k_m w the loss is k_c T^2 + P_0 = 0.03 * 400 + 50 = 62 W
    p = 2000.0 * math.pi
    assert motor.efficiency[3, 12] == pytest.approx(p / (p + 62.0), rel=1e-12)
    assert gen.efficiency[3, 12] == pytest.approx(1.0 - 62.0 / p, rel=1e-12)
    # 650 N m, 8000 rpm: loss 0.03 * 650^2 + 50 = 12725 W
    p = 650.0 * 8000.0 * math.pi / 30.0
    assert motor.efficiency[-1, -1] == pytest.approx(p / (p + 12725.0), rel=1e-12)
    # zero row and column copy their neighbours, as the loss model's maps
    assert np.array_equal(motor.efficiency[0, :], motor.efficiency[1, :])
    assert np.array_equal(gen.efficiency[:, 0], gen.efficiency[:, 1])
    # nothing removed: the loss model's own maps
    full = default_machine_maps(*COEFFS.values(), decimals=None)
    for net, whole in zip(X.net_machine_maps(COEFFS, removed=0.0), full):
        np.testing.assert_allclose(net.efficiency, whole.efficiency, rtol=1e-12, atol=0)


def test_the_noload_candidate_keeps_the_efficiency_cap_on_the_whole_machine():
    from xlsim.calibration.vehicles import read_vehicles

    vehicles = read_vehicles(X.DATA)
    prob = X.problem(vehicles, "shipped", (), "noload_removed", X.all_wheel_by_line(X.DATA))
    values = {**prob.initial(), **COEFFS}
    data = prob.data(values)
    net, _ = X.net_machine_maps(COEFFS)
    np.testing.assert_array_equal(data.motor.efficiency, net.efficiency)
    whole = default_machine_maps(*COEFFS.values(), decimals=None)
    top = max(float(np.max(m.efficiency)) for m in whole)
    assert prob.map_model.max_efficiency(data) == pytest.approx(top, rel=1e-12)
    assert top < float(np.max(net.efficiency))


def test_own_final_drive_is_the_files_axle_ratio_above_one_else_the_presets():
    text = [t for t in X.DATA.read_text(encoding="utf-8-sig").splitlines()
            if t.strip() and not t.lstrip().startswith("#")]
    rows = list(csv.DictReader(text))
    got = X.own_final_drive(X.DATA)
    assert len(got) == len(rows)
    for ratio, row in zip(got.values(), rows):
        r = float(row["axle_ratio"])
        assert ratio == (r if r > 1.0 else 4.5)
    assert sorted(set(got.values()))[:2] == [3.53, 4.5]


def test_consistent_tire_radius_lets_the_machine_follow_hwfet():
    base = Parameters()
    v_top = max(float(np.max(load_cycle(c).speed_mps)) for c in ("udds", "hwfet"))
    w_max = 8000.0 * math.pi / 30.0
    r = X.consistent_tire_radius_m(np.array([4.5, 9.04, 9.99]), base, ["udds", "hwfet"])
    assert r[0] == r[1] == base.tire_radius_m == 0.308  # 9.04: 26.78 m/s -> 7506 rpm at 0.308 m
    assert r[2] == pytest.approx(v_top * 9.99 / w_max, rel=1e-5)
    assert 0.319 < r[2] < 0.3195
    hwfet = load_cycle("hwfet")
    over = {radius: simulate(Parameters(differential_ratio=9.99, tire_radius_m=radius),
                             hwfet).summary["seconds_over_capability"]
            for radius in (0.308, float(r[2]))}
    assert over[0.308] > 0 and over[float(r[2])] == 0
