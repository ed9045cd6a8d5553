"""Torque and speed at the motor or generator shaft (paper 2.2; MODEL.md 2).

The differential (ratio R_D, efficiency eta_D) and the optional transmission (R_G, eta_G; off by
default: 1 and 1, as in the paper) convert the wheel's torque and speed into the machine's. Losses
follow the power: dividing by the efficiency when the wheels are driven (T_T > 0), multiplying by
it when they brake (T_T < 0; the paper gives only the first case, MODEL.md 9).
"""

from __future__ import annotations

import numpy as np


def overall_ratio(differential_ratio, transmission_ratio=1.0):
    """Total speed ratio R = R_D R_G between machine and wheel."""
    return differential_ratio * transmission_ratio


def overall_efficiency(differential_efficiency, transmission_efficiency=1.0):
    """Total driveline efficiency eta = eta_D eta_G."""
    return differential_efficiency * transmission_efficiency


def machine_speed_rad_per_s(wheel_speed_rad_per_s, ratio):
    """Omega_B = R_D R_G Omega_T (paper 2.2), rad/s."""
    return ratio * np.asarray(wheel_speed_rad_per_s)


def machine_torque_Nm(wheel_torque_Nm, ratio, efficiency):
    """T_B = T_T / (eta R) when motoring (T_T > 0), T_B = T_T eta / R when braking (2.2), N m."""
    t = np.asarray(wheel_torque_Nm, dtype=float)
    return np.where(t > 0, t / (efficiency * ratio), t * efficiency / ratio)


def wheel_force_from_machine_torque_N(machine_torque_Nm, ratio, efficiency, tire_radius_m):
    """Force at the tire patch from a machine torque while motoring: T eta R / r (2.6), N."""
    return np.asarray(machine_torque_Nm) * efficiency * ratio / tire_radius_m


TIE_REL = 1e-9
"""Relative band within which two gears' powers (fuel or battery) or 0-60 mph wheel forces are
tied (paper 2.2 with a gearbox, both powertrains): the lower gear is taken. The ICV workbook applies
the same band (its ``least_g`` / ``largest_g`` columns, ``gear_tie_rel`` on Inputs)."""
TIE_ABS = 1e-6
"""Absolute floor of the tie band, W or N: near zero, rounding is absolute."""


def tie_band(x):
    """Half-width of the gear tie band around ``x`` (W or N): max(TIE_REL |x|, TIE_ABS)."""
    return np.maximum(TIE_REL * np.abs(x), TIE_ABS)
