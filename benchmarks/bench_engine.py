"""Engine benchmark: one compact-BEV run on UDDS and WLTC 3b, one resizing goal seek, and FASTSim
3.1 on UDDS in the same process when it is installed (``pip install fastsim==3.1.0``).

Run from the repository root: ``PYTHONPATH=src python benchmarks/bench_engine.py``.
Prints medians of in-process timings after warm-up, and the ratios to the targets and to FASTSim.
With numba installed (``xlsim[fast]``) and ``XLSIM_JIT`` not "0", single runs are timed both on
the numpy path and with the compiled battery (:mod:`xlsim.runs.jit`), alternating in rounds in
this one process, and the ratio is printed.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
import warnings

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

from xlsim.core.cycles import load_cycle  # noqa: E402
from xlsim.core.params import Parameters  # noqa: E402
from xlsim.runs import jit  # noqa: E402
from xlsim.runs.simulate import default_data, resize_motor, simulate  # noqa: E402

TARGET_RUN_MS = {"numpy": 0.3, "jit": 0.1}
"""Issue 13: one compact UDDS run, ms, per path."""
TARGET_RESIZE_MS = 10.0


def median_ms(fn, repeat=200, warmup=20):
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e3


def fastsim_udds(repeat=30):
    """(median ms of SimDrive.walk on UDDS, vehicle name, its mass) or None without FASTSim."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import fastsim as fsim
    except ImportError:
        return None
    # the bundled BEV nearest to the compact preset (1500 kg, 152 kW, 21.8 kWh): nearest test mass
    best = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for res in fsim.Vehicle.list_resources():
            name = str(res)
            if not any(k in name for k in ("Leaf", "Bolt", "Model 3", "Zoe")):
                continue
            veh = fsim.Vehicle.from_resource(name)
            mass = veh.to_dict().get("mass_kilograms")
            if mass is None:
                continue
            if best is None or abs(mass - 1500) < abs(best[2] - 1500):
                best = (veh, name, mass)
        veh, name, mass = best
        cyc = fsim.Cycle.from_resource("udds.csv")

        def run():
            fsim.SimDrive(veh, cyc).walk()

        ms = median_ms(run, repeat=repeat, warmup=3)
    return ms, name, mass, getattr(fsim, "__version__", "?")


def paired_ms(fns: dict, rounds=3, repeat=200, warmup=20):
    """Medians of ``fns`` (name -> callable, each run with its own setup), in alternating rounds:
    the median over rounds of each round's median, so that load drifts hit all alike."""
    per = {k: [] for k in fns}
    for _ in range(rounds):
        for name, (setup, fn) in fns.items():
            setup()
            per[name].append(median_ms(fn, repeat=repeat, warmup=warmup))
    return {k: statistics.median(v) for k, v in per.items()}


def verdict(ms, path):
    target = TARGET_RUN_MS[path]
    return (f"target <= {target} ms: {'met' if ms <= target else 'MISSED'}, "
            f"x{ms / target:.2f} of target")


def main():
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()
    p = Parameters()
    data = default_data()
    udds, wltc = load_cycle("udds"), load_cycle("wltc_3b")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {__import__('numpy').__version__}")
    paths = {"numpy": lambda: jit.enable(False)}
    if jit.available():
        t0 = time.perf_counter()
        import numba
        t_import = time.perf_counter() - t0
        jit.enable(True)
        t0 = time.perf_counter()
        simulate(p, udds, data)
        t_first = time.perf_counter() - t0
        print(f"numba {numba.__version__}: import {t_import * 1e3:.0f} ms, first compiled run "
              f"(kernels loaded from the cache, or compiled) {t_first * 1e3:.0f} ms")
        paths["jit"] = lambda: jit.enable(True)
    else:
        print(f"compiled path: off ({jit.reason()})")
    fns = {}
    for name, setup in paths.items():
        fns[(name, "udds")] = (setup, lambda: simulate(p, udds, data))
        fns[(name, "wltc")] = (setup, lambda: simulate(p, wltc, data))
    t = paired_ms(fns)
    jit.enable(False)
    changed = p.replace(mass_kg=1400.0)
    t_resize = median_ms(lambda: resize_motor(changed, data.motor, baseline=p))
    for name in paths:
        t_udds, t_wltc = t[(name, "udds")], t[(name, "wltc")]
        print(f"simulate [{name:5s}], compact BEV, UDDS ({udds.duration_s} s):    median "
              f"{t_udds:8.3f} ms  ({verdict(t_udds, name)})")
        print(f"simulate [{name:5s}], compact BEV, WLTC 3b ({wltc.duration_s} s): median "
              f"{t_wltc:8.3f} ms")
    if "jit" in paths:
        print(f"ratio numpy / jit: UDDS x{t[('numpy', 'udds')] / t[('jit', 'udds')]:.2f}, "
              f"WLTC 3b x{t[('numpy', 'wltc')] / t[('jit', 'wltc')]:.2f}")
    print(f"resize_motor goal seek (1500 -> 1400 kg): median {t_resize:8.3f} ms  "
          f"(target <= {TARGET_RESIZE_MS} ms: {'met' if t_resize <= TARGET_RESIZE_MS else 'MISSED'})")
    fs = fastsim_udds()
    if fs is None:
        print("FASTSim: absent (pip install fastsim==3.1.0 to compare)")
    else:
        ms, name, mass, ver = fs
        print(f"FASTSim {ver} SimDrive.walk, {name} ({mass:.0f} kg), UDDS: median {ms:8.3f} ms")
        print("ratio FASTSim / xlsim on UDDS: " + ", ".join(
            f"{ms / t[(k, 'udds')]:.1f}x ({k})" for k in paths))


if __name__ == "__main__":
    main()
