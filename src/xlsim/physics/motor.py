"""Motor electricity demand (paper 2.3; MODEL.md 3).

The motor's efficiency eta_m(T_B, Omega_B) comes from its map (:mod:`xlsim.physics.maps`); where
the torque demand exceeds the map's maximum-torque curve, or the speed its range, the vehicle cannot
follow the cycle: such seconds are counted ("seconds over capability") and still computed with the
clamped efficiency.
"""

from __future__ import annotations

import numpy as np


def motor_power_W(machine_speed_rad_per_s, machine_torque_Nm, motor_efficiency):
    """ED_m,i = Omega_B T_B / eta_m for T_B > 0, else 0 (paper 2.3), W (= J per 1 s step)."""
    t = np.asarray(machine_torque_Nm, dtype=float)
    return np.where(t > 0, machine_speed_rad_per_s * t / motor_efficiency, 0.0)


def over_capability(machine_torque_Nm, max_torque_Nm, machine_speed_rpm, max_speed_rpm):
    """True where T_B > T_max(Omega_B) or the speed exceeds the map's range (MODEL.md 3)."""
    return (np.asarray(machine_torque_Nm) > max_torque_Nm) | (
        np.asarray(machine_speed_rpm) > max_speed_rpm)
