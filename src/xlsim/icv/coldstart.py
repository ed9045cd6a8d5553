"""The FTP-75 from the hot UDDS, with a cold start on bag 1 (part 1, ICV; docs/icv.md).

The EPA's FTP-75 (40 CFR 86.130 ff., 600.113) drives the UDDS once from a cold start (12 h or more
soaked at 20-30 C) and repeats its first 505 s hot after a 10 min soak:

* bag 1, cold transient: UDDS seconds 0 .. 504, cold;
* bag 2, stabilised: UDDS seconds 505 .. end, hot;
* bag 3, hot transient: bag 1 again, hot.

Fuel per distance is the composite ``0.43 (F_1 + F_2) / (D_1 + D_2) + 0.57 (F_3 + F_2) / (D_3 +
D_2)`` (40 CFR 600.113: the 0.43/0.57 weighting of the cold and the hot start). The model runs the
UDDS hot; the cold start is an explicit **extra fuel on bag 1**, a fraction x of bag 1's hot fuel,
``F_1 = (1 + x) F_3`` with ``F_3`` = bag 1 of the hot UDDS and ``D_3 = D_1``, so that

    FTP = (F_1,hot (1 + 0.43 x) + F_2) / (D_1 + D_2),

the hot UDDS plus 0.43 x of bag 1's fuel spread over the UDDS distance. x is a constant of the
engine model (``cold_start_bag1``; fitted by ``xlsim calibrate``, literature: bag 1 burns about
10-20 % more than bag 3 in Tier 2 gasoline cars), not folded into the map.
"""

from __future__ import annotations

import numpy as np

BAG1_SECONDS = 505
"""Length of bag 1 (the UDDS's first hill and its stop), s."""
COLD_WEIGHT = 0.43
"""Weight of the cold-start test in the FTP composite (40 CFR 600.113)."""


def bag_sums(values, bag1_seconds: int = BAG1_SECONDS) -> tuple[float, float]:
    """Sums of a per-second quantity of a UDDS run over bag 1 (seconds 0 .. 504) and bag 2."""
    x = np.asarray(values, dtype=float)
    return float(np.sum(x[:bag1_seconds])), float(np.sum(x[bag1_seconds:]))


def ftp75_composite_per_km(fuel_per_second, speed_mps, cold_start_bag1: float,
                           bag1_seconds: int = BAG1_SECONDS) -> float:
    """FTP-75 composite fuel per km (unit of ``fuel_per_second`` per km) from a hot UDDS run.

    ``fuel_per_second`` is the fuel of each second of the hot UDDS (e.g. P_fuel in W = J per 1 s
    step), ``speed_mps`` its evaluation speeds (distance = sum v 1 s); ``cold_start_bag1`` the
    extra fuel fraction x of the cold bag 1 (module docstring).
    """
    f1, f2 = bag_sums(fuel_per_second, bag1_seconds)
    d1, d2 = bag_sums(speed_mps, bag1_seconds)
    return (f1 * (1.0 + COLD_WEIGHT * cold_start_bag1) + f2) / ((d1 + d2) / 1000.0)
