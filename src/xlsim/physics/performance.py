"""Vehicle performance and motor resizing (paper 2.6; MODEL.md 6).

0-60 mph is the sum of 60 one-mph increments: for x = 0 .. 59 the step x -> x+1 mph takes
``dt_x = M (1 + k_rot) dv / (F_max(v) - F_R - F_D(v) - F_S(v))`` with v the increment's mean speed,
dv = 0.44704 m/s and ``F_max = k T_max(Omega_B) eta R / r`` the force of the motor's full torque at
the wheels. Resizing scales the motor's torque axis by k; :func:`resize_torque_scale` finds the k
that gives a target 0-60 time (the paper's Excel goal seek).

Tire grip (an extension of 2.6, not in the paper; docs/model.md): where a tire-road friction
coefficient mu is given, the wheel force is at most ``F_grip = mu M g psi`` (psi: the driven
axle's static share of the weight), ``F_max = min(k T_max eta R / r, F_grip)``
(:func:`grip_force_N`). Without mu there is no limit, as in the paper.
"""

from __future__ import annotations

import math

from dataclasses import dataclass

import numpy as np

from ..params import GRAVITY_MPS2, MPH_MPS
from .maps import RAD_PER_S_PER_RPM, linear

INCREMENTS_MPH = np.arange(60, dtype=float)
"""Lower ends x of the 60 one-mph increments x -> x + 1 mph."""

MEAN_SPEED_MPS = (INCREMENTS_MPH + 0.5) * MPH_MPS
"""Mean speed of each increment, m/s."""

DEFAULT_RESIZE_TOLERANCE_S = 1e-9
"""Goal-seek tolerance on the 0-60 mph time, s (the torque scale is then exact to ~1e-10)."""


@dataclass(frozen=True)
class Acceleration:
    """The 60 increments of the 0-60 mph run (paper 2.6), one entry per increment."""

    speed_from_mph: np.ndarray
    mean_speed_mps: np.ndarray
    machine_speed_rpm: np.ndarray
    max_torque_Nm: np.ndarray
    max_force_N: np.ndarray
    rolling_N: np.ndarray
    drag_N: np.ndarray
    spin_N: np.ndarray
    net_force_N: np.ndarray
    dt_s: np.ndarray
    grip_force_N: float = math.inf
    """The tire-grip limit of the wheel force mu M g psi, N (inf: no limit); ``max_force_N`` is
    already limited by it."""
    machine_force_N: np.ndarray = None
    """The machine's full force at the wheels before the grip limit, N (None: ``max_force_N``)."""

    @property
    def unlimited_force_N(self) -> np.ndarray:
        """The machine's full wheel force of each increment without the grip limit, N."""
        return self.max_force_N if self.machine_force_N is None else self.machine_force_N

    @property
    def grip_limited(self) -> np.ndarray:
        """True for the increments whose wheel force is the grip limit (not the machine's)."""
        return self.unlimited_force_N > self.grip_force_N

    @property
    def reached(self) -> bool:
        """False when the net force is not positive in some increment: 60 mph is never reached."""
        return bool(np.all(self.net_force_N > 0))

    @property
    def t_0_60_s(self) -> float | None:
        """Time from 0 to 60 mph, s, or None when 60 mph is never reached."""
        return float(np.sum(self.dt_s)) if self.reached else None

    @property
    def stall_speed_mph(self) -> float | None:
        """Lowest increment (mph) where the net force is not positive, None if 60 mph is reached."""
        bad = np.flatnonzero(self.net_force_N <= 0)
        return float(self.speed_from_mph[bad[0]]) if bad.size else None


@dataclass(frozen=True)
class GearedAcceleration(Acceleration):
    """A 0-60 mph run with gears (paper 2.6 with a gearbox): :class:`Acceleration` plus the gear
    (1-based) of each increment; ``machine_speed_rpm`` and ``max_torque_Nm`` are the machine's
    (motor's or engine's) in that gear. The ICV's run also keeps every gear's values, shape
    (n_gears, 60), for its workbook's Accel sheet: wheel-side engine speed ``n_all_rpm`` (rpm),
    engine speed with the slipping clutch ``n_engine_all_rpm`` (rpm), ``allowed_all`` (1/0),
    full-load torque ``T_max_all_Nm`` (N m) and wheel force ``F_all_N`` (N); None otherwise."""

    gear: np.ndarray = None
    n_all_rpm: np.ndarray = None
    n_engine_all_rpm: np.ndarray = None
    allowed_all: np.ndarray = None
    T_max_all_Nm: np.ndarray = None
    F_all_N: np.ndarray = None


def grip_force_N(mass_kg, tire_friction_coefficient, driven_axle_load_share):
    """Highest tractive force the driven tires transmit, ``mu M g psi`` (N); inf where
    ``tire_friction_coefficient`` is None (no grip limit, as in the paper).

    Extension of paper 2.6 (docs/model.md, "Tire grip"): the static load on the driven axle(s)
    ``psi M g`` times the tire-road friction coefficient mu; load transfer under acceleration is
    neglected (psi is the static share: about 0.6 for a front-drive compact, 1 for all-wheel drive).
    """
    if tire_friction_coefficient is None:
        return math.inf
    return tire_friction_coefficient * mass_kg * GRAVITY_MPS2 * driven_axle_load_share


def grip_force_of(p) -> float:
    """:func:`grip_force_N` of a parameter set (BEV or ICV), N; inf without a friction
    coefficient (or for a parameter set without the grip rows)."""
    return grip_force_N(p.mass_kg, getattr(p, "tire_friction_coefficient", None),
                        getattr(p, "driven_axle_load_share", 1.0))


def increment_forces(p, max_force_N):
    """Resistances, net force and time of each one-mph increment for full wheel forces
    ``max_force_N`` (paper 2.6): ``(F_R, F_D, F_S, F_net, dt)`` in N and s, for a parameter set
    ``p`` (BEV or ICV: mass, rolling resistance, drag area and spin loss used, rotational inertia);
    dt is NaN where the net force is not positive."""
    v = MEAN_SPEED_MPS
    f_r = np.full_like(v, p.mass_kg * GRAVITY_MPS2 * p.rolling_resistance_used)
    f_d = 0.5 * p.air_density_kg_per_m3 * p.drag_area_m2 * v * v
    f_s = p.spin_loss_used_N_per_mps * v
    net = max_force_N - f_r - f_d - f_s
    with np.errstate(divide="ignore", invalid="ignore"):
        dt = np.where(net > 0, p.mass_kg * (1.0 + p.rotational_inertia_factor) * MPH_MPS / net,
                      np.nan)
    return f_r, f_d, f_s, net, dt


def acceleration_run(mass_kg, rotational_inertia_factor, rolling_resistance, air_density_kg_per_m3,
                     drag_area_m2, spin_loss_N_per_mps, tire_radius_m, ratio, efficiency,
                     max_torque_speed_rpm, max_torque_Nm, torque_scale=1.0,
                     grip_force_N=math.inf) -> Acceleration:
    """The 0-60 mph run increment by increment (paper 2.6).

    ``max_torque_speed_rpm``/``max_torque_Nm`` is the motor's maximum-torque curve at scale 1,
    ``ratio`` = R_D R_G and ``efficiency`` = eta_D eta_G. Flat road; rolling resistance acts from the
    first increment (the vehicle is moving). ``grip_force_N`` (N, :func:`grip_force_N`; inf: none)
    limits the wheel force.
    """
    v = MEAN_SPEED_MPS
    rpm = v / tire_radius_m * ratio / RAD_PER_S_PER_RPM
    t_max = torque_scale * linear(max_torque_speed_rpm, max_torque_Nm, rpm)
    f_machine = t_max * efficiency * ratio / tire_radius_m
    f_max = np.minimum(f_machine, grip_force_N)
    f_r = np.full_like(v, mass_kg * GRAVITY_MPS2 * rolling_resistance)
    f_d = 0.5 * air_density_kg_per_m3 * drag_area_m2 * v * v
    f_s = spin_loss_N_per_mps * v
    net = f_max - f_r - f_d - f_s
    with np.errstate(divide="ignore", invalid="ignore"):
        dt = np.where(net > 0, mass_kg * (1.0 + rotational_inertia_factor) * MPH_MPS / net, np.nan)
    return Acceleration(INCREMENTS_MPH, v, rpm, t_max, f_max, f_r, f_d, f_s, net, dt,
                        grip_force_N=float(grip_force_N), machine_force_N=f_machine)


def time_0_60_s(torque_scale, inertial_mass_kg, max_force_at_scale_1_N, resisting_force_N,
                grip_force_N=math.inf):
    """t_0-60(k) = sum_x M (1 + k_rot) dv / (min(k F_max,x, F_grip) - F_res,x), s; inf where not
    reached.

    The fast form used by the goal seek: F_max at scale 1 (before the grip limit), the grip limit
    and the resisting forces do not depend on k.
    """
    net = np.minimum(torque_scale * max_force_at_scale_1_N, grip_force_N) - resisting_force_N
    if np.any(net <= 0):
        return float("inf")
    return float(np.sum(inertial_mass_kg * MPH_MPS / net))


def resize_torque_scale(target_t_0_60_s, run_at_scale_1: Acceleration, inertial_mass_kg,
                        tolerance_s=DEFAULT_RESIZE_TOLERANCE_S, max_iterations=200) -> float:
    """The torque scale k with t_0-60(k) = target (paper 2.6's goal seek; MODEL.md 6).

    ``run_at_scale_1`` is the changed vehicle's 0-60 run at k = 1 and ``inertial_mass_kg`` its
    M (1 + k_rot). t_0-60 falls monotonically with k, from infinity at the k where the net force of
    some increment reaches 0. The root is bracketed there and above and found by bisection safeguarded
    Newton steps until |t_0-60(k) - target| <= ``tolerance_s``. Raises ValueError when the target
    is not positive, or (with a grip limit, ``run_at_scale_1.grip_force_N``) when it is below the
    grip-limited time no torque can beat.
    """
    if not target_t_0_60_s > 0:
        raise ValueError("the target 0-60 mph time must be positive")
    f1 = run_at_scale_1.unlimited_force_N
    grip = run_at_scale_1.grip_force_N
    res = run_at_scale_1.rolling_N + run_at_scale_1.drag_N + run_at_scale_1.spin_N
    if math.isfinite(grip):
        fastest = time_0_60_s(1.0, inertial_mass_kg, np.full_like(res, grip), res)
        if not fastest < target_t_0_60_s:
            raise ValueError(f"the tires' grip (tire_friction_coefficient) allows no 0-60 mph "
                             f"time below {fastest:.4g} s, the target is {target_t_0_60_s:.4g} s")
    lo = float(np.max(res / f1))  # t is infinite at and below this k
    hi = max(2.0 * lo, 1.0)
    while time_0_60_s(hi, inertial_mass_kg, f1, res, grip) > target_t_0_60_s:
        lo, hi = hi, 2.0 * hi
        if hi > 1e12:
            raise ValueError("no torque scale reaches the target 0-60 mph time")
    k = hi
    for _ in range(max_iterations):
        force = np.minimum(k * f1, grip)
        net = force - res
        t = float(np.sum(inertial_mass_kg * MPH_MPS / net)) if np.all(net > 0) else float("inf")
        err = t - target_t_0_60_s
        if abs(err) <= tolerance_s:
            return k
        if err > 0:
            lo = k
        else:
            hi = k
        slope = -float(np.sum(np.where(k * f1 < grip, inertial_mass_kg * MPH_MPS * f1 /
                                       (net * net), 0.0))) if np.isfinite(t) else 0.0
        if slope < 0:
            k_new = k - err / slope
        else:
            k_new = 0.5 * (lo + hi)
        if not lo < k_new < hi:
            k_new = 0.5 * (lo + hi)
        k = k_new
    raise ValueError("the torque-scale goal seek did not converge")
