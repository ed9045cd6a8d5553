"""The floor (issue 13): a minimal compiled loop of one compact BEV's UDDS run, charge depleting,
checked equal to xlsim, and xlsim's speeds as multiples of it.

The loop (numba ``@njit``, one function, one pass over the seconds, no arrays made) does the
arithmetic of MODEL.md 1-5 for one gear and a flat cycle, as xlsim does it:

* 2.1 tire patch: F_R = M g f_R while moving, F_D = 1/2 rho C_D A v^2, F_S = c_s v,
  F_A = M (1 + k_rot) a, F_T = their sum; P_T = F_T v where F_T > 0; T_T = r F_T, Omega_T = v / r;
* 2.2 driveline: Omega_B = R Omega_T, n_B in rpm, T_B = T_T / (eta R) driving, T_T eta / R braking;
* 2.3 motor: T_max = k T_max,curve(n_B) (linear, clamped), over capability, eta_m bilinear in the
  motor map at (T_B / k, n_B), ED_m = Omega_B T_B / eta_m;
* 2.4 regeneration: SF = SF_max / (1 + a exp(-b (v_mph + 1))), T_reg = min(SF |T_B|, T_max,gen),
  eta_gen bilinear in the generator map, E_regen = Omega_B T_reg eta_gen;
* 2.5 battery: P = ED_m - E_regen + P_aux, dV(|P|, SOC) bilinear in the voltage-drop table,
  V = V_nom - sign(P) dV, dQ = P / V / 3600, Q and SOC with stationary recharges;
* the summary's sums (dQ_total, P_T, ED_m, E_regen, seconds over capability, recharges).

Regular axes (speed, battery power, SOC) are looked up by arithmetic, the irregular torque axis by
a binary search, as in xlsim's batch. The result is checked against ``xlsim.runs.simulate`` (one run)
and ``xlsim.runs.batch.summaries`` (the batch) to 1e-12 relative, then timed:

* one run: the floor, the fused loop of the compiled path with the whole per-second table
  (:func:`xlsim.runs.fused.single_run`) and with the totals only (:func:`xlsim.runs.fused.
  summary_run`), and ``xlsim.runs.simulate`` on the numpy and the compiled (``XLSIM_JIT``,
  ``xlsim.runs.jit.enable()``: the loop's totals, the summary, the 0-60 run, kept for the same
  parameter object, and the checks; the per-second table made when read) paths, the latter also
  with the table read, in process, after warm-up, alternating rounds, medians;
* a batch of 10,000 variants (those of benchmarks/bench_batch.py) x UDDS, one core: the floor
  looping over the variants, the fused loop over them (:func:`xlsim.runs.fused.totals`), and
  ``xlsim.runs.batch.summaries`` with ``jit=False`` (numpy) and ``jit=True`` (the fused loop, the
  0-60 runs and the summary), in vehicle-seconds per second, medians of ``--repeat`` runs; then
  the same variants with the tire radius varied too (the loop then looks up the speed side of
  every second for each variant instead of once for all: :func:`xlsim.runs.fused.machine_speed`),
  floor and jit batch.

Every figure is given as wall time and as CPU time of this process (``time.process_time``; on a
loaded machine the CPU time is the steadier), each with its ratio to the floor measured in the
same rounds. The first call of the fused loop says whether it compiled or loaded numba's cache.

    PYTHONPATH=src python benchmarks/bench_floor.py [--repeat 5] [--quick | --single]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

import numba  # noqa: E402
import numpy as np  # noqa: E402

from xlsim.runs.batch import parameter_table, prepare_cycle, summaries  # noqa: E402
from xlsim.core.cycles import cycle_arrays, load_cycle  # noqa: E402
from xlsim.core.constants import GRAVITY_MPS2, MPH_MPS  # noqa: E402
from xlsim.core.params import Parameters  # noqa: E402
from xlsim.runs import fused, jit  # noqa: E402
from xlsim.physics import road_load  # noqa: E402
from xlsim.physics.maps import RAD_PER_S_PER_RPM  # noqa: E402
from xlsim.runs.simulate import default_data, simulate  # noqa: E402

REL = 1e-12
GRAVITY = GRAVITY_MPS2
RPM = RAD_PER_S_PER_RPM
MPH = MPH_MPS
PARAMS = ("mass_kg", "f_R", "rho", "cda", "c_spin", "k_rot", "radius_m", "ratio", "eff",
          "torque_scale", "sf_max", "regen_a", "regen_b", "aux_W", "V_nom", "cap_Ah",
          "soc0", "soc_min")
"""The per-variant inputs of the floor, in the order of its parameter vector."""


@numba.njit(cache=False, inline="always")
def _regular(lo, hi, inv_step, n, x):
    """Cell and fraction of ``x`` on a regular axis from ``lo`` to ``hi`` (clamped)."""
    u = (min(max(x, lo), hi) - lo) * inv_step
    i = min(int(u), n - 2)
    return i, u - i


@numba.njit(cache=False, inline="always")
def _search(axis, x):
    """Cell and fraction of ``x`` on an increasing axis (clamped; binary search)."""
    n = axis.shape[0]
    xc = min(max(x, axis[0]), axis[n - 1])
    i = min(np.searchsorted(axis, xc, side="right") - 1, n - 2)
    return i, (xc - axis[i]) / (axis[i + 1] - axis[i])


@numba.njit(cache=False, inline="always")
def _bilinear(t, i, fr, j, fc):
    z0 = t[i, j] + fc * (t[i, j + 1] - t[i, j])
    z1 = t[i + 1, j] + fc * (t[i + 1, j + 1] - t[i + 1, j])
    return z0 + fr * (z1 - z0)


@numba.njit(cache=False)
def floor_run(p, v, a, torque_axis, s_lo, s_hi, s_inv, s_n, eff_m, eff_g, curve_m, curve_g,
              max_rpm, bp_lo, bp_hi, bp_inv, bp_n, bs_lo, bs_hi, bs_inv, bs_n, drop):
    """One run; returns (dQ_total Ah, recharges, sum P_T W s, sum ED_m, sum E_regen, over s)."""
    (mass, f_r, rho, cda, c_spin, k_rot, radius, ratio, eff, k, sf_max, ra, rb, aux, v_nom,
     cap, soc0, soc_min) = (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10],
                            p[11], p[12], p[13], p[14], p[15], p[16], p[17])
    g = GRAVITY
    q_full = soc0 * cap
    q = q_full
    dq_sum = 0.0
    pt_sum = 0.0
    edm_sum = 0.0
    reg_sum = 0.0
    recharges = 0
    over = 0
    for i in range(v.shape[0]):
        vi = v[i]
        # 2.1 tire patch
        fr_ = mass * g * f_r if vi > 0 else 0.0
        ft = fr_ + 0.5 * rho * cda * vi * vi + mass * (1.0 + k_rot) * a[i] + c_spin * vi
        if ft > 0:
            pt_sum += ft * vi
        tt = radius * ft
        # 2.2 driveline
        wb = ratio * (vi / radius)
        nb = wb / RPM
        tb = tt / (eff * ratio) if ft > 0 else tt * eff / ratio
        # 2.3 motor
        j, fc = _regular(s_lo, s_hi, s_inv, s_n, nb)
        tmax = k * (curve_m[j] + fc * (curve_m[j + 1] - curve_m[j]))
        if tb > tmax or nb > max_rpm:
            over += 1
        edm = 0.0
        ereg = 0.0
        if tb > 0:
            ti, tf = _search(torque_axis, tb / k)
            edm = wb * tb / _bilinear(eff_m, ti, tf, j, fc)
        elif tb < 0:
            # 2.4 regeneration
            sf = sf_max / (1.0 + ra * np.exp(-rb * (vi / MPH + 1.0)))
            tgen = k * (curve_g[j] + fc * (curve_g[j + 1] - curve_g[j]))
            treg = min(sf * -tb, tgen)
            ti, tf = _search(torque_axis, treg / k)
            ereg = wb * treg * _bilinear(eff_g, ti, tf, j, fc)
        edm_sum += edm
        reg_sum += ereg
        # 2.5 battery
        pw = edm - ereg + aux
        bi, bf = _regular(bp_lo, bp_hi, bp_inv, bp_n, abs(pw))
        si, sf_ = _regular(bs_lo, bs_hi, bs_inv, bs_n, q / cap)
        dv = _bilinear(drop, bi, bf, si, sf_)
        sign = 1.0 if pw > 0 else (-1.0 if pw < 0 else 0.0)
        dq = pw / (v_nom - sign * dv) / 3600.0
        dq_sum += dq
        q_end = q - dq
        if q_end / cap < soc_min:
            recharges += 1
            q = q_full
        else:
            q = q_end
    return dq_sum, recharges, pt_sum, edm_sum, reg_sum, over


@numba.njit(cache=False)
def floor_batch(P, v, a, torque_axis, s_lo, s_hi, s_inv, s_n, eff_m, eff_g, curve_m, curve_g,
                max_rpm, bp_lo, bp_hi, bp_inv, bp_n, bs_lo, bs_hi, bs_inv, bs_n, drop, out):
    """:func:`floor_run` for every row of ``P`` (n, len(PARAMS)); dQ_total into ``out``."""
    for r in range(P.shape[0]):
        out[r] = floor_run(P[r], v, a, torque_axis, s_lo, s_hi, s_inv, s_n, eff_m, eff_g,
                           curve_m, curve_g, max_rpm, bp_lo, bp_hi, bp_inv, bp_n, bs_lo, bs_hi,
                           bs_inv, bs_n, drop)[0]


def regular(axis):
    a = np.asarray(axis, dtype=float)
    d = np.diff(a)
    if not np.allclose(d, d[0], rtol=1e-12, atol=0):
        raise SystemExit("the floor expects a regular axis here")
    return float(a[0]), float(a[-1]), 1.0 / float(d[0]), int(a.size)


def tables(data):
    m, g, b = data.motor, data.generator, data.battery
    for x, y in ((m.torque_Nm, g.torque_Nm), (m.speed_rpm, g.speed_rpm),
                 (m.speed_rpm, m.max_torque_speed_rpm), (m.speed_rpm, g.max_torque_speed_rpm)):
        if not np.array_equal(x, y):
            raise SystemExit("the floor expects the default data's shared machine axes")
    return (np.asarray(m.torque_Nm, float), *regular(m.speed_rpm),
            np.ascontiguousarray(m.efficiency, float), np.ascontiguousarray(g.efficiency, float),
            np.asarray(m.max_torque_Nm, float), np.asarray(g.max_torque_Nm, float),
            float(m.max_speed_rpm), *regular(b.power_W), *regular(b.soc),
            np.ascontiguousarray(b.voltage_drop_V, float))


def vector(p: Parameters) -> np.ndarray:
    if p.road_load_A_N is not None or p.n_gears > 1:
        raise SystemExit("the floor models the paper's road load and one gear")
    return np.array([p.mass_kg, p.rolling_resistance, p.air_density_kg_per_m3,
                     p.drag_coefficient * p.frontal_area_m2, p.spin_loss_N_per_mps,
                     p.rotational_inertia_factor, p.tire_radius_m,
                     p.differential_ratio * p.transmission_ratio,
                     p.differential_efficiency * p.transmission_efficiency, p.motor_torque_scale,
                     p.regen_max_fraction, p.regen_a, p.regen_b, p.aux_power_W,
                     p.battery_voltage_V, p.battery_capacity_Ah, p.soc_initial, p.soc_min])


def variants(n, seed=0):
    """The variants of benchmarks/bench_batch.py."""
    rng = np.random.default_rng(seed)
    return {"mass_kg": rng.uniform(1000, 2500, n), "frontal_area_m2": rng.uniform(1.9, 3.0, n),
            "drag_coefficient": rng.uniform(0.22, 0.4, n),
            "rolling_resistance": rng.uniform(0.006, 0.012, n),
            "motor_torque_scale": rng.uniform(0.7, 1.6, n),
            "battery_capacity_Ah": rng.uniform(40, 150, n)}


def median_s(fn, repeat, number=1):
    """Median wall and CPU seconds per call over ``repeat`` timings of ``number`` calls."""
    ts, cs = [], []
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        for _ in range(number):
            fn()
        ts.append((time.perf_counter() - t) / number)
        cs.append((time.process_time() - c) / number)
    return statistics.median(ts), statistics.median(cs)


def medians(rounds):
    """(wall, cpu) medians over rounds of :func:`median_s` results."""
    return (statistics.median(r[0] for r in rounds), statistics.median(r[1] for r in rounds))


def rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="rounds (medians of them), default 5")
    ap.add_argument("--quick", action="store_true", help="a batch of 1,000 (a smoke test)")
    ap.add_argument("--single", action="store_true",
                    help="the one-run figures only (no batch): for iterating on the single run")
    args = ap.parse_args(argv)
    if not jit.available():
        raise SystemExit(f"the compiled path is off: {jit.reason()}")
    print(f"machine: {platform.platform()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}; "
          f"load average {os.getloadavg()[0]:.2f}")
    data = default_data()
    cycle = load_cycle("udds")
    v, grade = cycle_arrays(cycle)
    if grade is not None:
        raise SystemExit("the floor models a flat cycle")
    v = np.ascontiguousarray(v, float)
    acc = road_load.acceleration_mps2(v)
    N = v.size
    tab = tables(data)
    distance_km = float(road_load.cycle_distance_km(v))

    # -- one run: equal to xlsim, then timed --------------------------------------------------
    p = Parameters()
    pv = vector(p)
    dq, rc, pt, edm, reg, over = floor_run(pv, v, acc, *tab)
    s = simulate(p, cycle, data).summary
    per100 = lambda x: x / (0.01 * distance_km) / 1e6  # noqa: E731
    checks = {"dQ_total_Ah": (dq, s["dQ_total_Ah"]), "ED_T_MJ_per_100km": (per100(pt),
              s["ED_T_MJ_per_100km"]), "ED_m_MJ_per_100km": (per100(edm), s["ED_m_MJ_per_100km"]),
              "E_regen_MJ_per_100km": (per100(reg), s["E_regen_MJ_per_100km"])}
    for key, (got, want) in checks.items():
        r = rel(got, want)
        print(f"check {key}: floor {got!r}, xlsim {want!r}, relative difference {r:.1e}")
        if not r <= REL:
            raise SystemExit(f"the floor differs from xlsim in {key}")
    if (rc, over) != (s["recharges"], s["seconds_over_capability"]):
        raise SystemExit("the floor differs from xlsim in recharges or seconds over capability")

    def numpy_run():
        jit.enable(False)
        simulate(p, cycle, data)

    def jit_run():
        jit.enable(True)
        simulate(p, cycle, data)

    def fused_run():
        fused.single_run(p, v, None, data)

    def totals_run():
        fused.summary_run(p, v, None, data)

    def jit_table_run():
        jit.enable(True)
        simulate(p, cycle, data).per_second["P_W"]  # the table made (fused.LazyColumns)

    t = time.perf_counter()
    fused_run()
    first = time.perf_counter() - t
    stats = fused.loop_for(data).stats  # the kernel these maps get
    how = "loaded from numba's cache" if sum(stats.cache_hits.values()) else "compiled"
    print(f"first call of the fused loop: {first:.2f} s ({how})")
    cols, _, _ = fused.single_run(p, v, None, data)
    r = rel(np.sum(cols["dQ_Ah"]), s["dQ_total_Ah"])
    print(f"check fused dQ_total_Ah: relative difference {r:.1e}")
    if not r <= REL:
        raise SystemExit("the fused loop differs from xlsim")
    r = rel(fused.summary_run(p, v, None, data)["dQ_Ah"], s["dQ_total_Ah"])
    print(f"check fused totals dQ_total_Ah: relative difference {r:.1e}")
    if not r <= REL:
        raise SystemExit("the fused loop's totals differ from xlsim")
    for f in (numpy_run, jit_run, jit_table_run):
        f()
    names = ("floor (numba loop)", "fused loop, per-second table", "fused loop, totals",
             "xlsim.runs.simulate, numpy", "xlsim.runs.simulate, XLSIM_JIT=1",
             "  the same, table read")
    runs = (lambda: floor_run(pv, v, acc, *tab), fused_run, totals_run, numpy_run, jit_run,
            jit_table_run)
    number = (200, 50, 100, 20, 20, 20)
    rounds = [[] for _ in runs]
    for _ in range(args.repeat):  # alternating rounds
        for k, fn in enumerate(runs):
            rounds[k].append(median_s(fn, 7, number[k]))
    jit.enable(False)
    res = [medians(x) for x in rounds]
    print(f"\none compact UDDS run ({N} s), median of {args.repeat} rounds (wall; CPU):")
    for name, (w, c) in zip(names, res):
        print(f"  {name:32s} {w * 1e6:9.1f} us  x{w / res[0][0]:5.2f}   {c * 1e6:9.1f} us CPU  "
              f"x{c / res[0][1]:5.2f} the floor")

    if args.single:
        return 0

    # -- batch: equal to xlsim, then timed ----------------------------------------------------
    n = 1000 if args.quick else 10_000
    pt_ = parameter_table(variants(n))
    P = np.stack([vector(pt_.parameters(r)) for r in range(n)])
    out = np.empty(n)
    floor_batch(P, v, acc, *tab, out)
    udds = prepare_cycle(cycle)
    ref = {}
    for path in (False, True):
        ref[path] = summaries(pt_, udds, data=data, jit=path)["dQ_total_Ah"]
        r = rel(out, ref[path])
        print(f"\ncheck batch dQ_total_Ah ({'jit' if path else 'numpy'}): max relative "
              f"difference {r:.1e} over {n} variants")
        if not r <= REL:
            raise SystemExit("the floor differs from the xlsim batch")
    from xlsim.runs.batch import _Variants

    rows = _Variants(pt_.columns, shape="row", compact=False)
    r = rel(out, fused.totals(rows, n, v, None, data)["dQ_Ah"])
    print(f"check fused loop dQ_total_Ah: max relative difference {r:.1e}")
    if not r <= REL:
        raise SystemExit("the fused loop differs from the floor")
    # the same variants with the tire radius varied too: no two rows share the speed side of a
    # second (fused.machine_speed), so the loop looks it up for each variant
    radius = dict(variants(n), tire_radius_m=np.random.default_rng(1).uniform(0.29, 0.34, n))
    pt_r = parameter_table(radius)
    P_r = np.stack([vector(pt_r.parameters(r)) for r in range(n)])
    out_r = np.empty(n)
    floor_batch(P_r, v, acc, *tab, out_r)
    r = rel(out_r, summaries(pt_r, udds, data=data, jit=True)["dQ_total_Ah"])
    print(f"check batch dQ_total_Ah (jit, tire radius varied): max relative difference {r:.1e}")
    if not r <= REL:
        raise SystemExit("the floor differs from the xlsim batch (tire radius varied)")
    names = ("floor (numba loop)", "fused loop (totals)", "xlsim.runs.batch, numpy",
             "xlsim.runs.batch, jit (fused)", "floor, tire radius varied",
             "batch, jit, radius varied")
    runs = (lambda: floor_batch(P, v, acc, *tab, out), lambda: fused.totals(rows, n, v, None, data),
            lambda: summaries(pt_, udds, data=data, jit=False),
            lambda: summaries(pt_, udds, data=data, jit=True),
            lambda: floor_batch(P_r, v, acc, *tab, out_r),
            lambda: summaries(pt_r, udds, data=data, jit=True))
    rounds = [[] for _ in runs]
    for _ in range(args.repeat):
        for k, fn in enumerate(runs):
            rounds[k].append(median_s(fn, 1))
    res = [medians(x) for x in rounds]
    vs = n * N
    print(f"\nbatch of {n:,} x UDDS, one core, median of {args.repeat} (wall; CPU):")
    for k, (name, (w, c)) in enumerate(zip(names, res)):
        f = res[4] if k == 5 else res[0]  # the radius-varied batch against its own floor
        print(f"  {name:29s} {w:7.3f} s {vs / w:9.3g} vehicle-s/s x{w / f[0]:5.2f}   "
              f"CPU {c:7.3f} s {vs / c:9.3g} vehicle-s/s x{c / f[1]:5.2f} the floor")
    print(f"\nload average at the end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
