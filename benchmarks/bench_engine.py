"""Engine benchmark: one compact-BEV run on UDDS and WLTC 3b, one resizing goal seek, and FASTSim
3.1 on UDDS in the same process when it is installed (``pip install fastsim==3.1.0``).

Run from the repository root: ``PYTHONPATH=src python benchmarks/bench_engine.py``.
Prints medians of in-process timings after warm-up, and the ratios to the targets and to FASTSim.
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
import warnings

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

from xlsim.cycles import load_cycle  # noqa: E402
from xlsim.params import Parameters  # noqa: E402
from xlsim.simulate import default_data, resize_motor, simulate  # noqa: E402

TARGET_RUN_MS = 0.3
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


def main():
    p = Parameters()
    data = default_data()
    udds, wltc = load_cycle("udds"), load_cycle("wltc_3b")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {__import__('numpy').__version__}")
    t_udds = median_ms(lambda: simulate(p, udds, data))
    t_wltc = median_ms(lambda: simulate(p, wltc, data))
    changed = p.replace(mass_kg=1400.0)
    t_resize = median_ms(lambda: resize_motor(changed, data.motor, baseline=p))
    print(f"simulate, compact BEV, UDDS ({udds.duration_s} s):    median {t_udds:8.3f} ms  "
          f"(target <= {TARGET_RUN_MS} ms: {'met' if t_udds <= TARGET_RUN_MS else 'MISSED'}, "
          f"x{t_udds / TARGET_RUN_MS:.2f} of target)")
    print(f"simulate, compact BEV, WLTC 3b ({wltc.duration_s} s): median {t_wltc:8.3f} ms")
    print(f"resize_motor goal seek (1500 -> 1400 kg): median {t_resize:8.3f} ms  "
          f"(target <= {TARGET_RESIZE_MS} ms: {'met' if t_resize <= TARGET_RESIZE_MS else 'MISSED'})")
    fs = fastsim_udds()
    if fs is None:
        print("FASTSim: absent (pip install fastsim==3.1.0 to compare)")
    else:
        ms, name, mass, ver = fs
        print(f"FASTSim {ver} SimDrive.walk, {name} ({mass:.0f} kg), UDDS: median {ms:8.3f} ms")
        print(f"ratio FASTSim / xlsim on UDDS: {ms / t_udds:.1f}x")


if __name__ == "__main__":
    main()
