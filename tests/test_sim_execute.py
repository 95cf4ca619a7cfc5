"""Open-loop execution in MuJoCo: real grasps lift, misses do not, runs repeat, bad plans are refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pregrasp.errors import PlanError, PregraspInputError
from pregrasp.motion.trajectory import JointTrajectory
from pregrasp.sim.execute import (RECORD_DT, Disturbance, Phase, StillObject, commanded_state, execute, max_window_change,
                                  tendon_plays, validate_plan)
from pregrasp.sim.judge import judge
from pregrasp.world.kinematics import SceneQuery
from tests import sim_fixtures


# --------------------------------------------------------------------------------------------
# A real grasp


def test_reference_pinch_grasp_lifts_and_holds_the_stapler():
    record = sim_fixtures.grasp_record()
    verdict = judge(record)
    assert verdict.lifted and verdict.held and verdict.success, verdict.reasons
    assert verdict.lift_height_m >= 0.10
    assert verdict.hold_drop_m < 0.005
    assert verdict.slide_ok is None  # no slide in this plan
    assert all(r.startswith("disturbance_ok") for r in verdict.reasons)
    hold = record.hold
    assert hold.sim_s == pytest.approx(2.0)
    assert int(hold.pad_contacts.min()) >= 3  # thumb and at least two fingertips all through the hold
    weight = record.object_mass * 9.81
    assert float(hold.normal_force.min()) > weight  # μ = 1: the grip carries the weight by friction
    lift = record.phases_of_kind("lift")[0]
    palm_rise = lift.palm_final[2] - lift.palm_pose[0, 2]
    object_rise = lift.object_final[2] - lift.object_pose[0, 2]
    # it rose with the hand; ~1 cm less because the wrist servos (kp 5) sag ~0.08 rad under it
    assert palm_rise - 0.015 < object_rise <= palm_rise + 0.002


def test_pushes_of_ten_times_the_weight_break_the_grasp_but_one_weight_does_not():
    """The stricter push test: the Shadow Hand's servos (kp 5, ≤ 0.9 N m per finger joint) grip
    the 0.4 kg stapler with ~20 N, so 39 N pushes throw it out of the hand in every direction;
    pushes of its own weight move it ~1–2 cm and turn it ≤ 6°."""
    record = sim_fixtures.grasp_record()
    assert len(record.disturbances) == 6
    assert {t.direction for t in record.disturbances} == {"+x", "-x", "+y", "-y", "+z", "-z"}
    for trial in record.disturbances:
        assert trial.force_n == pytest.approx(10 * record.object_mass * 9.81)
        assert trial.max_displacement_m >= 0.05 or trial.max_rotation_rad >= math.radians(15)
        assert trial.stopped  # stopped at the judge's limits: the rest of the push cannot undo it
    assert judge(record).disturbance_ok is False

    plan = sim_fixtures.grasp_plan()
    gentle = execute(sim_fixtures.stapler_scene(), plan.phases, plan.initial_q, plan.object_pose,
                     disturbance=Disturbance(factor=1.0))
    verdict = judge(gentle)
    assert verdict.disturbance_ok is True, verdict.reasons
    assert not any(t.stopped for t in gentle.disturbances)
    assert max(t.max_displacement_m for t in gentle.disturbances) < 0.035


def test_fingers_closing_on_air_do_not_lift():
    """The same plan with the hand 5 cm higher: the fingers do exactly what they did, 1.5–2 cm
    above the stapler; nothing may be lifted."""
    scene = sim_fixtures.stapler_scene()
    plan = sim_fixtures.air_plan()
    query = SceneQuery(scene)
    q = plan.initial_q.copy()
    index = {n: i for i, n in enumerate(scene.joint_names)}
    for phase in plan.phases[:3]:
        for name, value in zip(phase.trajectory.joint_names, phase.trajectory.positions[-1]):
            q[index[name]] = value
    query.set_configuration(q, plan.object_pose)
    gap = min(query.geom_distance(g, 0.3)[0] for g in query.hand_geoms("right"))
    assert gap > 0.015
    record = sim_fixtures.air_record()
    assert all(int(p.hand_contacts.max()) == 0 for p in record.phases)
    verdict = judge(record)
    assert not verdict.lifted and not verdict.held and not verdict.success
    assert any(r.startswith("lifted:") and "never touched" in r for r in verdict.reasons)
    assert verdict.disturbance_ok is None and record.disturbance_skipped


def test_execution_is_deterministic():
    scene = sim_fixtures.stapler_scene()
    plan = sim_fixtures.grasp_plan()
    first = sim_fixtures.grasp_record()
    second = execute(scene, plan.phases, plan.initial_q, plan.object_pose)
    assert np.array_equal(first.final_pose, second.final_pose)
    for a, b in zip((first.settle, *first.phases, first.hold), (second.settle, *second.phases, second.hold)):
        assert np.array_equal(a.object_pose, b.object_pose)
        assert np.array_equal(a.palm_pose, b.palm_pose)
        assert np.array_equal(a.normal_force, b.normal_force)
    assert first.disturbances == second.disturbances
    v1, v2 = judge(first), judge(second)
    assert v1.to_dict() == v2.to_dict()


def test_a_stop_after_a_phase_ends_the_execution_and_is_never_held():
    """`stop` (the planner's physics check: a lift that left the object on the table) ends the
    execution after that phase: no later phases, no hold, no pushes; the judge cannot call it held."""
    scene = sim_fixtures.stapler_scene()
    plan = sim_fixtures.air_plan()
    seen = []

    def stop(phase, rest):
        seen.append((phase.name, float(rest[2])))
        return phase.name == plan.phases[-1].name and phase.object_final[2] - rest[2] < 0.10

    record = execute(scene, plan.phases, plan.initial_q, plan.object_pose, stop=stop)
    assert [name for name, _ in seen] == [p.name for p in plan.phases]
    assert all(z == pytest.approx(record.rest_pose[2]) for _, z in seen)
    assert record.stopped_after == plan.phases[-1].name
    assert record.hold.sim_s == 0.0 and record.disturbances == ()
    verdict = judge(record)
    assert not verdict.lifted and not verdict.held and not verdict.success
    full = sim_fixtures.air_record()  # without the stop: the same phases, bit for bit
    assert np.array_equal(full.phases[-1].object_pose, record.phases[-1].object_pose)

    early = execute(scene, plan.phases, plan.initial_q, plan.object_pose, hold_s=0.5, disturbance=None,
                    stop=lambda phase, rest: phase.name == plan.phases[0].name)
    assert len(early.phases) == 1 and early.stopped_after == plan.phases[0].name
    assert any(r.startswith("held:") for r in judge(early).reasons) or not judge(early).lifted


def test_a_watch_ends_the_execution_at_the_sample_it_fires_on():
    """`watch` (the planner's physics check: a lift in which the object falls behind the palm)
    sees every recorded sample with the phase name and the object's and palm's poses, and ends
    the execution at the first that it returns True for: that phase's record stops there, the
    same bit for bit as far as it goes, with no later phases, no hold and no pushes."""
    scene = sim_fixtures.stapler_scene()
    plan = sim_fixtures.air_plan()
    full = sim_fixtures.air_record()
    last = plan.phases[-1].name
    seen = []

    def watch(name, obj, palm):
        seen.append(name)
        assert obj.shape == (7,) and palm.shape == (7,)
        return name == last and len([n for n in seen if n == last]) == 5

    record = execute(scene, plan.phases, plan.initial_q, plan.object_pose, watch=watch)
    assert record.stopped_after == last and len(record.phases) == len(plan.phases)
    cut = record.phases[-1]
    assert len(cut.times) == 6  # the phase's first sample and the five it watched
    assert cut.times[-1] == pytest.approx(cut.times[0] + 5 * RECORD_DT)
    assert np.array_equal(cut.object_pose, full.phases[-1].object_pose[:6])
    assert np.array_equal(cut.palm_pose, full.phases[-1].palm_pose[:6])
    assert record.hold.sim_s == 0.0 and record.disturbances == ()
    assert set(seen) == {p.name for p in plan.phases if p.trajectory.duration > 0}


def test_a_hold_until_still_ends_once_the_object_rests_where_a_whole_hold_leaves_it():
    """`hold_until_still` (the planner's slides in physics: where the object comes to rest): the
    hand closes in the air above the stapler, which lies still all along, so the hold ends after
    `StillObject`'s 0.2 s window, at the same pose as a whole 2 s hold (the air record's); asked
    beside a disturbance test, which starts from the end of a whole hold, it is refused."""
    scene = sim_fixtures.stapler_scene()
    plan = sim_fixtures.air_plan()
    full = sim_fixtures.air_record()
    assert full.hold.sim_s == pytest.approx(2.0)
    record = execute(scene, plan.phases, plan.initial_q, plan.object_pose, hold_s=2.0, hold_until_still=True, disturbance=None)
    assert record.hold.sim_s == pytest.approx(StillObject().window_s, abs=1.5 * RECORD_DT)
    assert record.stopped_after is None
    assert np.allclose(record.hold.object_final, full.hold.object_final, atol=1e-5)
    with pytest.raises(PlanError, match="hold_until_still"):
        execute(scene, plan.phases, plan.initial_q, plan.object_pose, hold_until_still=True)


def test_a_rest_phase_ends_once_the_object_is_still_and_the_plan_goes_on():
    """A "rest" phase (the closed loop's wait after a slide) ends after `StillObject`'s window
    when the object lies still, not after its 2 s, and unlike a `watch` the execution goes on:
    every later phase and the whole hold run."""
    scene = sim_fixtures.stapler_scene()
    plan = sim_fixtures.air_plan()
    first = plan.phases[0].trajectory
    held = JointTrajectory.from_samples(first.joint_names, np.repeat(first.end[None, :], 2, axis=0), 2.0)
    phases = [plan.phases[0], Phase("rest after slide", "rest", held), *plan.phases[1:]]
    record = execute(scene, phases, plan.initial_q, plan.object_pose, disturbance=None)
    rest = record.phases[1]
    assert rest.kind == "rest"
    assert rest.sim_s == pytest.approx(StillObject().window_s, abs=1.5 * RECORD_DT)
    assert [p.name for p in record.phases] == [p.name for p in phases]
    assert record.stopped_after is None and record.hold.sim_s == pytest.approx(2.0)


def test_still_object_waits_for_a_window_without_motion():
    """`StillObject` on hand-made samples 10 ms apart: a pose creeping 1.5 mm/s is not still, one
    turning 2°/s is not, one that has stopped is once a whole 0.2 s window lies behind it."""
    def poses(step, turn=0.0):
        return [np.array([0.5 + k * step, 0.0, 0.8, math.cos(k * turn / 2), 0.0, 0.0, math.sin(k * turn / 2)]) for k in range(40)]

    creeping, turning, still = poses(1.5e-5), poses(0.0, math.radians(0.02)), poses(0.0)
    for samples, expected in ((creeping, None), (turning, None), (still, 20)):
        watch = StillObject()
        verdicts = [watch("hold", p, p) for p in samples]
        assert (verdicts.index(True) if True in verdicts else None) == expected


# --------------------------------------------------------------------------------------------
# What a record holds


def test_record_layout():
    record = sim_fixtures.grasp_record()
    plan = sim_fixtures.grasp_plan()
    assert [p.name for p in record.phases] == [p.name for p in plan.phases]
    assert record.settle.kind == "settle" and record.hold.kind == "hold"
    t = 0.0
    for phase, source in zip((record.settle, *record.phases, record.hold), (None, *plan.phases, None)):
        assert phase.t_start == pytest.approx(t, abs=1e-9)
        if source is not None:
            assert phase.sim_s == pytest.approx(source.trajectory.duration, abs=1e-3)
        steps = np.diff(phase.times)
        assert np.all(steps > 0) and np.all(steps <= RECORD_DT + 1e-9)
        assert np.allclose(np.linalg.norm(phase.object_pose[:, 3:], axis=1), 1.0)
        assert np.allclose(np.linalg.norm(phase.palm_pose[:, 3:], axis=1), 1.0)
        assert np.all(phase.pad_contacts <= 5) and np.all(phase.pad_contacts <= phase.hand_contacts)
        assert np.all((phase.normal_force > 0) == (phase.hand_contacts > 0))
        t = phase.t_end
    assert record.sim_s == pytest.approx(t)
    assert record.rest_pose[2] == pytest.approx(0.72 + 0.03, abs=1e-3)  # the stapler rests on the table
    assert record.wall_s < 5.0  # keep one execution within budget


def test_unnamed_joints_hold_and_coupled_followers_are_not_commanded():
    """A phase moving one arm joint: every other joint keeps its command; a value given for a
    finger's coupled J0 is ignored (it has no servo; it follows its J1 through the tendon)."""
    scene = sim_fixtures.stapler_scene()
    robot = scene.robot
    q0 = scene.home_configuration()
    index = {n: i for i, n in enumerate(scene.joint_names)}
    moving = robot.arm_joints("right")[0]
    follower = robot.hand_joint("right", "FFJ0")
    times = np.linspace(0.0, 0.4, 41)
    positions = np.column_stack([q0[index[moving]] + 0.1 * times / 0.4, np.full(41, 1.0)])
    phase = Phase("turn", "move", JointTrajectory((moving, follower), times, positions))
    seen: list[np.ndarray] = []
    from pregrasp.sim.physics import physics_model
    model = physics_model(scene)
    adr = {n: model.jnt_qposadr[model.joint(n).id] for n in scene.joint_names}
    execute(scene, [phase], q0, sim_fixtures.grasp_plan().object_pose, settle_s=0.05, hold_s=0.3, disturbance=None,
            observer=lambda name, data: seen.append(np.array([data.qpos[adr[n]] for n in scene.joint_names])))
    final = seen[-1]
    assert final[index[moving]] == pytest.approx(q0[index[moving]] + 0.1, abs=0.01)
    others = [i for n, i in index.items() if n not in (moving, follower)]
    assert np.max(np.abs(final[others] - q0[others])) < 0.02
    assert abs(final[index[follower]]) < 0.2  # not driven to 1.0: J1 stayed at 0


def test_tendon_plays_are_the_shadow_hands_j0_to_j1_couplings():
    scene = sim_fixtures.stapler_scene()
    plays = tendon_plays(scene)
    names = scene.joint_names
    pairs = {(names[p.follower].split(":")[-1], names[p.leader].split(":")[-1]) for p in plays}
    assert pairs == {(f"{f}J0", f"{f}J1") for f in ("FF", "MF", "RF", "LF")}
    assert len(plays) == 4 * len(scene.robot.sides)
    play = plays[0]
    # 0.00705 q_J0 - 0.00805 q_J1 within +-1 mm: with J1 at 0.45, J0 lies in [0.3720, 0.6557]
    assert (play.c_follower, play.c_leader, play.low, play.high) == pytest.approx((0.00705, -0.00805, -0.001, 0.001))
    assert play.dragged(0.0, 0.45) == pytest.approx((0.00805 * 0.45 - 0.001) / 0.00705)  # dragged up to the play's end
    assert play.dragged(0.5, 0.45) == 0.5  # inside the play: stays
    assert play.dragged(0.9, 0.45) == pytest.approx((0.00805 * 0.45 + 0.001) / 0.00705)


def test_commanded_state_drags_followers_by_their_leaders_and_matches_physics():
    """Flex every right finger's J1 from 0 to 0.9 and back to 0.3: J0 trails at the play's lower
    end, then at its upper end (0.3 x 0.00805 / 0.00705 + 0.142 = 0.484, not the nominal 0.343);
    the simulated hand's J0 ends within 10 mrad of that."""
    scene = sim_fixtures.stapler_scene()
    robot = scene.robot
    q0 = scene.home_configuration()
    index = {n: i for i, n in enumerate(scene.joint_names)}
    leaders = [robot.hand_joint("right", f"{f}J1") for f in ("FF", "MF", "RF", "LF")]
    followers = [robot.hand_joint("right", f"{f}J0") for f in ("FF", "MF", "RF", "LF")]
    names = tuple(leaders + followers)
    ratio = 0.00805 / 0.00705
    flex = JointTrajectory.from_samples(names, np.array([[0.0] * 4 + [0.0] * 4, [0.9] * 4 + [0.9 * ratio] * 4]), 1.0)
    unflex = JointTrajectory.from_samples(names, np.array([[0.9] * 4 + [0.9 * ratio] * 4, [0.3] * 4 + [0.3 * ratio] * 4]), 1.0)
    q = commanded_state(scene, q0, [flex])
    assert q[[index[n] for n in leaders]] == pytest.approx([0.9] * 4)
    assert q[[index[n] for n in followers]] == pytest.approx([(0.00805 * 0.9 - 0.001) / 0.00705] * 4)
    q = commanded_state(scene, q, [unflex])
    expected = (0.00805 * 0.3 + 0.001) / 0.00705
    assert q[[index[n] for n in followers]] == pytest.approx([expected] * 4)
    assert expected - 0.3 * ratio > 0.1  # the nominal coupled value would be this far off
    from pregrasp.sim.physics import physics_model
    model = physics_model(scene)
    adr = [model.jnt_qposadr[model.joint(n).id] for n in followers]
    seen: list[np.ndarray] = []
    phases = [Phase("flex", "preshape", flex), Phase("unflex", "preshape", unflex)]
    execute(scene, phases, q0, sim_fixtures.grasp_plan().object_pose, settle_s=0.05, hold_s=0.5, disturbance=None,
            observer=lambda name, data: seen.append(data.qpos[adr].copy()))
    assert np.max(np.abs(seen[-1] - expected)) < 0.01


# --------------------------------------------------------------------------------------------
# Plans refused before anything runs


def _phase(names, positions, times=None, kind="approach", name="p"):
    positions = np.atleast_2d(np.asarray(positions, dtype=float))
    times = np.linspace(0.0, 1.0, len(positions)) if times is None else np.asarray(times, dtype=float)
    return Phase(name, kind, JointTrajectory(tuple(names), times, positions))


def _refused(phases, match, q0=None):
    scene = sim_fixtures.stapler_scene()
    q0 = scene.home_configuration() if q0 is None else q0
    calls: list[str] = []
    with pytest.raises(PlanError, match=match):
        execute(scene, phases, q0, sim_fixtures.grasp_plan().object_pose, observer=lambda name, data: calls.append(name))
    assert calls == []  # nothing was stepped


def test_unknown_joint_is_refused_with_its_name():
    scene = sim_fixtures.stapler_scene()
    joint = scene.robot.arm_joints("right")[0]
    _refused([_phase([joint + "x"], [[0.0], [0.0]])], r"joint 'right/robot:panda0_joint1x' is not in the scene.*did you mean")


def test_a_jump_inside_a_trajectory_is_refused():
    scene = sim_fixtures.stapler_scene()
    joint = scene.robot.arm_joints("right")[0]
    q0 = scene.home_configuration()[0]
    times = [0.0, 0.5, 0.505, 1.0]
    _refused([_phase([joint], [[q0], [q0], [q0 + 0.3], [q0 + 0.3]], times)], r"moves 0\.3 rad within 10 ms")


def test_a_jump_between_phases_is_refused():
    scene = sim_fixtures.stapler_scene()
    joint = scene.robot.arm_joints("right")[0]
    q0 = scene.home_configuration()[0]
    first = _phase([joint], [[q0], [q0 + 0.1]], name="one")
    second = _phase([joint], [[q0 + 0.6], [q0 + 0.6]], name="two")
    _refused([first, second], r"phase 'two'.*starts 0\.5 rad away")


def test_non_finite_values_are_refused():
    scene = sim_fixtures.stapler_scene()
    joint = scene.robot.arm_joints("right")[0]
    data = {"name": "p", "kind": "lift", "trajectory": {"joint_names": [joint], "times": [0.0, 1.0], "positions": [[0.0], [float("nan")]]}}
    with pytest.raises(PlanError, match="finite"):
        Phase.from_dict(data)
    q0 = scene.home_configuration()
    q0[3] = float("inf")
    _refused([_phase([joint], [[0.0], [0.0]])], "initial_q", q0=q0)


def test_other_bad_plans_are_refused():
    scene = sim_fixtures.stapler_scene()
    joint = scene.robot.arm_joints("right")[0]
    with pytest.raises(PlanError, match="kind 'teleport'"):
        _phase([joint], [[0.0], [0.0]], kind="teleport")
    _refused([], "non-empty list of phases")
    _refused([_phase([joint], [[0.0], [0.0]])], "initial_q must have one value per scene joint", q0=np.zeros(3))
    assert issubclass(PlanError, PregraspInputError) and issubclass(PlanError, ValueError)


def test_slow_large_motions_pass_and_the_window_check_is_exact():
    scene = sim_fixtures.stapler_scene()
    joint = scene.robot.arm_joints("right")[0]
    q0 = scene.home_configuration()
    slow = _phase([joint], [[q0[0]], [q0[0] + 1.0]], times=[0.0, 1.0])  # 1 rad/s: 0.01 rad per 10 ms
    assert len(validate_plan(scene, [slow], q0)) == 1
    # many small steps that add up to 0.25 rad within 10 ms are a jump, one sample at a time
    times = np.linspace(0.0, 0.01, 11)
    steps = _phase([joint], np.linspace(0.0, 0.25, 11)[:, None], times=times).trajectory
    change, column, _ = max_window_change(steps)
    assert change == pytest.approx(0.25) and column == 0


def test_an_execution_resumed_from_the_state_cache_is_the_same_bit_for_bit():
    """`StateCache`: a second execution that begins with the same settle and phases resumes
    after them; its record equals a fresh one's, and one that differs from the start is not resumed."""
    from pregrasp.sim.execute import StateCache

    scene = sim_fixtures.stapler_scene()
    plan = sim_fixtures.air_plan()
    cache = StateCache()
    fresh = execute(scene, plan.phases, plan.initial_q, plan.object_pose, hold_s=0.3, disturbance=None)
    first = execute(scene, plan.phases[:-1], plan.initial_q, plan.object_pose, hold_s=0.3, disturbance=None, cache=cache)
    assert cache.hits == 0
    again = execute(scene, plan.phases, plan.initial_q, plan.object_pose, hold_s=0.3, disturbance=None, cache=cache)
    assert cache.hits == 1
    for a, b in zip((fresh.settle, *fresh.phases, fresh.hold), (again.settle, *again.phases, again.hold)):
        assert a.name == b.name
        assert np.array_equal(a.object_pose, b.object_pose) and np.array_equal(a.palm_pose, b.palm_pose)
        assert np.array_equal(a.normal_force, b.normal_force) and np.array_equal(a.hand_contacts, b.hand_contacts)
    assert first.phases[0].object_pose is again.phases[0].object_pose  # resumed, not simulated
    execute(scene, plan.phases, plan.initial_q, plan.object_pose, settle_s=0.2, hold_s=0.3, disturbance=None, cache=cache)
    assert cache.hits == 1  # another settle: nothing to resume


def test_a_full_state_cache_writes_over_its_oldest_state_and_resumes_the_same():
    """A cache one state too small for two executions: the second's states are written into the
    `MjData` of the first's it evicts (`StateCache.put`), and an execution resumed from them
    still equals a fresh one bit for bit."""
    from pregrasp.sim.execute import StateCache

    scene = sim_fixtures.stapler_scene()
    plan = sim_fixtures.air_plan()
    cache = StateCache(size=len(plan.phases))
    other = dict(settle_s=0.2, hold_s=0.3, disturbance=None, cache=cache)
    execute(scene, plan.phases, plan.initial_q, plan.object_pose, **other)  # settle + phases: one state too many
    held = [state for _, state, _, _ in cache._states.values()]
    execute(scene, plan.phases[:-1], plan.initial_q, plan.object_pose, hold_s=0.3, disturbance=None, cache=cache)
    mine = [state for _, state, _, _ in cache._states.values()]
    assert len(mine) == len(plan.phases) and sum(any(m is h for h in held) for m in mine) >= len(plan.phases) - 1  # reused
    again = execute(scene, plan.phases, plan.initial_q, plan.object_pose, hold_s=0.3, disturbance=None, cache=cache)
    assert cache.hits == 1
    fresh = execute(scene, plan.phases, plan.initial_q, plan.object_pose, hold_s=0.3, disturbance=None)
    for a, b in zip((fresh.settle, *fresh.phases, fresh.hold), (again.settle, *again.phases, again.hold)):
        assert np.array_equal(a.object_pose, b.object_pose) and np.array_equal(a.palm_pose, b.palm_pose)
        assert np.array_equal(a.normal_force, b.normal_force) and np.array_equal(a.hand_contacts, b.hand_contacts)


# --------------------------------------------------------------------------------------------
# Arms that stand still are left out of the physics


def test_scene_with_sides_keeps_one_arm_with_the_same_names():
    from pregrasp.world.scene import scene_with_sides

    scene = sim_fixtures.stapler_scene()
    right = scene_with_sides(scene, ("right",))
    assert right.robot.sides == ("right",) and right.object is scene.object and right.table == scene.table
    assert right.joint_names == tuple(n for n in scene.joint_names if n.startswith("right/"))
    assert right.model.nv == scene.model.nv - len(scene.robot.arm_joints("left")) - len(scene.robot.hand_joints("left"))
    for name in right.joint_names:  # the same joints, ranges and servos
        assert np.array_equal(right.model.joint(name).range, scene.model.joint(name).range)
    assert scene_with_sides(scene, ("right",)) is right  # cached
    assert scene_with_sides(scene, scene.robot.sides) is scene
    for bad in ((), ("middle",)):
        with pytest.raises(ValueError, match="sides must be"):
            scene_with_sides(scene, bad)


def test_idle_sides_are_those_no_phase_moves():
    from pregrasp.sim.execute import idle_sides

    scene = sim_fixtures.stapler_scene()
    plan = sim_fixtures.grasp_plan()
    q0 = np.asarray(plan.initial_q, dtype=float)
    compiled = validate_plan(scene, plan.phases, q0)
    assert idle_sides(scene, compiled, q0) == ("left",)
    left = scene.robot.arm_joints("left")[0]
    index = scene.joint_names.index(left)
    wave = _phase([left], [[q0[index]], [q0[index] + 0.1]], kind="move", name="left arm moves")
    assert idle_sides(scene, validate_plan(scene, [*plan.phases, wave], q0), q0) == ()


def test_dropping_the_idle_arm_changes_the_outcome_only_by_round_off():
    """The stapler's reference pinch grasp (right hand), with and without the left arm in the
    physics model: the same verdict, poses within 0.5 mm, and the dropped model is smaller."""
    scene = sim_fixtures.stapler_scene()
    plan = sim_fixtures.grasp_plan()
    dropped = sim_fixtures.grasp_record()  # drop_idle_arms is the default
    full = execute(scene, plan.phases, plan.initial_q, plan.object_pose, drop_idle_arms=False)
    assert judge(dropped).to_dict()["success"] and judge(full).to_dict()["success"]
    assert [r.name for r in dropped.phases] == [r.name for r in full.phases]
    for a, b in zip((dropped.settle, *dropped.phases, dropped.hold), (full.settle, *full.phases, full.hold)):
        assert np.max(np.abs(a.object_pose[-1, :3] - b.object_pose[-1, :3])) < 5e-4
        assert np.max(np.abs(a.palm_pose[-1, :3] - b.palm_pose[-1, :3])) < 5e-4
    for a, b in zip(dropped.disturbances, full.disturbances):
        assert a.direction == b.direction and abs(a.max_displacement_m - b.max_displacement_m) < 2e-3


def test_a_replan_that_moves_the_idle_arm_goes_on_with_every_arm():
    """Execution starts without the left arm; after the first phase a re-planner adds a motion
    of it: from there the full model runs on (the left joint follows its command), observers
    always see the scene's layout, and the outcome equals that of the full model throughout."""
    scene = sim_fixtures.stapler_scene()
    plan = sim_fixtures.grasp_plan()
    q0 = np.asarray(plan.initial_q, dtype=float)
    left = scene.robot.arm_joints("left")[0]
    index = scene.joint_names.index(left)
    adr = scene.model.jnt_qposadr[scene.model.joint(left).id]
    wave = _phase([left], [[q0[index]], [q0[index] + 0.1]], kind="move", name="left arm moves")
    seen: list[tuple[str, float]] = []

    def observer(name, data):
        seen.append((name, float(data.qpos[adr])))

    def replan(record, data, command):
        assert len(data.qpos) == scene.model.nq  # the scene's layout, with or without the left arm
        return [*plan.phases[1:], wave] if record.name == plan.phases[0].name else None

    runs = {drop: execute(scene, plan.phases, q0, plan.object_pose, disturbance=None, replan=replan,
                          observer=observer if drop else None, drop_idle_arms=drop) for drop in (True, False)}
    a, b = runs[True], runs[False]
    assert [r.name for r in a.phases] == [r.name for r in b.phases] == [*(p.name for p in plan.phases), "left arm moves"]
    assert np.max(np.abs(a.hold.object_final[:3] - b.hold.object_final[:3])) < 1e-3
    assert judge(a).lifted == judge(b).lifted
    first = [name for name, _ in seen].index("left arm moves")
    before = [q for _, q in seen[:first]]
    assert all(q == q0[index] for name, q in seen if name == plan.phases[0].name)  # left out: at its command
    assert max(abs(q - q0[index]) for q in before) < 1e-4  # in physics from the re-plan on: its servo holds it
    assert seen[-1][1] == pytest.approx(q0[index] + 0.1, abs=0.02)  # then it moved, in physics
