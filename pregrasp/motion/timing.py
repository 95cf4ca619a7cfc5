"""Time parametrisation of a waypoint path within joint velocity and acceleration limits.

Each straight segment a → b is run as q(t) = a + s(t)(b − a) with a trapezoidal profile of the
path parameter s ∈ [0, 1], starting and stopping at rest at every waypoint (simple and safe: no
blending, so the robot follows exactly the checked segments). With Δ = b − a, per-joint limits
v_i, a_i and the joints that move:

    ṡ_max = min_i v_i / |Δ_i|,   s̈_max = min_i a_i / |Δ_i|
    ṡ_max² ≥ s̈_max (no cruise):  t_acc = √(1 / s̈_max),  T = 2 t_acc
    otherwise:                   t_acc = ṡ_max / s̈_max, T = t_acc + 1 / ṡ_max

T is rounded up to a whole number of steps dt (the profile is slowed by the factor N·dt / T ≥ 1,
which only lowers speed and acceleration), so every waypoint is a sample and the samples are
exactly dt apart. A finite difference between two samples is a mean of q̇ over dt, so it obeys
the velocity limit as q̇ does.

Limits: arm joints use the robot description's `arm.velocity_limit` (the Panda's 2.175 / 2.61
rad/s); wrist and finger joints `HAND_VELOCITY_LIMIT` = 2.0 rad/s (the Shadow Hand's joints are
tendon-driven and slower than that in reality; the value is a gentle default). Every joint's
acceleration limit defaults to `ACCELERATION_LIMIT` = 5 rad/s², below the Panda's smallest
published joint limit (7.5 rad/s², joint 2), to keep the position servos close to the plan.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from pregrasp.motion.trajectory import JointTrajectory
from pregrasp.world.robot import Robot

HAND_VELOCITY_LIMIT = 2.0  # rad/s, wrist and finger joints
ACCELERATION_LIMIT = 5.0  # rad/s², every joint
DEFAULT_DT = 0.01  # s


def velocity_limits(robot: Robot, joint_names: Sequence[str], hand_limit: float = HAND_VELOCITY_LIMIT) -> np.ndarray:
    """(n,) joint velocity limits (rad/s): the description's for arm joints, `hand_limit` for
    wrist and finger joints."""
    arm = robot.description.arm.velocity_limit
    limits: dict[str, float] = {}
    for side in robot.sides:
        limits.update(zip(robot.arm_joints(side), arm))
        limits.update({j: hand_limit for j in robot.hand_joints(side)})
    unknown = [n for n in joint_names if n not in limits]
    if unknown:
        raise ValueError(f"joint_names: '{unknown[0]}' is not a joint of robot '{robot.description.name}'")
    return np.array([limits[n] for n in joint_names], dtype=float)


def acceleration_limits(robot: Robot, joint_names: Sequence[str], limit: float = ACCELERATION_LIMIT) -> np.ndarray:
    """(n,) joint acceleration limits (rad/s²): `limit` for every joint (the description has none)."""
    velocity_limits(robot, joint_names)  # checks the names
    return np.full(len(joint_names), float(limit))


def _profile(delta: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> tuple[float, float, float]:
    """Trapezoid of s for one segment: (duration T, acceleration time t_acc, s̈)."""
    moving = np.abs(delta) > 0.0
    sd = float(np.min(vmax[moving] / np.abs(delta[moving])))
    sdd = float(np.min(amax[moving] / np.abs(delta[moving])))
    if sd * sd >= sdd:
        t_acc = math.sqrt(1.0 / sdd)
        return 2.0 * t_acc, t_acc, sdd
    t_acc = sd / sdd
    return t_acc + 1.0 / sd, t_acc, sdd


def _s_of_t(tau: np.ndarray, duration: float, t_acc: float, sdd: float) -> np.ndarray:
    """Path parameter s(τ) of the trapezoid: accelerate, cruise at s̈·t_acc, decelerate."""
    peak = sdd * t_acc
    s = np.where(
        tau < t_acc,
        0.5 * sdd * tau**2,
        np.where(tau <= duration - t_acc, 0.5 * sdd * t_acc**2 + peak * (tau - t_acc), 1.0 - 0.5 * sdd * (duration - tau) ** 2),
    )
    return np.clip(s, 0.0, 1.0)


def time_parametrize(
    waypoints: np.ndarray,
    joint_names: Sequence[str],
    vmax: np.ndarray,
    amax: np.ndarray,
    dt: float = DEFAULT_DT,
) -> JointTrajectory:
    """Stop-at-every-waypoint trapezoidal trajectory through `waypoints`, sampled every `dt`."""
    path = np.asarray(waypoints, dtype=float)
    n = len(joint_names)
    vmax = np.asarray(vmax, dtype=float)
    amax = np.asarray(amax, dtype=float)
    if path.ndim != 2 or path.shape[1] != n or len(path) < 1:
        raise ValueError(f"waypoints: must have shape (k >= 1, {n}), not {path.shape}")
    for name, limit in (("velocity limits", vmax), ("acceleration limits", amax)):
        if limit.shape != (n,) or not np.all(np.isfinite(limit)) or np.any(limit <= 0):
            raise ValueError(f"{name}: must be {n} positive numbers")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: must be a positive number of seconds, not {dt}")
    samples = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        delta = b - a
        if not np.any(delta):
            continue
        duration, t_acc, sdd = _profile(delta, vmax, amax)
        steps = max(1, math.ceil(duration / dt - 1e-9))
        stretch = steps * dt / duration  # ≥ 1: slower profile, exact multiple of dt
        tau = dt * np.arange(1, steps + 1) / stretch
        s = _s_of_t(tau, duration, t_acc, sdd)
        s[-1] = 1.0
        segment = a[None, :] + s[:, None] * delta[None, :]
        segment[-1] = b
        samples.append(segment)
    positions = np.concatenate(samples, axis=0)
    if len(positions) == 1:  # start == goal: hold for one step
        positions = np.vstack([positions, positions])
    return JointTrajectory.from_samples(tuple(joint_names), positions, dt)
