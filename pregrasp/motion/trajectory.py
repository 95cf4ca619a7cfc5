"""Joint trajectories: joint positions sampled at strictly increasing times.

A `JointTrajectory` is the unit a plan is made of and what the simulator executes. It is a plain
value: a tuple of joint names, a (T,) time vector and a (T, n) position array (read-only copies),
with linear interpolation between samples. Trajectories produced by `pregrasp.motion.timing`
are sampled at a fixed step dt; the helpers here make and check such trajectories.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


def _fail(field: str, message: str) -> ValueError:
    return ValueError(f"JointTrajectory.{field}: {message}")


def _readonly(array: np.ndarray) -> np.ndarray:
    out = np.array(array, dtype=float, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """Positions (rad) of `joint_names` at `times` (s); linear between samples.

    Invariants (checked on construction, `ValueError` naming the field otherwise): at least one
    joint, unique names; `times` 1-D, finite, strictly increasing, at least one sample;
    `positions` of shape (len(times), len(joint_names)) and finite.
    """

    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray

    def __post_init__(self) -> None:
        names = self.joint_names
        if isinstance(names, str) or not isinstance(names, Sequence):
            raise _fail("joint_names", "must be a sequence of joint names")
        names = tuple(names)
        if not names or not all(isinstance(n, str) and n for n in names):
            raise _fail("joint_names", "must be a non-empty list of non-empty strings")
        if len(set(names)) != len(names):
            duplicate = next(n for n in names if names.count(n) > 1)
            raise _fail("joint_names", f"names joint '{duplicate}' twice")
        try:
            times = np.asarray(self.times, dtype=float)
        except (TypeError, ValueError):
            raise _fail("times", "must be a list of numbers") from None
        if times.ndim != 1 or times.size == 0:
            raise _fail("times", f"must be a non-empty 1-D list, not of shape {times.shape}")
        if not np.all(np.isfinite(times)):
            raise _fail("times", f"must be finite (sample {int(np.argmin(np.isfinite(times)))} is not)")
        steps = np.diff(times)
        if np.any(steps <= 0.0):
            bad = int(np.argmax(steps <= 0.0))
            raise _fail("times", f"must be strictly increasing (t[{bad + 1}] = {times[bad + 1]:g} <= t[{bad}] = {times[bad]:g})")
        try:
            positions = np.asarray(self.positions, dtype=float)
        except (TypeError, ValueError):
            raise _fail("positions", "must be a (T, n) array of numbers") from None
        if positions.shape != (times.size, len(names)):
            raise _fail("positions", f"must have shape (T, n) = ({times.size}, {len(names)}), not {positions.shape}")
        if not np.all(np.isfinite(positions)):
            row, col = np.argwhere(~np.isfinite(positions))[0]
            raise _fail("positions", f"must be finite (sample {row}, joint '{names[col]}' is {positions[row, col]})")
        object.__setattr__(self, "joint_names", names)
        object.__setattr__(self, "times", _readonly(times))
        object.__setattr__(self, "positions", _readonly(positions))

    # -- construction
    @staticmethod
    def from_samples(joint_names: Sequence[str], positions: np.ndarray, dt: float, start_time: float = 0.0) -> JointTrajectory:
        """Samples taken every `dt` seconds from `start_time`: t_k = start_time + k·dt."""
        if not (math.isfinite(dt) and dt > 0.0):
            raise _fail("times", f"dt must be a positive number, not {dt}")
        positions = np.atleast_2d(np.asarray(positions, dtype=float))
        times = start_time + dt * np.arange(positions.shape[0])
        return JointTrajectory(tuple(joint_names), times, positions)

    # -- queries
    @property
    def n_samples(self) -> int:
        return int(self.times.size)

    @property
    def start_time(self) -> float:
        return float(self.times[0])

    @property
    def end_time(self) -> float:
        return float(self.times[-1])

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])

    @property
    def start(self) -> np.ndarray:
        return self.positions[0].copy()

    @property
    def end(self) -> np.ndarray:
        return self.positions[-1].copy()

    def fixed_dt(self, rtol: float = 1e-6) -> float | None:
        """The common sample step if the samples are evenly spaced (within `rtol`), else None."""
        if self.n_samples < 2:
            return None
        steps = np.diff(self.times)
        dt = float(steps.mean())
        return dt if np.all(np.abs(steps - dt) <= rtol * dt) else None

    def at(self, t: float | np.ndarray) -> np.ndarray:
        """Positions at time(s) `t` by linear interpolation; held constant outside the time span.

        A scalar `t` gives an (n,) vector, an array of m times gives (m, n).
        """
        ts = np.asarray(t, dtype=float)
        flat = np.atleast_1d(ts)
        out = np.column_stack([np.interp(flat, self.times, self.positions[:, j]) for j in range(len(self.joint_names))])
        return out[0] if ts.ndim == 0 else out

    def velocities(self) -> np.ndarray:
        """(T−1, n) finite-difference velocities (q[k+1] − q[k]) / (t[k+1] − t[k])."""
        return np.diff(self.positions, axis=0) / np.diff(self.times)[:, None]

    def resample(self, dt: float) -> JointTrajectory:
        """The trajectory sampled every `dt` from its start; the last sample is the end point
        (so the final step may be shorter than `dt`)."""
        if not (math.isfinite(dt) and dt > 0.0):
            raise _fail("times", f"dt must be a positive number, not {dt}")
        n = int(math.floor(self.duration / dt + 1e-9))
        times = self.start_time + dt * np.arange(n + 1)
        if self.end_time - times[-1] > 1e-9 * max(1.0, dt):
            times = np.append(times, self.end_time)
        return JointTrajectory(self.joint_names, times, self.at(times))

    def shifted(self, offset: float) -> JointTrajectory:
        """The same trajectory `offset` seconds later."""
        return JointTrajectory(self.joint_names, self.times + offset, self.positions)

    # -- composition
    @staticmethod
    def concatenate(parts: Sequence[JointTrajectory], tolerance: float = 1e-9) -> JointTrajectory:
        """One trajectory that runs `parts` back to back.

        Each part is shifted in time so that it starts where the previous one ends; its first
        sample must equal the previous part's last (within `tolerance`, rad) and is dropped.
        All parts must have the same joint names in the same order.
        """
        if not parts:
            raise _fail("times", "concatenate needs at least one trajectory")
        first = parts[0]
        times = [first.times]
        positions = [first.positions]
        end = first.end_time
        last = first.positions[-1]
        for i, part in enumerate(parts[1:], start=1):
            if part.joint_names != first.joint_names:
                raise _fail("joint_names", f"part {i} has other joints than part 0; cannot concatenate")
            jump = float(np.max(np.abs(part.positions[0] - last)))
            if jump > tolerance:
                raise _fail("positions", f"part {i} starts {jump:.3g} rad away from where part {i - 1} ends")
            shifted = part.times - part.start_time + end
            times.append(shifted[1:])
            positions.append(part.positions[1:])
            end = float(shifted[-1])
            last = part.positions[-1]
        return JointTrajectory(first.joint_names, np.concatenate(times), np.concatenate(positions, axis=0))

    # -- JSON
    def to_dict(self) -> dict[str, Any]:
        """A JSON-friendly dict (lists of floats); `from_dict` reads it back exactly."""
        return {
            "joint_names": list(self.joint_names),
            "times": [float(t) for t in self.times],
            "positions": [[float(v) for v in row] for row in self.positions],
        }

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> JointTrajectory:
        """Read `to_dict` output (e.g. parsed JSON), validating every field."""
        if not isinstance(data, Mapping):
            raise ValueError("JointTrajectory: expected a mapping with joint_names, times and positions")
        for key in ("joint_names", "times", "positions"):
            if key not in data:
                raise _fail(key, "is missing")
        unknown = sorted(set(data) - {"joint_names", "times", "positions"})
        if unknown:
            raise _fail(unknown[0], "is not a known field (known: joint_names, times, positions)")
        names = data["joint_names"]
        if not isinstance(names, list | tuple):
            raise _fail("joint_names", "must be a list of joint names")
        for key in ("times", "positions"):
            value = data[key]
            if not isinstance(value, list | tuple | np.ndarray) or _has_non_number(value):
                raise _fail(key, "must be a list of numbers" if key == "times" else "must be a list of lists of numbers")
        positions = data["positions"]
        rows = [len(r) if isinstance(r, list | tuple | np.ndarray) else -1 for r in positions]
        if any(r != len(names) for r in rows):
            bad = next(i for i, r in enumerate(rows) if r != len(names))
            raise _fail("positions", f"row {bad} must have {len(names)} values (one per joint)")
        return JointTrajectory(tuple(names), np.asarray(data["times"], dtype=float), np.asarray(positions, dtype=float).reshape(len(rows), len(names)))


def _has_non_number(value: Any) -> bool:
    """Whether a nested list holds anything but ints and floats (bools and strings included)."""
    if isinstance(value, np.ndarray):
        return not np.issubdtype(value.dtype, np.number)
    if isinstance(value, list | tuple):
        return any(_has_non_number(v) for v in value)
    return isinstance(value, bool) or not isinstance(value, int | float)
