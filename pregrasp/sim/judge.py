"""Judging an execution: did the slide end in its region, was the object lifted and held, did the
grasp resist pushes?

`judge(record, final_region=...)` reads an `ExecutionRecord` (no physics is run here) and
returns a `Verdict` with one field per check and a `reasons` list naming each check that failed
and why. The checks (DESIGN.md, "Judging a plan in physics"):

* `slide_ok` — only for plans with a "slide" phase (None otherwise): at the end of the last
  slide phase the object's centre lies in the final region and the object is still on the
  table: its centre over the table top and its height within `on_table_tolerance_m` of its
  resting height (a flat object pushed past its tipping point over the edge has dropped).
  `slide_slip_mm` is the object's displacement minus the palm's over the slide phases — how far
  the object lagged behind the hand that dragged it (the planner assumes 0).
* `lifted` — at the end of the plan (start of the hold) the object is ≥ `lift_min_m` (0.10 m)
  above its resting height. `lift_height_m` is that height.
* `held` — lifted, and during the hold it never dropped more than `drop_max_m` (2 cm) below
  its height at the start of the hold (an execution stopped before the hold is not held).
* `disturbance_ok` — None unless pushes were made (`execute(..., disturbance=...)`); True when in
  every one of the six pushes the object moved less than `push_move_max_m` (5 cm) and turned
  less than `push_turn_max_rad` (15°). A push that execution stopped early (the object had moved
  or turned past `Disturbance.stop_*`, the same limits) fails. A stricter check, not part of `success`.
* `success` — lifted and held, and slide_ok when the plan slides.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pregrasp.sim.execute import Disturbance, DisturbanceTrial, ExecutionRecord

LIFT_MIN_M = 0.10
DROP_MAX_M = 0.02
PUSH_MOVE_MAX_M = Disturbance.stop_move_m  # execution stops a push at these limits
PUSH_TURN_MAX_RAD = Disturbance.stop_turn_rad
ON_TABLE_TOLERANCE_M = 0.01
"""A slid object whose centre is more than 1 cm below its resting height has tipped or fallen."""


@dataclass(frozen=True)
class Rectangle:
    """An axis-aligned rectangle of object-centre positions (x, y) on the table, metres."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def __post_init__(self) -> None:
        values = (self.x_min, self.x_max, self.y_min, self.y_max)
        if not all(math.isfinite(v) for v in values) or self.x_min > self.x_max or self.y_min > self.y_max:
            raise ValueError(f"Rectangle needs finite bounds with min <= max, not {values}")

    def __call__(self, xy: np.ndarray) -> bool:
        x, y = float(xy[0]), float(xy[1])
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max


Region = Callable[[np.ndarray], bool]
"""A final region: a predicate on the object's centre (x, y); `Rectangle` is one."""


@dataclass(frozen=True, eq=False)
class Verdict:
    """The judge's verdict on one execution; `reasons` names every failed check."""

    success: bool
    slide_ok: bool | None
    slide_slip_mm: float | None
    slide_final_xy: tuple[float, float] | None
    lifted: bool
    held: bool
    lift_height_m: float
    hold_drop_m: float
    disturbance_ok: bool | None
    disturbances: tuple[DisturbanceTrial, ...]
    object_final_pose: np.ndarray  # (7,) at the end of the hold
    reasons: tuple[str, ...]

    def to_dict(self) -> dict[str, object]:
        """A JSON-friendly summary."""
        return {
            "success": self.success,
            "slide_ok": self.slide_ok,
            "slide_slip_mm": self.slide_slip_mm,
            "lifted": self.lifted,
            "held": self.held,
            "lift_height_m": self.lift_height_m,
            "hold_drop_m": self.hold_drop_m,
            "disturbance_ok": self.disturbance_ok,
            "disturbances": [
                {"direction": t.direction, "moved_m": t.max_displacement_m, "turned_deg": math.degrees(t.max_rotation_rad),
                 "stopped": t.stopped}
                for t in self.disturbances
            ],
            "object_final_pose": [float(v) for v in self.object_final_pose],
            "reasons": list(self.reasons),
        }


def _slide(record: ExecutionRecord, region: Region | None, tolerance: float, reasons: list[str]) -> tuple[bool | None, float | None, tuple[float, float] | None]:
    slides = record.phases_of_kind("slide")
    if not slides:
        return None, None, None
    final = slides[-1].object_final
    xy = (float(final[0]), float(final[1]))
    moved = sum((p.object_final[:3] - p.object_pose[0, :3] for p in slides), np.zeros(3))
    palm = sum((p.palm_final[:3] - p.palm_pose[0, :3] for p in slides), np.zeros(3))
    slip_mm = 1000.0 * float(np.linalg.norm(moved - palm))
    ok = True
    on_table = bool(record.table.contains(np.array(xy))[0])
    drop = float(record.rest_pose[2] - final[2])
    if not on_table:
        ok = False
        reasons.append(f"slide_ok: the object's centre ({xy[0]:.3f}, {xy[1]:.3f}) m is off the table top")
    elif drop > tolerance:
        ok = False
        reasons.append(f"slide_ok: the object is {drop * 1000:.0f} mm below its resting height after the slide (it tipped or fell)")
    if region is not None and not region(np.array(xy)):
        ok = False
        reasons.append(f"slide_ok: the object ended the slide at ({xy[0]:.3f}, {xy[1]:.3f}) m, outside the final region")
    return ok, slip_mm, xy


def _disturbance(record: ExecutionRecord, move_max: float, turn_max: float, reasons: list[str]) -> bool | None:
    if not record.disturbances:
        return None
    ok = True
    for trial in record.disturbances:
        if trial.stopped or trial.max_displacement_m >= move_max or trial.max_rotation_rad >= turn_max:
            ok = False
            reasons.append(
                f"disturbance_ok: a {trial.force_n:.1f} N push along {trial.direction} moved the object "
                f"{trial.max_displacement_m * 100:.1f} cm and turned it {math.degrees(trial.max_rotation_rad):.0f} deg "
                f"(limits {move_max * 100:.0f} cm, {math.degrees(turn_max):.0f} deg)"
            )
    return ok


def judge(
    record: ExecutionRecord,
    final_region: Region | None = None,
    *,
    lift_min_m: float = LIFT_MIN_M,
    drop_max_m: float = DROP_MAX_M,
    push_move_max_m: float = PUSH_MOVE_MAX_M,
    push_turn_max_rad: float = PUSH_TURN_MAX_RAD,
    on_table_tolerance_m: float = ON_TABLE_TOLERANCE_M,
) -> Verdict:
    """Judge an execution (module docstring). `final_region` is the slide's target region of
    object-centre positions; without one a slide is judged by the on-table test alone."""
    reasons: list[str] = []
    slide_ok, slip_mm, slide_xy = _slide(record, final_region, on_table_tolerance_m, reasons)

    rest_z = float(record.rest_pose[2])
    hold = record.hold
    start_z = float(hold.object_pose[0, 2])
    lift_height = start_z - rest_z
    lifted = lift_height >= lift_min_m
    drop = max(0.0, start_z - float(np.min(hold.object_pose[:, 2])))
    if not lifted:
        touched = any(int(np.max(p.hand_contacts, initial=0)) > 0 for p in record.phases)
        why = "" if touched else "; the hand never touched it"
        reasons.append(f"lifted: the object rose {lift_height * 100:.1f} cm above its resting height (needs {lift_min_m * 100:.0f} cm){why}")
    held = lifted and drop <= drop_max_m and record.stopped_after is None
    if lifted and record.stopped_after is not None:
        reasons.append(f"held: execution was stopped after phase '{record.stopped_after}', before the hold")
    elif lifted and not held:
        reasons.append(f"held: the object dropped {drop * 100:.1f} cm during the {hold.sim_s:.1f} s hold (limit {drop_max_m * 100:.0f} cm)")
    disturbance_ok = _disturbance(record, push_move_max_m, push_turn_max_rad, reasons)
    success = lifted and held and slide_ok is not False
    return Verdict(
        success=success, slide_ok=slide_ok, slide_slip_mm=slip_mm, slide_final_xy=slide_xy,
        lifted=lifted, held=held, lift_height_m=lift_height, hold_drop_m=drop,
        disturbance_ok=disturbance_ok, disturbances=record.disturbances,
        object_final_pose=record.final_pose, reasons=tuple(reasons),
    )
