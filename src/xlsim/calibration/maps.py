"""Motor and generator maps regenerated from loss-model coefficients (MODEL.md 8; paper 2.3, 2.4).

INTERIM: until the corrected default-map generator with a coefficient interface lands (branch
``sci``), this builds the maps here on MODEL.md 8's grid (torque 0, 5, 10, 20, 30, 40, then 50 ..
650 N m by 50; speed 0 .. 8000 rpm by 250; the zero row copies the 5 N m row, the zero column the
250 rpm column). It is replaced by a call to the package's own loss-model function.
"""

from __future__ import annotations

import numpy as np

from ..physics.maps import RAD_PER_S_PER_RPM, MachineMap

TORQUE_AXIS_NM = np.concatenate([[0.0, 5.0, 10.0, 20.0, 30.0, 40.0], np.arange(50.0, 651.0, 50.0)])
SPEED_AXIS_RPM = np.arange(0.0, 8001.0, 250.0)


def machine_maps(k_c: float, k_i: float, k_m: float, P_0: float,
                 name: str = "loss model") -> tuple[MachineMap, MachineMap]:
    """(motor, generator) maps of the machine with P_loss = k_c T^2 + k_i w^1.5 + k_m w + P_0 (W;
    T in N m, w in rad/s): motor eta = P/(P + P_loss), generator eta = max(0, 1 - P_loss/P), both
    with T_max = min(650 N m, 152 kW / w) (MODEL.md 8)."""
    t = TORQUE_AXIS_NM[:, None]
    w = SPEED_AXIS_RPM[None, :] * RAD_PER_S_PER_RPM
    p = t * w
    loss = k_c * t**2 + k_i * w**1.5 + k_m * w + P_0
    with np.errstate(divide="ignore", invalid="ignore"):
        motor = p / (p + loss)
        gen = np.maximum(0.0, 1.0 - loss / p)
    maps = []
    for eta in (motor, gen):
        eta = eta.copy()
        eta[0, :] = eta[1, :]
        eta[:, 0] = eta[:, 1]
        maps.append(eta)
    speed_w = SPEED_AXIS_RPM * RAD_PER_S_PER_RPM
    with np.errstate(divide="ignore"):
        t_max = np.minimum(650.0, np.where(speed_w > 0, 152000.0 / np.where(speed_w > 0, speed_w,
                                                                          1.0), np.inf))
    return tuple(MachineMap(TORQUE_AXIS_NM, SPEED_AXIS_RPM, eta, SPEED_AXIS_RPM, t_max,
                            name=f"{name} {kind}") for eta, kind in zip(maps, ("motor",
                                                                            "generator")))
