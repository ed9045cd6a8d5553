"""Make examples/trip.csv and examples/variants.csv (deterministic; see examples/README.md).

    python examples/make_examples.py

trip.csv is a synthetic but real-looking 1 Hz trip in km/h with a road grade: an urban part
(stops at lights, 30-50 km/h), a suburban arterial (60-70 km/h) and a short ring-road stretch
(80-90 km/h), back into town. Each leg accelerates from the current speed to a target at an
acceleration that falls with speed (about 1.7 m/s2 from standstill, 0.6 m/s2 near 90 km/h, as
in the WLTC and Artemis cycles), cruises with a slow speed wander of about +-2 km/h, and brakes at
1.0-2.2 m/s2 to the next speed or a stop (standstills of 8-45 s). The grade comes from a smooth
elevation profile along the distance (three sines of 12, 4 and 1.2 m amplitude and 5.2, 1.5 and
0.64 km wavelength; |grade| below 4 %).
variants.csv is a grid of 36 compact-BEV variants (mass, frontal area, drag, rolling
resistance) with a ``name`` label column.
"""

from __future__ import annotations

import csv
import math
import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))

# (target km/h, cruise s, then: "stop" seconds standing still, or None to go on to the next leg)
LEGS = [
    (32, 25, 20), (48, 40, None), (30, 15, 35), (45, 55, 12), (50, 30, None), (35, 20, 28),
    (42, 45, 8), (50, 60, None), (65, 90, None), (70, 120, 30), (62, 80, None), (85, 150, None),
    (90, 110, None), (70, 60, None), (55, 50, 40), (40, 35, 18), (48, 50, 25), (30, 20, 45),
    (44, 40, None), (25, 15, 15),
]
START_IDLE_S = 10


def accel_mps2(v_mps: float) -> float:
    """Comfortable acceleration at a speed, m/s2 (1.7 from standstill to 0.6 at 25 m/s)."""
    return max(0.6, 1.7 - 0.045 * v_mps)


def trip(seed: int = 20201) -> tuple[np.ndarray, np.ndarray]:
    """Speed (km/h) and grade (%) at 1 Hz."""
    rng = np.random.default_rng(seed)
    v = [0.0] * START_IDLE_S
    cur = 0.0
    for k, (target_kmh, cruise_s, stop_s) in enumerate(LEGS):
        target = target_kmh / 3.6
        while cur < target - 1e-9:  # accelerate
            cur = min(target, cur + accel_mps2(cur) * rng.uniform(0.85, 1.05))
            v.append(cur)
        while cur > target + 1e-9:  # slow down to a lower cruising speed
            cur = max(target, cur - rng.uniform(0.6, 1.2))
            v.append(cur)
        phase = rng.uniform(0, 2 * math.pi)
        period = rng.uniform(25, 60)
        amp = rng.uniform(0.3, 0.6)  # m/s, +-1 .. 2 km/h
        for i in range(cruise_s):
            v.append(max(0.0, target + amp * math.sin(phase + 2 * math.pi * i / period)))
        cur = v[-1]
        if stop_s is not None:
            decel = rng.uniform(1.0, 2.2)
            while cur > 0:
                cur = max(0.0, cur - decel * (0.6 if cur < 2.0 else 1.0))  # gentle last metres
                v.append(cur)
            v.extend([0.0] * stop_s)
    while cur > 0:  # the end: brake to a stop
        cur = max(0.0, cur - 1.4)
        v.append(cur)
    v.extend([0.0] * 5)
    v_mps = np.array(v)
    dist_m = np.concatenate([[0.0], np.cumsum(v_mps[:-1])])
    # elevation: three sines along the distance, then grade = dh/ds in percent
    dh_ds = (12.0 * 2 * np.pi / 5200.0 * np.cos(2 * np.pi * dist_m / 5200.0 + 0.4)
             + 4.0 * 2 * np.pi / 1500.0 * np.cos(2 * np.pi * dist_m / 1500.0)
             + 1.2 * 2 * np.pi / 640.0 * np.cos(2 * np.pi * dist_m / 640.0 + 1.3))
    return v_mps * 3.6, 100.0 * dh_ds


def write_trip(path: str) -> None:
    kmh, grade = trip()
    with open(path, "w", newline="", encoding="utf-8") as fh:
        fh.write("# a synthetic urban + suburban trip at 1 Hz, made by examples/make_examples.py\n")
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["time_s", "speed_kmh", "grade_percent"])
        for t, (v, g) in enumerate(zip(kmh, grade)):
            w.writerow([t, f"{v:.1f}", f"{g:.2f}"])


def write_variants(path: str) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["name", "mass_kg", "frontal_area_m2", "drag_coefficient",
                    "rolling_resistance"])
        for mass in (1300, 1400, 1500, 1600):
            for area, cd in ((2.2, 0.28), (2.4, 0.31), (2.6, 0.34)):
                for fr in (0.0075, 0.0085, 0.0095):
                    w.writerow([f"M{mass} AF{area:g} cD{cd:g} fR{fr:g}", mass, area, cd, fr])


if __name__ == "__main__":
    write_trip(os.path.join(HERE, "trip.csv"))
    write_variants(os.path.join(HERE, "variants.csv"))
    print("wrote examples/trip.csv and examples/variants.csv")
