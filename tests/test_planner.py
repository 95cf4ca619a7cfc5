"""The planner end to end (issue 5): the CD mid-table, a box already in its region, plan files."""

from __future__ import annotations

import json

import numpy as np

import pytest

from pregrasp.cli import main
from pregrasp.knowledge.loader import load_database
from pregrasp.plan import Plan, PlanFileError
from pregrasp.planner import Planner, PlannerConfig, SlideOutcome, let_go_before_end
from pregrasp.sim.execute import PhaseRecord
from pregrasp.world.objects import load_library_object
from pregrasp.world.scene import TablePose, scene_for
from tests import sim_fixtures

CD_MID_TABLE = TablePose(0.75, -0.35, 0.4)


@pytest.fixture(scope="module")
def cd_planner():
    """The paper's planner: kinematic force closure only, no physics check of the grasp (the
    physics-checked planner is tested below and in test_edge_grasp.py)."""
    return Planner(scene_for(load_library_object("cd")), load_database(), PlannerConfig(physics_check=False))


@pytest.fixture(scope="module")
def cd_plan(cd_planner):
    return cd_planner.plan(CD_MID_TABLE, "pregrasp", seed=0)


def test_cd_mid_table_plan_passes_the_physics_check():
    planner = Planner(scene_for(load_library_object("cd")), load_database())
    plan = planner.plan(CD_MID_TABLE, "pregrasp", seed=0)
    assert plan.success, plan.failure


def test_a_slide_that_lands_in_its_region_spends_one_physics_check(monkeypatch):
    """The grasp that kinematics found at the slide's goal is lifted in physics where the slide
    left the object, before any grasp is searched at the goal with physics checks: a food
    container slid into the region in front of the body (protocol pose 2) is planned with one
    check, at its final pose, and passes it (before: one at the goal, then the same grasp at the
    landing)."""
    lifts = []
    lift = Planner._physics_lift

    def recorded(self, builder, initial, hands, object_pose):
        why = lift(self, builder, initial, hands, object_pose)
        lifts.append((object_pose, why))
        return why

    monkeypatch.setattr(Planner, "_physics_lift", recorded)
    planner = Planner(scene_for(load_library_object("food_container")), load_database())
    plan = planner.plan(TablePose(0.4053933723615354, 0.03581470681986376, 0.2605085298868297), "pregrasp", seed=2)
    assert plan.success and plan.slid, plan.failure
    assert plan.stats["physics_slides"] == 1
    assert lifts == [(plan.final_pose, None)]


def test_cd_mid_table_is_slid_to_the_edge_and_grasped(cd_plan):
    assert cd_plan.success, cd_plan.failure
    assert cd_plan.slid and cd_plan.category == "flat" and cd_plan.manipulation == "slide_to_table_edge"
    assert "category_fallback" not in cd_plan.stats  # its own category's templates made the plan
    assert cd_plan.epsilon > 0.0
    region = cd_plan.final_region
    assert region["x_min"] <= cd_plan.final_pose.x <= region["x_max"]
    assert region["y_min"] <= cd_plan.final_pose.y <= region["y_max"]
    # the edge band: the CD overhangs the near table edge (x = 0.30) by 30–45 % of its 12 cm
    overhang = (0.30 - (cd_plan.final_pose.x - 0.06)) / 0.12
    assert 0.29 <= overhang <= 0.46
    kinds = [p.kind for p in cd_plan.phases]
    assert "slide" in kinds and kinds[-1] == "lift"
    for name in ("pregrasp", "grasp", "trajectory", "total"):
        assert cd_plan.timings_s[name] >= 0.0


def test_cd_mid_table_has_no_direct_grasp(cd_planner):
    """The direct baseline fails for reasons from the geometry: a 1.2 mm disc flat on the table
    offers no collision-free force-closure grasp."""
    direct = cd_planner.plan(CD_MID_TABLE, "direct", seed=0)
    assert not direct.success
    assert "no stable, reachable, collision-free grasp" in direct.failure
    assert direct.phases == ()


def test_a_grasp_the_arm_cannot_lift_spends_no_physics_check(cd_planner, monkeypatch):
    import pregrasp.planner as planner_module
    from pregrasp.grasp.search import HandGrasp
    from pregrasp.world.kinematics import Pose

    def cannot_lift(self, hands, object_pose):
        raise planner_module.PlanningFailure("the right arm cannot lift the object 0.13 m")

    monkeypatch.setattr(planner_module._TrajectoryBuilder, "grasp_tail", cannot_lift)
    planner = cd_planner
    planner._reset(planner.home)
    home = dict(zip(planner.scene.joint_names, planner.home))
    q = tuple(home[j] for j in planner.robot.ik_joints("right"))
    hand = HandGrasp("right", Pose(np.zeros(3), np.eye(3)), Pose(np.zeros(3), np.eye(3)), q, q, {}, {})
    assert planner._physics_check((hand,), CD_MID_TABLE) == "cannot lift (IK)"
    assert planner.physics_checks_used == 0  # the plan's physics checks are kept for grasps the arm can lift


def test_a_physics_check_stops_once_its_verdict_is_certain(cd_planner, cd_plan, monkeypatch):
    """The CD plan's edge pinch, checked with the CD 10 cm further onto the table: the fingers
    close on air, the CD stays on the table, so the check ends at the lift (no 2 s hold) with the
    judge's verdict, "not lifted"."""
    import pregrasp.planner as planner_module

    checked = Planner(cd_planner.scene, cd_planner.db)  # a grasp the arm can lift: found with the physics check
    grasp = checked.search_grasp([cd_planner.db.grasp_types[cd_plan.grasp_type]], cd_plan.final_pose)
    assert grasp.success, grasp.reason
    original, ended = planner_module.execute, []

    def recorded(*args, **kwargs):
        record = original(*args, **kwargs)
        ended.append(record.stopped_after)
        return record

    monkeypatch.setattr(planner_module, "execute", recorded)
    planner = Planner(cd_planner.scene, cd_planner.db)
    away = TablePose(cd_plan.final_pose.x + 0.10, cd_plan.final_pose.y, cd_plan.final_pose.yaw)
    assert planner._physics_check(grasp.hands, away) == "not lifted in physics"
    assert ended == ["lift"] and planner.physics_checks_used == 1  # stopped after the lift: no hold


def test_box_already_in_its_region_is_not_slid():
    planner = Planner(scene_for(load_library_object("stapler")), load_database())
    bounds = planner._regions(planner._category(), TablePose(0.5, -0.35, 0.0))["slide_to_right_shoulder"]
    inside = TablePose((bounds.x_min + bounds.x_max) / 2, (bounds.y_min + bounds.y_max) / 2, 0.3)
    plan = planner.plan(inside, "pregrasp", seed=0)
    assert plan.success, plan.failure
    assert not plan.slid and plan.final_pose == inside
    assert "slide" not in [p.kind for p in plan.phases]


def test_narrow_box_is_slid_by_an_adaptation_low_enough_not_to_tip_it():
    """A 20 x 4 x 6 cm stapler left of the body, across the slide toward the right shoulder: the
    best-rated adaptations push at its top, and μ h = 0.4 x 6 cm exceeds 0.8 x its 2 cm half width
    (it would tip); a worse-rated adaptation of the same preshape touches it lower and slides it
    into the region, where it is grasped (both checked in physics by the planner)."""
    planner = Planner(scene_for(load_library_object("stapler")), load_database())
    pose = TablePose(0.405, 0.036, 0.26)
    plan = planner.plan(pose, "pregrasp", seed=0)
    assert plan.success, plan.failure
    assert plan.slid and plan.manipulation == "slide_to_right_shoulder" and plan.category == "light_box"
    assert not plan.stats.get("grasped_in_place") and "category_fallback" not in plan.stats


def test_when_its_own_templates_fail_the_object_is_grasped_where_it_lies_before_other_categories(monkeypatch):
    """Beyond the paper: when the classified category's templates give no plan (here made to fail
    at once), the grasp where the object lies at first is searched with every grasp type before
    any other category's templates are tried: a stapler in front of the body is grasped there."""
    attempts = []

    def fails(self, category, pose, rng, seed, started, tried_in_place, failures, must_slide=False):
        attempts.append(category.name)
        failures.append("made to fail")
        return None

    monkeypatch.setattr(Planner, "_with_category", fails)
    planner = Planner(scene_for(load_library_object("stapler")), load_database())
    plan = planner.plan(TablePose(0.405, 0.036, 0.26), "pregrasp", seed=0)
    assert plan.success, plan.failure
    assert attempts == ["light_box"] and plan.category == "light_box" and "category_fallback" not in plan.stats
    assert not plan.slid and plan.stats["grasped_in_place"] and plan.final_pose == TablePose(0.405, 0.036, 0.26)
    assert plan.stats["physics_checks"] >= 1


def test_categories_are_ranked_by_the_fit_of_their_grasp_types_then_the_classifier():
    """The classified category first, then the others whose grasp types span the object, the best
    fitting share first, ties by the classifier's evidence through the database's assignment."""
    stapler = scene_for(load_library_object("stapler"))  # 20 x 4 x 6 cm, 0.4 kg: a light box
    ranked = [c.name for c in Planner(stapler, load_database(variant="misclassified"))._categories()]
    # flat (taken for it, §7.2), then light box: 3 of its 4 grasp types span 4 cm; cylinder and
    # heavy box 1 of 3 each, the cylinder first as the classifier gives the heavy box (swapped
    # to the cylinder's templates) more than the cylinder
    assert ranked == ["flat", "light_box", "cylinder", "heavy_box"]
    cd = scene_for(load_library_object("cd"))
    # no light-box grasp type spans a 1.2 mm disc or fits its 12 cm footprint: not tried at all
    assert [c.name for c in Planner(cd, load_database())._categories()] == ["flat", "cylinder", "heavy_box"]
    assert [c.name for c in Planner(cd, load_database(variant="misclassified"))._categories()] == ["light_box", "flat", "cylinder", "heavy_box"]
    assert [c.name for c in Planner(cd, load_database(variant="single_class"))._categories()] == ["single_class"]


def test_misclassified_stapler_is_grasped_in_place_with_a_grasp_type_of_another_category():
    """§7.2: a stapler taken for a flat object (the misclassified database): no flat grasp type
    (edge pinches of at most 1.5 cm) fits its 6 cm height, so no flat manipulation ends in a
    grasp; where it lies, after its own category's grasp types, the database's others are
    searched, and a light box's grasp holds it (step 5, before any other category's templates)."""
    db = load_database(variant="misclassified")
    planner = Planner(scene_for(load_library_object("stapler")), db)
    assert planner._category().name == "flat"
    plan = planner.plan(TablePose(0.405, 0.036, 0.26), "pregrasp", seed=0)
    assert plan.success, plan.failure
    assert plan.category == "flat" and "category_fallback" not in plan.stats
    assert plan.stats.get("grasped_in_place") and plan.stats.get("grasp_type_outside_category")
    flat_types = {g for p in db.categories["flat"].preshapes for g in p.grasp_types}
    assert plan.grasp_type not in flat_types and plan.epsilon > 0


def test_misclassified_cd_falls_back_to_the_templates_of_another_category():
    """§7.2: a CD mid-table taken for a light box: no light-box template gives a plan (no grasp
    type spans a 1.2 mm disc lying flat, and none grasps it in place); the next category by fit,
    the flat objects', slides it to the table edge and pinches it there."""
    db = load_database(variant="misclassified")
    planner = Planner(scene_for(load_library_object("cd")), db)
    assert planner._category().name == "light_box"
    plan = planner.plan(CD_MID_TABLE, "pregrasp", seed=0)
    assert plan.success, plan.failure
    assert plan.category == "flat" and plan.stats.get("category_fallback") == "flat" and plan.slid
    assert plan.grasp_type in {g for p in db.categories["flat"].preshapes for g in p.grasp_types}


def test_plan_json_round_trip(cd_plan, tmp_path):
    path = cd_plan.save(tmp_path / "plan.json")
    again = Plan.load(path)
    assert again.to_dict() == cd_plan.to_dict()
    assert cd_plan.slid and again.grasp_object_pose == cd_plan.grasp_object_pose is not None  # where its grasp was found


def test_same_seed_gives_the_same_plan(cd_planner, cd_plan):
    again = cd_planner.plan(CD_MID_TABLE, "pregrasp", seed=0)
    a, b = cd_plan.to_dict(), again.to_dict()
    for d in (a, b):
        d.pop("timings_s")
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def test_bad_plan_files(cd_plan, tmp_path, capsys):
    missing = tmp_path / "missing.json"
    with pytest.raises(PlanFileError, match="does not exist"):
        Plan.load(missing)
    good = cd_plan.save(tmp_path / "plan.json")
    text = good.read_text()
    truncated = tmp_path / "truncated.json"
    truncated.write_text(text[: len(text) // 2])
    with pytest.raises(PlanFileError, match="not valid JSON"):
        Plan.load(truncated)
    other = tmp_path / "v0.json"
    other.write_text(text.replace('"schema_version": 1', '"schema_version": 0'))
    with pytest.raises(PlanFileError, match="schema_version 0"):
        Plan.load(other)
    robot = tmp_path / "robot.json"
    robot.write_text(text.replace('"robot": "humanoid_panda_shadow"', '"robot": "another_robot"'))
    out = tmp_path / "x.png"
    assert main(["render", str(robot), "--out", str(out)]) == 2
    assert "for robot 'another_robot'" in capsys.readouterr().err and not out.exists()
    data = json.loads(text)
    data["phases"][4]["trajectory"]["positions"][3][0] += 1.0  # a 1 rad jump inside the slide
    jump = tmp_path / "jump.json"
    jump.write_text(json.dumps(data))
    with pytest.raises(PlanFileError, match="jumps"):
        Plan.load(jump)


def test_plan_command_never_overwrites(tmp_path, capsys):
    out = tmp_path / "plan.json"
    out.write_text("keep")
    assert main(["plan", "cd", "--pose", "0.75", "-0.35", "0.4", "--out", str(out)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert out.read_text() == "keep"


def test_plan_command_out_of_reach_is_a_failed_plan(capsys):
    code = main(["plan", "cd", "--pose", "1.3", "0.9", "0", "--json"])
    payload = json.loads(capsys.readouterr().out)
    assert code == 1
    assert payload["success"] is False and "no reachable starting pose" in payload["failure"]


def test_plan_command_kinematic_plans_without_physics(tmp_path, capsys, monkeypatch):
    """`--kinematic` plans the CD mid-table by kinematics alone (the paper's planner): slid and
    grasped, and nothing executed in physics while planning."""
    from pregrasp import planner as planner_module

    def no_physics(*args, **kwargs):
        raise AssertionError("executed in physics")

    monkeypatch.setattr(planner_module, "execute", no_physics)
    out = tmp_path / "kinematic.json"
    code = main(["plan", "cd", "--pose", "0.75", "-0.35", "0.4", "--kinematic", "--out", str(out), "--json"])
    payload = json.loads(capsys.readouterr().out)
    assert code == 0 and payload["success"] and payload["slid"], payload["failure"]
    stats = Plan.load(out).stats
    assert "physics_checks" not in stats and "physics_slides" not in stats


def test_plan_command_bad_input(capsys):
    assert main(["plan", "cd", "--pose", "0.1", "0", "0"]) == 2
    assert "leaves the table top" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["plan", "cd", "--pose", "0.75", "-0.35", "0", "--strategy", "teleport"])
    assert exit_info.value.code == 2
    with pytest.raises(SystemExit) as exit_info:
        main(["plan", "cd", "--pose", "0.75", "-0.35", "0", "--budget", "0"])
    assert exit_info.value.code == 2
    assert "'0' must be a positive number of seconds" in capsys.readouterr().err


@pytest.mark.parametrize("field, value, message", [
    ("slide_speed", 0.0, "slide_speed must be a positive number"),
    ("lift_speed", float("nan"), "lift_speed must be a positive number"),
    ("move_clearance", -0.01, "move_clearance must be a number >= 0"),
    ("physics_checks", -1, "physics_checks must be a count"),
    ("restarts", 1.5, "restarts must be a count"),
    ("arm_speed", 1.5, "arm_speed is a fraction"),
    ("restart_share", 1.2, "restart_share is a fraction"),
    ("restart_share", -0.1, "restart_share must be a number >= 0"),
    ("let_go", -0.02, "let_go must be a number >= 0"),
    ("fallback_shares", (0.5, 0.0), "fallback_shares must be fractions"),
])
def test_planner_config_refuses_values_it_cannot_use_naming_the_field(field, value, message):
    with pytest.raises(ValueError, match=message):
        PlannerConfig(**{field: value})


def test_a_restart_gets_its_share_of_the_count_budgets_on_top_of_those_used():
    """§4.2's restart with the defaults (1800 candidates, 12 checks, 6 slides in physics, share
    1/2): after a first round that used them all it may use 900, 6 and 3 more; after one that
    used few it keeps the caps it had."""
    from pregrasp.planner import Budgets
    planner = Planner(scene_for(load_library_object("cd")), load_database())
    planner.grasp_candidates_used, planner.physics_checks_used, planner.physics_slides_used = 1800, 12, 6
    planner._grant(planner.config.restart_share, keep=True)
    assert planner.caps == Budgets(2700, 18, 9)
    planner.caps = Budgets(1800, 12, 6)
    planner.grasp_candidates_used, planner.physics_checks_used, planner.physics_slides_used = 100, 2, 4
    planner._grant(planner.config.restart_share, keep=True)
    assert planner.caps == Budgets(1800, 12, 7)


def test_free_space_motions_are_collision_free_at_twice_the_resolution(cd_planner, cd_plan):
    """The RRT-Connect phases re-checked with half the planner's step (2.5 mm of motion of any
    robot point between checks) along the whole timed trajectory."""
    from pregrasp.motion.resolution import DEFAULT_MAX_STEP
    from pregrasp.motion.validity import SubspaceChecker
    from pregrasp.world.kinematics import SceneQuery

    query = SceneQuery(cd_planner.scene)
    state = dict(cd_plan.initial_configuration)
    object_pose = cd_plan.start_pose
    checked = 0
    for phase in cd_plan.phases:
        traj = phase.trajectory
        if phase.kind in ("approach", "move") and phase.name in ("approach preshape", "to grasp"):
            query.set_configuration(np.array([state[n] for n in cd_planner.scene.joint_names]), object_pose)
            checker = SubspaceChecker(query, traj.joint_names, max_step=DEFAULT_MAX_STEP / 2)
            try:
                assert checker.path_valid(np.asarray(traj.positions)), phase.name
            finally:
                checker.restore()
            checked += 1
        state.update(zip(traj.joint_names, map(float, traj.end)))
        if phase.kind == "slide":
            object_pose = cd_plan.final_pose
    assert checked == 2


def test_user_mesh_plan_renders_from_its_file(tmp_path, capsys):
    import trimesh

    mesh = tmp_path / "box_mm.stl"
    trimesh.creation.box((90.0, 60.0, 40.0)).export(mesh)  # low enough to slide, not tip, when pushed at its top
    plan_path = tmp_path / "plan.json"
    assert main(["plan", "--mesh", str(mesh), "--mass", "0.3", "--units", "mm", "--pose", "0.8", "-0.5", "0.3", "--out", str(plan_path)]) == 0
    plan = Plan.load(plan_path)
    assert plan.success and plan.object_source == {"mesh": str(mesh.resolve()), "units": "mm"}
    out = tmp_path / "keys.png"
    assert main(["render", str(plan_path), "--out", str(out), "--fps", "1"]) == 0
    assert out.stat().st_size > 10_000
    capsys.readouterr()


@pytest.mark.parametrize("name", ["water_jug", "cookie_tin"])
def test_palms_press_as_deep_as_the_weight_needs(name):
    """Two palms press each with N = s m g / (2 μ) (s = `palm_force_safety`) through the servos'
    compliance c along the palm normal at the palm's contact point: depth N c, at least
    `palm_press` (a 3.85 kg jug: 57 N, deeper than 1 cm; a 0.45 kg tin: 6.6 N, the minimum)."""
    planner = Planner(scene_for(load_library_object(name)), load_database())
    import pregrasp.planner as planner_module

    builder = planner_module._TrajectoryBuilder(planner, 0)
    planner.query.set_configuration(planner.home)
    palm = planner.query.palm_pose("right")
    point = palm.pos + palm.rot @ planner.grasps.palm_contact("right")
    depth = builder.palm_depth("right", point, -palm.rot[:, 1], 2)
    needed = planner.config.palm_force_safety * planner.scene.object.mass * 9.81 / 2
    if name == "water_jug":
        assert depth > planner.config.palm_press and 0.25e-3 < depth / needed < 2e-3  # compliance, m/N
    else:
        assert depth == planner.config.palm_press


def test_a_hand_whose_retreat_ends_inside_the_landed_object_clears_it_first():
    """Table 2 pose 5 of the 3.85 kg jug: the palm pushes it from its outer side to the body
    centre, where physics leaves it a few mm into the right wrist's link as the retreat left it;
    the plan moves that hand up and away ("clear the object", a move: the closed loop counts
    slides by their retreats) before the two-handed grasp, which then starts clear of the jug."""
    planner = Planner(scene_for(load_library_object("water_jug")), load_database())
    plan = planner.plan(TablePose(0.7130680383425639, -0.5332942912250755, -2.292756278181666), "pregrasp", seed=5)
    assert plan.success, plan.failure
    names = [p.name for p in plan.phases]
    assert "clear the object" in names and plan.grasp_type == "two_handed_cylinder_grasp"
    k = names.index("clear the object")
    assert plan.phases[k].kind == "move" and plan.phases[k - 1].kind == "retreat"
    state = dict(zip(planner._names, planner.home))

    def collides_after(phases) -> bool:
        for phase in phases:
            state.update(zip(phase.trajectory.joint_names, map(float, phase.trajectory.end)))
        planner.query.set_configuration(np.array([state[n] for n in planner._names]), plan.final_pose)
        return planner.query.in_collision()

    assert collides_after(plan.phases[:k])
    assert not collides_after(plan.phases[k:k + 1])


def test_a_grasp_search_ends_when_its_physics_checks_are_used_up(cd_planner, cd_plan):
    """A search whose share of physics checks is spent stops at its next kinematically stable
    grasp (none found after it could be confirmed) and tries no further grasp types, leaving the
    plan's other candidates to §4.6's fallbacks."""
    planner = Planner(cd_planner.scene, cd_planner.db, PlannerConfig(search_physics_checks=0))
    types = [cd_planner.db.grasp_types[name] for name in ("edge_pinch", "lateral_pinch")]
    result = planner.search_grasp(types, cd_plan.final_pose)
    assert not result.success and result.reason.startswith("no stable grasp")
    assert planner.physics_checks_used == 0 and planner.grasps.rejections["physics check budget used up"] == 1
    assert result.grasp_type == "edge_pinch" and planner.grasp_candidates_used == result.candidates < 600


def test_a_plan_file_without_or_with_a_broken_grasp_object_pose(cd_plan, tmp_path):
    """`grasp_object_pose` is optional: a file written before it existed loads (None); one whose
    pose lacks its yaw is refused naming the field, and the file is left as it was."""
    data = cd_plan.to_dict()
    older = tmp_path / "older.json"
    older.write_text(json.dumps({k: v for k, v in data.items() if k != "grasp_object_pose"}))
    assert Plan.load(older).grasp_object_pose is None
    broken = tmp_path / "broken.json"
    text = json.dumps({**data, "grasp_object_pose": {"x": 0.3, "y": -0.3}})
    broken.write_text(text)
    with pytest.raises(PlanFileError, match="'yaw' is missing"):
        Plan.load(broken)
    assert broken.read_text() == text


def test_slide_step_times_are_slow_at_both_ends_and_cruise_between():
    """A 30 cm straight slide in 1 cm steps: 2 steps at 5 cm/s, 23 at 10 cm/s, the last 5 at 5 cm/s."""
    from pregrasp.planner import slide_step_times

    path = [TablePose(0.6 - 0.01 * k, -0.3, 0.2) for k in range(31)]
    times = slide_step_times(path, cruise=0.1, slow=0.05, slow_start=0.02, slow_end=0.05)
    assert times == pytest.approx([0.2] * 2 + [0.1] * 23 + [0.2] * 5)
    assert times.sum() == pytest.approx(3.7)
    turn = slide_step_times([TablePose(0.5, 0.0, 0.0), TablePose(0.5, 0.0, 0.05)], 0.1, 0.05, 0.02, 0.05)
    assert turn == pytest.approx([0.0])  # a pure turn: the joints' velocity limits time it


def _slide_phase(plan: Plan):
    (slide,) = [p for p in plan.phases if p.name == "slide"]
    return slide


@pytest.mark.parametrize("cruise_lands_in_f", [True, False])
def test_a_slide_that_falls_short_at_cruise_speed_is_played_again_slowly(monkeypatch, cruise_lands_in_f):
    """The physics outcome is scripted (cruise: in F or left where it lay; slow: at its target):
    every cruise slide that falls short is replayed slowly at once (a replay, outside the budget
    of slides in physics), none that lands in F is, and the plan then slides at 5 cm/s throughout."""
    planner = Planner(scene_for(load_library_object("cd")), load_database())
    played = []

    def scripted(self, start_pose, slides, seed, region=None, replay=False):
        slide = slides[-1][1]
        played.append((slide.slow, replay))
        return SlideOutcome(True, slide.target, False) if slide.slow or cruise_lands_in_f else SlideOutcome(False, start_pose, False)

    monkeypatch.setattr(Planner, "_physics_slides", scripted)
    monkeypatch.setattr(Planner, "_physics_lift", lambda self, builder, initial, hands, pose: None)  # lifts, once kinematics let it
    plan = planner.plan(CD_MID_TABLE, "pregrasp", seed=0)
    assert plan.success, plan.failure
    length = float(np.hypot(plan.final_pose.x - CD_MID_TABLE.x, plan.final_pose.y - CD_MID_TABLE.y))
    duration = _slide_phase(plan).trajectory.duration
    cruise, slow = played.count((False, False)), played.count((True, True))
    assert cruise + slow == len(played)  # a replay is always slow
    if cruise_lands_in_f:
        assert slow == 0
        assert duration < 0.8 * length / planner.config.slide_slow_speed
    else:
        assert played == [(False, False), (True, True)] * cruise
        assert duration >= 0.99 * length / planner.config.slide_slow_speed


@pytest.mark.parametrize("let_go", [False, True])
def test_a_slide_that_let_go_of_the_object_is_not_aimed_past_its_target(monkeypatch, let_go):
    """Scripted physics: a slide to the first goal (and its slow replay) leaves the CD 3 cm short
    of it; a correction (a target past the goal) and a slide to any other goal land in F. Held to
    the end, the short slide is corrected; let go of, it is not, and another goal is slid to."""
    planner = Planner(scene_for(load_library_object("cd")), load_database())
    goals, played = [], []

    def scripted(self, start_pose, slides, seed, region=None, replay=False):
        _, slide, goal = slides[-1]
        if goal not in goals:
            goals.append(goal)
        corrected = (slide.target.x, slide.target.y) != (goal.x, goal.y)
        played.append((goals.index(goal), corrected, replay))
        if corrected or goals.index(goal) > 0:
            return SlideOutcome(True, goal, False)
        return SlideOutcome(False, TablePose(goal.x + 0.03, goal.y, goal.yaw), let_go)  # short, toward where it lay

    monkeypatch.setattr(Planner, "_physics_slides", scripted)
    monkeypatch.setattr(Planner, "_physics_lift", lambda self, builder, initial, hands, pose: None)
    plan = planner.plan(CD_MID_TABLE, "pregrasp", seed=0)
    assert plan.success, plan.failure
    assert played[:2] == [(0, False, False), (0, False, True)]  # the short slide and its slow replay
    if let_go:
        assert not any(corrected for _, corrected, _ in played)
        assert played[-1] == (1, False, False) and plan.final_pose == goals[1]
    else:
        assert played[2:] == [(0, True, False)] and plan.final_pose == goals[0]


def test_a_slide_that_falls_short_spends_no_grasp_check(monkeypatch):
    """Scripted physics: every slide leaves the CD where it lay, let go of (so none is aimed past
    its target). No grasp is searched or checked in physics at any slide's goal: each
    falls short, so no grasp after it would be used."""
    planner = Planner(scene_for(load_library_object("cd")), load_database(),
                      PlannerConfig(fallback_shares=(), physics_slides=3, restarts=0))
    searched_with_physics = []
    grasp = Planner._grasp

    def recorded(self, grasp_types, pose, started, share=True):
        if self.grasps.validate is not None:
            searched_with_physics.append(pose)
        return grasp(self, grasp_types, pose, started, share)

    def short(self, start_pose, slides, seed, region=None, replay=False):
        self.physics_slides_used += not replay
        return SlideOutcome(False, start_pose, True)

    monkeypatch.setattr(Planner, "_grasp", recorded)
    monkeypatch.setattr(Planner, "_physics_slides", short)
    plan = planner.plan(CD_MID_TABLE, "pregrasp", seed=0)
    assert not plan.success
    assert "outside the final region" in plan.failure
    assert searched_with_physics == [CD_MID_TABLE]  # only where it lies, after the slides (`_grasped_in_place`)
    assert plan.stats.get("physics_checks", 0) == 0


def test_a_landing_in_the_region_is_grasped_where_it_lies_when_the_goals_grasp_does_not_lift_there(monkeypatch):
    """Scripted physics: the slide leaves the CD 5 mm and 3 degrees off its goal, still in the
    band, let go of (no correction); the grasp found at the goal fails its lift there (the first
    lift in physics is refused), and the grasp is searched, with physics checks, where the CD
    lies: the plan's final pose is the landing, and every check was made there."""
    planner = Planner(scene_for(load_library_object("cd")), load_database())
    landings, checked = [], []

    def off_goal(self, start_pose, slides, seed, region=None, replay=False):
        goal = slides[-1][2]
        landing = TablePose(goal.x, goal.y + 0.005, goal.yaw + np.radians(3.0))
        landings.append(landing)
        return SlideOutcome(True, landing, True)

    def first_refused(self, builder, initial, hands, object_pose):
        checked.append(object_pose)
        return "not lifted in physics" if len(checked) == 1 else None

    monkeypatch.setattr(Planner, "_physics_slides", off_goal)
    monkeypatch.setattr(Planner, "_physics_lift", first_refused)
    plan = planner.plan(CD_MID_TABLE, "pregrasp", seed=1)  # its goal's grasp can lift (seed 0's: not by IK)
    assert plan.success, plan.failure
    assert landings == [plan.final_pose]
    assert len(checked) == 2 and set(checked) == {plan.final_pose}


@pytest.mark.parametrize("lifts_at_goal", [False, True])
def test_a_landing_in_the_region_is_aimed_nearer_the_goal_only_for_a_grasp_that_lifts_there(monkeypatch, lifts_at_goal):
    """Scripted physics: the slide, held to its end, leaves the CD 5 mm and 3 degrees off its
    goal, in the band; a slide aimed past it lands on the goal. The grasp found at the goal
    fails its lift at the landing. Checked at the goal once: when it lifts the CD there, the
    slide is aimed past its target and the grasp lifts the CD at the goal; when not, no slide is
    aimed past, and the grasp is searched where the CD landed."""
    planner = Planner(scene_for(load_library_object("cd")), load_database())
    checked, aimed = [], []

    def scripted(self, start_pose, slides, seed, region=None, replay=False):
        _, slide, goal = slides[-1]
        if (slide.target.x, slide.target.y) != (goal.x, goal.y):
            aimed.append(goal)
            return SlideOutcome(True, goal, False)
        return SlideOutcome(True, TablePose(goal.x, goal.y + 0.005, goal.yaw + np.radians(3.0)), False)

    def lift(self, builder, initial, hands, object_pose):
        checked.append(object_pose)
        if len(checked) == 1:
            return "not lifted in physics"  # the goal's grasp, at the landing
        if len(checked) == 2:
            return None if lifts_at_goal else "not lifted in physics"  # the same grasp at the goal
        return None

    monkeypatch.setattr(Planner, "_physics_slides", scripted)
    monkeypatch.setattr(Planner, "_physics_lift", lift)
    plan = planner.plan(CD_MID_TABLE, "pregrasp", seed=2)  # its goal's grasp can lift at the landing (seeds 0, 1: not by IK)
    assert plan.success, plan.failure
    landing, goal = checked[0], checked[1]
    assert (goal.x, goal.y) == pytest.approx((landing.x, landing.y - 0.005))
    if lifts_at_goal:
        assert aimed == [goal] and plan.final_pose == goal and len(checked) == 2  # the check at the goal holds for the landing there
    else:
        assert aimed == [] and plan.final_pose == landing and checked[2:] == [landing]


def _slide_record_phase(kind: str, palm_x: np.ndarray, touching: np.ndarray) -> PhaseRecord:
    n = len(palm_x)
    palm = np.column_stack([palm_x, np.zeros((n, 2)), np.tile([1.0, 0, 0, 0], (n, 1))])
    return PhaseRecord(name=kind, kind=kind, side="right", t_start=0.0, t_end=0.01 * (n - 1), wall_s=0.0,
                       times=0.01 * np.arange(n), object_pose=palm.copy(), palm_pose=palm, pad_contacts=touching,
                       hand_contacts=touching, normal_force=touching * 2.0)


def test_a_hand_lets_go_when_it_goes_on_past_the_distance_after_its_last_contact():
    x = np.linspace(0.0, 0.30, 31)  # the palm moves 30 cm in 1 cm samples
    held = np.ones(31, dtype=int)
    lost = held.copy()
    lost[10:] = 0  # no contact after 9 cm: the palm goes on 21 cm from its last contact
    late = held.copy()
    late[-1:] = 0  # contact lost at the last sample: 1 cm after the last contact
    release = _slide_record_phase("release", x, np.zeros(31, dtype=int))
    assert not let_go_before_end([_slide_record_phase("slide", x, held), release], 0.02)
    assert let_go_before_end([_slide_record_phase("slide", x, lost), release], 0.02)
    assert let_go_before_end([_slide_record_phase("slide", x, lost)], 0.20)
    assert not let_go_before_end([_slide_record_phase("slide", x, lost)], 0.22)
    assert not let_go_before_end([_slide_record_phase("slide", x, late)], 0.02)
    assert let_go_before_end([_slide_record_phase("slide", x, np.zeros(31, dtype=int))], 0.02)  # never touched it
    # only the last slide counts (the phases of kind "slide" after the last other kind)
    assert not let_go_before_end([_slide_record_phase("slide", x, lost), release, _slide_record_phase("slide", x, held)], 0.02)
    assert let_go_before_end([_slide_record_phase("slide", x, held), _slide_record_phase("slide", x + 0.3, np.zeros(31, dtype=int))], 0.02)
    assert not let_go_before_end([release], 0.02)


def test_a_real_drag_holds_its_card_to_the_end():
    assert not let_go_before_end(sim_fixtures.slide_record().phases, PlannerConfig().let_go)


# The right arm and hand after the ruler's drag to the table edge at Table 2 pose 6 (captured from
# the plan, fingers opened): the palm at (0.188, -0.400, 0.803), 0.19 m in front of the torso.
RULER_SLID_ARM = (1.06609, -0.70513, -2.40345, -2.92996, 2.4215, 0.70182, 0.96195)
RULER_SLID_HAND = {
    "WRJ1": -0.08993, "WRJ0": -0.52897, "THJ4": 0.59077, "THJ3": 0.92073, "THJ2": -0.01664, "THJ1": 0.00141,
    "FFJ2": 0.50313, "FFJ1": 0.30187, "FFJ0": 0.61703, "MFJ2": 0.62844, "MFJ1": 0.37706, "MFJ0": 0.69777,
    "RFJ2": 0.50313, "RFJ1": 0.30187, "RFJ0": 0.61703, "LFJ2": 0.45625, "LFJ1": 0.2933, "LFJ0": 0.6267,
}


def test_a_hand_that_cannot_rise_straight_up_after_a_slide_retreats_up_and_away():
    """After the ruler's drag to the edge the palm cannot rise 6 or 3 cm straight up free of
    collisions; the retreat raises it 6 cm up and away from the shoulder at 45° instead (4.2 cm
    up, 4.2 cm out), collision-free (before: the slide failed, and the ruler had no plan)."""
    import pregrasp.planner as planner_module
    from pregrasp.world.kinematics import Pose, arm_ik

    planner = Planner(scene_for(load_library_object("ruler_15cm")), load_database())
    robot = planner.robot
    builder = planner_module._TrajectoryBuilder(planner, 0)
    builder.state.update(zip(robot.arm_joints("right"), RULER_SLID_ARM))
    builder.state.update({robot.hand_joint("right", k): v for k, v in RULER_SLID_HAND.items()})
    ruler = TablePose(0.31598, -0.40851, -1.9505)
    builder._sync_query(ruler)
    palm = planner.query.palm_pose("right")
    assert palm.pos == pytest.approx([0.188, -0.400, 0.803], abs=2e-3)
    seed = builder._vector(robot.ik_joints("right"))

    def free(q):
        planner.query.set_arm("right", q)
        return not planner.query.in_collision()

    for height in (0.06, 0.03):  # straight up: refused
        up = Pose(palm.pos + np.array([0.0, 0.0, height]), palm.rot)
        assert not arm_ik(robot, "right").solve(up, seed=seed, accept=free).success
        builder._sync_query(ruler)
    names = builder._joints(["right"])
    builder._retreat(["right"], names, ruler)
    assert builder.phases[-1].name == "retreat"
    builder._sync_query(ruler)
    moved = planner.query.palm_pose("right").pos - palm.pos
    shoulder = planner.query.shoulder_position("right")
    outward = (palm.pos[:2] - shoulder[:2]) / np.linalg.norm(palm.pos[:2] - shoulder[:2])
    assert moved[2] == pytest.approx(0.06 / np.sqrt(2), abs=1e-3)
    assert moved[:2] @ outward == pytest.approx(0.06 / np.sqrt(2), abs=1e-3)
    assert not planner.query.in_collision()


def test_a_slide_releases_by_lifting_the_pads_off_before_the_fingers_open(cd_planner, cd_plan):
    """After the CD's drag the palm rises `lift_off` (1 cm) with its orientation kept while the
    fingers go back to their contact values ("release"), and only then do the fingers open, the
    arm still ("open fingers"): fingers that opened while they still pressed swept a held ruler
    2.3 cm across the table (physics, Table 2 ruler pose 16)."""
    from pregrasp.world.kinematics import SceneQuery, rotation_angle

    query = SceneQuery(cd_planner.scene)
    robot = cd_planner.robot
    state = dict(cd_plan.initial_configuration)
    names = [p.name for p in cd_plan.phases]
    k = names.index("release")
    assert names[k - 1] == "arrive at slide end" and names[k + 1] == "open fingers" and names[k + 2] == "retreat"
    palms = []
    for phase in cd_plan.phases[: k + 2]:
        state.update(zip(phase.trajectory.joint_names, map(float, phase.trajectory.end)))
        query.set_configuration(np.array([state[n] for n in cd_planner.scene.joint_names]))
        palms.append(query.palm_pose("right"))
    before, released, opened = palms[k - 1], palms[k], palms[k + 1]
    rise = released.pos - before.pos
    assert rise[2] == pytest.approx(cd_planner.config.lift_off, abs=2e-3)  # less the arm's press offset
    assert np.linalg.norm(rise[:2]) < 2e-3
    assert rotation_angle(released.rot, before.rot) < 0.01
    np.testing.assert_allclose(opened.pos, released.pos, atol=1e-9)
    arm = set(robot.ik_joints("right"))
    trajectory = cd_plan.phases[k + 1].trajectory
    moving = {n for n, a, b in zip(trajectory.joint_names, trajectory.positions[0], trajectory.end) if abs(a - b) > 1e-9}
    assert moving and not moving & arm
