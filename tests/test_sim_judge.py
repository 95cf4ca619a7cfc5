"""The judge: slides in and out of their region, lifts, holds, drops, pushes; it must be able to say no."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pregrasp.sim.execute import DisturbanceTrial, ExecutionRecord, PhaseRecord
from pregrasp.sim.judge import Rectangle, judge
from pregrasp.sim.physics import DEFAULT_SETTINGS
from pregrasp.world.scene import Table
from tests import sim_fixtures

REST = np.array([0.6, -0.3, 0.75, 1.0, 0.0, 0.0, 0.0])


# --------------------------------------------------------------------------------------------
# A real slide: four pads drag a credit card 15 cm toward the table's near edge


def _slide_target() -> tuple[float, float]:
    pose = sim_fixtures.slide_plan().object_pose
    return pose.x - 0.15, pose.y


def test_pads_drag_a_card_into_its_region_with_little_slip():
    record = sim_fixtures.slide_record()
    tx, ty = _slide_target()
    verdict = judge(record, Rectangle(tx - 0.02, tx + 0.02, ty - 0.02, ty + 0.02))
    assert verdict.slide_ok is True, verdict.reasons
    assert verdict.slide_slip_mm is not None and verdict.slide_slip_mm < 10.0
    slide = record.phases_of_kind("slide")[0]
    assert int(slide.pad_contacts.max()) == 4  # all four fingertips on the card
    moved = slide.object_final[:2] - slide.object_pose[0, :2]
    assert moved[0] < -0.13 and abs(moved[1]) < 0.01
    assert abs(slide.object_final[2] - record.rest_pose[2]) < 5e-4  # still flat on the table
    # the plan slides and never lifts: not a success, and the judge says why
    assert not verdict.success and not verdict.lifted
    assert any(r.startswith("lifted:") for r in verdict.reasons)


def test_a_region_the_card_did_not_reach_fails_the_slide():
    record = sim_fixtures.slide_record()
    tx, ty = _slide_target()
    short = Rectangle(tx + 0.05, tx + 0.10, ty - 0.02, ty + 0.02)  # 5–10 cm short of the target
    verdict = judge(record, short)
    assert verdict.slide_ok is False
    assert any("outside the final region" in r for r in verdict.reasons)
    # a callable region works the same way
    assert judge(record, lambda xy: bool(xy[0] < tx + 0.02)).slide_ok is True
    assert judge(record, lambda xy: False).slide_ok is False


# --------------------------------------------------------------------------------------------
# Judging synthetic records (no physics): every check can fail


def _phase(kind: str, z: np.ndarray, xy: np.ndarray | None = None, palm_dx: float = 0.0, t0: float = 0.0,
           contacts: int = 4) -> PhaseRecord:
    n = len(z)
    xy = np.tile(REST[:2], (n, 1)) if xy is None else xy
    obj = np.column_stack([xy, z, np.tile(REST[3:], (n, 1))])
    palm = obj.copy()
    palm[:, 0] += np.linspace(0.0, palm_dx, n) - (xy[:, 0] - xy[0, 0])
    palm[:, 2] += 0.08
    return PhaseRecord(
        name=kind, kind=kind, side="right", t_start=t0, t_end=t0 + 0.01 * (n - 1), wall_s=0.0,
        times=t0 + 0.01 * np.arange(n), object_pose=obj, palm_pose=palm,
        pad_contacts=np.full(n, contacts), hand_contacts=np.full(n, contacts), normal_force=np.full(n, 10.0 if contacts else 0.0),
    )


def _record(phases: tuple[PhaseRecord, ...], hold_z: np.ndarray, trials: tuple[DisturbanceTrial, ...] = ()) -> ExecutionRecord:
    settle = _phase("settle", np.full(3, REST[2]), contacts=0)
    hold = _phase("hold", hold_z, xy=np.tile(phases[-1].object_final[:2], (len(hold_z), 1)))
    return ExecutionRecord(
        settle=settle, phases=phases, hold=hold, disturbances=trials, disturbance_skipped=None,
        rest_pose=REST.copy(), object_mass=0.4, object_extents=np.array([0.04, 0.2, 0.06]), table=Table(),
        settings=DEFAULT_SETTINGS, sim_s=0.0, wall_s=0.0, wall_s_disturbance=0.0,
    )


def _lift(height: float = 0.14) -> PhaseRecord:
    return _phase("lift", REST[2] + np.linspace(0.0, height, 50))


def _trial(direction: str, moved: float, turned_deg: float) -> DisturbanceTrial:
    return DisturbanceTrial(direction=direction, force_n=39.2, push_s=0.5, relax_s=0.2, max_displacement_m=moved,
                            max_rotation_rad=math.radians(turned_deg), final_displacement_m=moved,
                            final_rotation_rad=math.radians(turned_deg), final_hand_contacts=4)


def test_lift_and_hold_pass_when_the_object_stays_up():
    up = REST[2] + 0.14
    verdict = judge(_record((_lift(),), np.full(200, up) - np.linspace(0.0, 0.015, 200)))
    assert verdict.lifted and verdict.held and verdict.success and verdict.reasons == ()
    assert verdict.lift_height_m == pytest.approx(0.14)
    assert verdict.hold_drop_m == pytest.approx(0.015)
    assert verdict.slide_ok is None and verdict.disturbance_ok is None


def test_a_drop_during_the_hold_fails_held():
    up = REST[2] + 0.14
    hold_z = np.concatenate([np.full(100, up), np.full(100, up - 0.03)])  # slips 3 cm in the hand
    verdict = judge(_record((_lift(),), hold_z))
    assert verdict.lifted and not verdict.held and not verdict.success
    assert any(r.startswith("held:") and "3.0 cm" in r for r in verdict.reasons)


def test_a_low_lift_fails_lifted():
    verdict = judge(_record((_lift(0.09),), np.full(50, REST[2] + 0.09)))
    assert not verdict.lifted and not verdict.held and not verdict.success
    assert any(r.startswith("lifted:") and "9.0 cm" in r for r in verdict.reasons)


def test_a_slide_off_the_table_or_tipped_over_fails():
    n = 50
    table = Table()
    # dragged over the near edge: its centre ends off the table top
    xy = np.column_stack([np.linspace(REST[0], table.near_edge_x - 0.01, n), np.full(n, REST[1])])
    off = _phase("slide", np.full(n, REST[2]), xy=xy, palm_dx=xy[-1, 0] - xy[0, 0])
    verdict = judge(_record((off, _lift()), np.full(50, REST[2] + 0.14)), Rectangle(0.0, 1.0, -1.0, 1.0))
    assert verdict.slide_ok is False and not verdict.success
    assert any("off the table top" in r for r in verdict.reasons)
    # centre still over the table but 2 cm low: it has tipped over the edge
    xy = np.column_stack([np.linspace(REST[0], table.near_edge_x + 0.01, n), np.full(n, REST[1])])
    tipped = _phase("slide", np.linspace(REST[2], REST[2] - 0.02, n), xy=xy, palm_dx=xy[-1, 0] - xy[0, 0])
    verdict = judge(_record((tipped, _lift()), np.full(50, REST[2] + 0.14)))
    assert verdict.slide_ok is False and any("below its resting height" in r for r in verdict.reasons)


def test_slip_is_the_object_lagging_behind_the_palm():
    n = 50
    xy = np.column_stack([np.linspace(REST[0], REST[0] - 0.12, n), np.full(n, REST[1])])
    slide = _phase("slide", np.full(n, REST[2]), xy=xy, palm_dx=-0.15)  # palm 15 cm, object 12 cm
    verdict = judge(_record((slide, _lift()), np.full(50, REST[2] + 0.14)), Rectangle(0.45, 0.50, -0.32, -0.28))
    assert verdict.slide_slip_mm == pytest.approx(30.0)
    assert verdict.slide_ok is True and verdict.success  # in its region: slip is reported, not judged
    assert verdict.slide_final_xy == pytest.approx((REST[0] - 0.12, REST[1]))


def test_disturbance_limits_are_five_centimetres_and_fifteen_degrees():
    up = np.full(50, REST[2] + 0.14)
    calm = tuple(_trial(d, 0.049, 14.9) for d in ("+x", "-x", "+y", "-y", "+z", "-z"))
    verdict = judge(_record((_lift(),), up, calm))
    assert verdict.disturbance_ok is True and verdict.success
    for bad in (_trial("+z", 0.051, 1.0), _trial("-y", 0.01, 15.1)):
        trials = calm[:-1] + (bad,)
        verdict = judge(_record((_lift(),), up, trials))
        assert verdict.disturbance_ok is False
        assert verdict.success  # the push test is stricter and reported on its own
        assert [r for r in verdict.reasons if r.startswith("disturbance_ok")] and len(verdict.reasons) == 1
        assert bad.direction in verdict.reasons[0]


def test_verdict_is_json_friendly():
    verdict = judge(sim_fixtures.grasp_record())
    text = json.dumps(verdict.to_dict())
    back = json.loads(text)
    assert back["success"] is True and back["lifted"] is True and len(back["disturbances"]) == 6
    assert len(back["object_final_pose"]) == 7


def test_rectangle_checks_its_bounds():
    with pytest.raises(ValueError):
        Rectangle(0.5, 0.4, 0.0, 0.1)
    with pytest.raises(ValueError):
        Rectangle(0.0, float("nan"), 0.0, 0.1)
    assert Rectangle(0.0, 1.0, -1.0, 1.0)(np.array([0.5, 0.0]))
