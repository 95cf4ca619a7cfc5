"""The pre-grasp planner with every fallback of the paper (§4.2, §4.6), and the direct-grasp baseline (§6.2).

Pre-grasp strategy (Fig. 2):

1. classify the object (phase 1) and take its category's templates;
2. if the object already lies in a final region of the category, try the final grasp at once
   (Fig. 7b);
3. adapt the preshapes (phase 2) and, best rated first, for each of its manipulations
   M_f = O.M ∩ S.M (eq. 5): slide the object into F (phase 3), then search the grasp types
   G_f = S.G ∩ (g ∈ F) (eq. 6) there (phase 4). When no stable grasp is found: the same
   manipulation toward another pose in F, then another manipulation, then the next worse
   preshape (§4.6);
4. if no manipulation reaches F, perform the best partial one by Q_m (eq. 8) and restart from
   step 3 where the object then lies (§4.2); then the category's grasp types where it lies,
   and the database's others;
5. beyond the paper: every grasp type not searched there yet where the object lies at its start
   (`_grasped_in_place`; step 4 searched where its slides left it);
6. beyond the paper (§7.2's remedy for a misclassified object): steps 2–4 with the other
   categories' templates, those whose grasp types fit the object best first (`_categories`),
   each with its share of the plan's count budgets (`fallback_shares`);
7. give up, saying what failed.

Direct strategy (§6.2): no context and no sliding — the twelve grasp types in a seeded random
order, each with its own time cap, until one gives a stable, reachable, collision-free grasp.

Arm motions between the phases are planned with RRT-Connect (`pregrasp.motion`) and every
phase is a joint trajectory of the acting arm(s) and hand(s) at a fixed dt.

Physics (`PlannerConfig.physics_check`): the kinematic model assumes the object moves rigidly
with the fingers. Each stable grasp is also closed and lifted in MuJoCo (`_physics_check`), and
a slide that ends in a grasp is played in MuJoCo from the end of its free approach
(`_physics_slides`) before any grasp after it is checked in physics: the grasp is planned
where the object comes to rest there, and a slide that falls short of F is aimed past its
target by the shortfall (`_landed`). A plan's `final_pose` is therefore where execution
leaves the object, not where the kinematic slide put it.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import astuple, dataclass, field, replace

import mujoco
import numpy as np

from pregrasp.adapt.database import adaptation_config, category_inputs, object_depth, region_bounds, scene_anchors
from pregrasp.adapt.preshapes import HAND_FRICTION, AdaptedPreshape, PreshapeAdapter, adapt_preshapes
from pregrasp.adapt.rating import ManipulationWeights, manipulation_score
from pregrasp.classify.classifier import Classification, category_evidence, classify
from pregrasp.grasp.contacts import GRAVITY
from pregrasp.grasp.search import (ARMS_CANNOT_LIFT, CHECKS_USED_UP, NO_FREE_APPROACH, GraspResult, GraspSearch, GraspSearchConfig,
                                   HandGrasp, PreferredGrasp, template_from_grasp_type)
from pregrasp.knowledge.regions import RegionBounds, resolve_region
from pregrasp.knowledge.schema import ObjectCategory, TemplateDatabase
from pregrasp.manipulate.slide import SlideConfig, SlidePlan, SlidePlanner
from pregrasp.motion.plan import plan_motion
from pregrasp.motion.timing import acceleration_limits, time_parametrize, velocity_limits
from pregrasp.motion.trajectory import JointTrajectory
from pregrasp.plan import Plan, PlanPhase
from pregrasp.sim.execute import ExecutionRecord, Phase, PhaseRecord, StateCache, commanded_state, execute, tendon_plays
from pregrasp.sim.judge import LIFT_MIN_M, Rectangle, judge
from pregrasp.world.kinematics import FingerChain, Pose, SceneQuery, arm_ik, arm_servo_limits, finger_chains
from pregrasp.world.scene import Scene, TablePose, table_pose_of, yaw_rotation

STRATEGIES = ("pregrasp", "direct")


@dataclass(frozen=True)
class PlannerConfig:
    # Budgets are counts, so that the same inputs and seed give the same plan on any machine;
    # the wall-clock limits are safety nets only (a plan cut by them is not repeatable). The
    # plan's counts (plan_grasp_candidates, physics_checks, physics_slides) are those of the
    # classified category's templates; each fallback category gets its `fallback_shares` of them more.
    grasp_candidates: int = 600  # one grasp type's search (the paper's direct planner capped each at 20 s)
    plan_grasp_candidates: int = 1800  # all grasp searches of one plan together (found plans used at most ~560 in the small Table 2 runs)
    direct_grasp_types: int = 12  # the direct baseline tries this many grasp types at most
    motion_checks: int = 40_000  # collision checks of one RRT-Connect query
    time_budget_s: float = 120.0  # safety net for the whole plan, and for each of its grasp searches
    motion_time_s: float = 10.0  # safety net for one RRT-Connect query
    other_targets: int = 2  # §4.6: the same manipulation toward other poses in F
    restarts: int = 1  # §4.2: partial manipulations by Q_m, then phase 2 again
    dt: float = 0.01  # s, trajectory sampling
    lift_height: float = 0.15  # m
    retreat: float = 0.06  # m, palm back from the object after the slide
    lift_off: float = 0.01  # m: after a slide the palms rise this far while the pads unload, before the fingers open
    # the lift at 10 cm/s: at 5 cm/s the same plans (11 Table 2 plans lifted at both) simulated 8 %
    # longer. A slide cruises at 10 cm/s but starts and ends at 5 cm/s (`slide_step_times`): at
    # 10 cm/s throughout, a bat released from its drag rolled on 2.4 cm while the arm moved to the
    # grasp, and the grasp re-planned after the retreat closed on air (Table 2 bat 4 and 5; a ruler
    # at pose 4 ended its slide outside the band); slowed for its last 5 cm, the three were
    # confirmed. A slide that falls short of F in physics is played again at 5 cm/s throughout
    # (`SlidePlan.slow`): a 1.1 kg food container dragged 33 cm by its lid's top at 10 cm/s
    # slipped out from under the pads and stopped 17 cm short; at 5 cm/s it arrived
    slide_speed: float = 0.1  # m/s of the object during the slide, between its slow start and end
    slide_slow_speed: float = 0.05  # m/s over the first `slide_slow_start` and the last `slide_slow_end`, and of a slow slide throughout
    slide_slow_start: float = 0.02  # m: the pads take up the drag
    slide_slow_end: float = 0.05  # m: the object arrives slowly and stops where the pads let go
    lift_speed: float = 0.1  # m/s of the palms during the lift
    squeeze: float = 0.2  # rad: grasp fingers commanded past contact along their closing direction so the servos grip
    palm_press: float = 0.01  # m: with two hands, the palms are commanded at least this far into the object along their normals
    press_force_safety: float = 2.0  # dragging pads press with this multiple of the normal force that just does the job
    # two palms squeeze with this multiple of the force whose friction carries the object (`palm_depth`):
    # the fingers' pads take part of the press, a palm touches a face at one point, and the arms give
    # under the lift (a 1.5 kg book at 2x: 12 N on the right hand, it rose 3.3 cm of 15 and slid out;
    # at 3x: 24 N, lifted 13 cm and held; Table 2, 18 poses: the book confirmed at 12 -> 17, the food container 17 -> 17)
    palm_force_safety: float = 3.0
    # free motions keep every robot geom this far from the object (contacts the motion allows
    # apart), or, when their start or goal is nearer, merely out of it: in physics a fingertip
    # hangs up to ~4 mm off its planned place (the J0 coupling's slack) and the arms lag along
    # curved paths. A path that grazed a cookie tin (0 mm, kinematically free) caught it with the
    # little finger and dragged it 25 cm on the way to the grasp
    move_clearance: float = 0.01
    arm_speed: float = 0.5  # free and approach motions at this fraction of the joint velocity limits (the servos lag v × damping / kp and saturate)
    press: float = 0.2  # rad: slide fingers commanded past contact into the object so that they press while dragging
    adaptation_preshapes: int = 4  # adapted preshapes tried, best first
    physics_check: bool = True  # a stable grasp must also close, squeeze and lift the object in physics
    physics_checks: int = 12  # grasps checked in physics per plan at most (a count: repeatable)
    # §4.6's fallbacks need budget left: one grasp search (one object pose, all its grasp types)
    # tries at most `grasp_candidates` candidates and checks at most `search_physics_checks`
    # grasps in physics (a CD's first slide target took all 1200 candidates and 8 checks, so
    # the other targets and the grasp in place were never searched)
    search_physics_checks: int = 6
    physics_rise: float = 0.8  # the check passes when the object rose this fraction of `lift_height` and stayed up
    # s the check holds the object after the lift: as long as the judge does (a stapler held 0.5 s
    # slid out during the judge's 2 s). Not ended once the object is still: a stapler at Table 2
    # pose 8 hung 10.7 mm up, moving 0.06 mm per 0.2 s from 0.5 to 1.2 s into the hold (a grasp
    # that held moved 0.04), then fell 13.5 cm
    physics_hold_s: float = 2.0
    physics_slides: int = 6  # slides executed in physics per plan at most (with `physics_check`)
    # §4.2's restart gets this share of each count budget of the plan (grasp candidates, physics
    # checks, slides in physics) on top of what was used before it: a restart after slides that
    # fell short had none left to check its own (a dictionary and a food container dragged to the
    # body centre stopped 1-11 cm short of F, aimed farther stopped at the same place, and the §4.6
    # attempts toward the box edge band used the rest)
    restart_share: float = 0.5
    slide_corrections: int = 2  # a slide that falls short in physics is aimed past its target by the shortfall this often
    # m: a hand that went on this far along its slide after its last contact with the object let go of
    # it, and the object stopped where it was let go: aimed past its target, the slide lets go of it
    # about there again, so it is not corrected. Table 2, the 79 pre-grasp trials with two or more
    # slides in physics, before this rule: 73 of 144 corrections followed a slide whose hand went on
    # 2.4-91 cm without contact; the 35 the arm could make moved the landing a median 5 mm (0-66) and
    # 5 ended in F, against 64 of 65 corrections after slides held to the end. With it, the same 76
    # plans were found and the 21 trials it changed planned in 0.75x the time
    let_go: float = 0.02
    slide_rest_s: float = 2.0  # s a slide played in physics goes on after the retreat at most, the hand still, until the object rests there (`StillObject`); the closed loop waits as long at most before it re-plans
    # the other categories tried after the classified one's templates fail, best fitting first
    # (`Planner._categories`): each gets its share of the count budgets above, the first 2/3
    # (1200 candidates, 8 checks, 4 slides: found plans of a ruler used 7 physics checks, of a CD
    # 3), the others 1/3; no more categories than shares
    fallback_shares: tuple[float, ...] = (2 / 3, 1 / 3, 1 / 3)

    def __post_init__(self) -> None:
        """Refuse values the planner cannot use, naming the field (a zero speed would divide by
        zero deep inside a plan; a negative count would silently plan nothing)."""
        positive = ("time_budget_s", "motion_time_s", "dt", "lift_height", "retreat", "slide_speed", "slide_slow_speed",
                    "lift_speed", "arm_speed", "press_force_safety", "palm_force_safety", "physics_rise")
        at_least_zero = ("slide_slow_start", "slide_slow_end", "squeeze", "palm_press", "press", "move_clearance",
                         "physics_hold_s", "slide_rest_s", "restart_share", "lift_off", "let_go")
        counts = ("grasp_candidates", "plan_grasp_candidates", "direct_grasp_types", "motion_checks", "other_targets", "restarts",
                  "adaptation_preshapes", "physics_checks", "search_physics_checks", "physics_slides", "slide_corrections")

        def number(v) -> bool:
            return isinstance(v, int | float) and math.isfinite(v)

        rules = ((positive, lambda v: number(v) and v > 0, "a positive number"),
                 (at_least_zero, lambda v: number(v) and v >= 0, "a number >= 0"),
                 (counts, lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0, "a count (an integer >= 0)"))
        for names, ok, what in rules:
            for name in names:
                if not ok(getattr(self, name)):
                    raise ValueError(f"PlannerConfig.{name} must be {what}, not {getattr(self, name)!r}")
        for name in ("arm_speed", "physics_rise", "restart_share"):
            if getattr(self, name) > 1:
                raise ValueError(f"PlannerConfig.{name} is a fraction: at most 1, not {getattr(self, name)!r}")
        if not all(isinstance(v, int | float) and 0 < v <= 1 for v in self.fallback_shares):
            raise ValueError(f"PlannerConfig.fallback_shares must be fractions in (0, 1], not {self.fallback_shares!r}")


@dataclass(frozen=True)
class Budgets:
    """What a plan may have used, in all, when its current category attempt ends: grasp
    candidates, physics checks and slides in physics (counts, so that plans are repeatable)."""

    grasp_candidates: int
    physics_checks: int
    physics_slides: int


Performed = tuple[AdaptedPreshape, SlidePlan, TablePose]
"""A slide of a plan: the adapted preshape, the slide, and where the object lies after it (the
physics prediction with `physics_check`, else the slide's end)."""


SLIDES_USED_UP = "the plan's budget of slides in physics is used up"


@dataclass(frozen=True)
class SlideOutcome:
    """A slide played in physics (`Planner._physics_slides`): whether it ended in the region the
    way the judge reads it (centre inside, still on the table), where the object came to rest,
    whether the hand let go of the object before the slide's end (`let_go_before_end`), and the
    robot's joint values after the slides (`commanded_state`; None: the plan's start), from
    which the hands go on to a grasp checked in physics."""

    ended_in: bool
    landed: TablePose
    let_go: bool
    robot: np.ndarray | None = field(default=None, compare=False)


LIFT_ABORT_MARGIN_M = 0.01
"""A physics check's lift ends early once the object, slipping no further, would end this far
below the check's pass mark (`Planner._physics_lift`): the palm may overshoot its lift by a few mm."""


class PlanningFailure(Exception):
    """Raised inside the planner to end a branch with a reason."""


class FellShort(PlanningFailure):
    """A slide that leaves the object outside F in physics: a partial manipulation (§4.2) that
    ends at `landed`."""

    def __init__(self, reason: str, slide: SlidePlan, landed: TablePose):
        super().__init__(reason)
        self.slide = slide
        self.landed = landed


class Planner:
    """Plans acquisitions on one scene; everything expensive is built once."""

    def __init__(self, scene: Scene, db: TemplateDatabase, config: PlannerConfig = PlannerConfig()):
        self.scene = scene
        self.db = db
        self.config = config
        self.robot = scene.robot
        self.query = SceneQuery(scene)
        self.adapter = PreshapeAdapter(scene, adaptation_config(db))
        self.slider = SlidePlanner(self.query, SlideConfig())
        self.grasps = GraspSearch(self.query, GraspSearchConfig(max_candidates=config.grasp_candidates, time_limit_s=config.time_budget_s))
        if config.physics_check:
            self.grasps.validate = self._physics_check
        self.anchors = scene_anchors(scene)
        self.settle_s = _servo_settle_time(scene, self.robot)  # robot properties, read from the model once
        self.servo_speed = _servo_speed_limits(scene, self.robot)
        self.servo_gains = _servo_gains(scene, self.robot)
        self.home = scene.home_configuration()
        self._names = list(scene.joint_names)
        self._physics_states = StateCache()  # the slides' states in physics, per plan (`_play_slides`)
        self._reset(self.home)

    def _reset(self, start: np.ndarray) -> None:
        """Per-plan state: where the robot starts, timers, statistics, budgets used, caches."""
        self.start = start  # where the robot starts the plan being made (`plan`)
        self.timers = {"pregrasp": 0.0, "grasp": 0.0, "trajectory": 0.0}
        self.stats: dict[str, int] = {}
        self.grasp_candidates_used = 0
        self.physics_checks_used = 0
        self.physics_slides_used = 0
        cfg = self.config
        self.caps = Budgets(cfg.plan_grasp_candidates, cfg.physics_checks, cfg.physics_slides)  # raised by `_grant`
        self._check_limit: int | None = None  # one grasp search's limit of physics_checks_used (`_grasp`), else caps'
        self._physics_verdicts: dict[tuple, str | None] = {}
        self._physics_landings: dict[tuple, tuple[ExecutionRecord, np.ndarray] | str] = {}
        self._physics_states.clear()
        self._check_from: np.ndarray | None = None  # where the hands come from to a grasp being checked (`_physics_check`)
        self.grasps.rejections.clear()

    # ------------------------------------------------------------------------------------------
    def plan(self, pose: TablePose, strategy: str = "pregrasp", seed: int = 0, start: np.ndarray | None = None,
             in_place: bool = False, prefer: PreferredGrasp | None = None, must_slide: bool = False) -> Plan:
        """Plan the acquisition of the object lying at `pose`. The robot starts at `start` (all
        scene joints, `scene.joint_names` order; default: its home configuration), e.g. where a
        closed-loop execution left it; the search itself always seeds from home. `in_place`
        (pre-grasp strategy): only the final grasp where the object lies, no slide (`_in_place`).
        `prefer`: a grasp each grasp search tries first, its type before the others (the
        closed loop's re-planning: the grasp of the plan it executes). `must_slide` (pre-grasp
        strategy): no grasp where the object lies in a final region without a slide first (Fig.
        7b): the closed loop's re-plan after a slide that ended outside its region (the judge's
        reading, the object held) though the object came to rest inside one."""
        if strategy not in STRATEGIES:
            raise ValueError(f"unknown strategy {strategy!r} (known: {', '.join(STRATEGIES)})")
        started = time.perf_counter()
        start = np.array(self.home if start is None else start, dtype=float)
        if start.shape != self.home.shape:
            raise ValueError(f"start must have one value per scene joint ({len(self.home)}), not shape {start.shape}")
        self._reset(start)
        rng = np.random.default_rng(seed)
        self.grasps.preferred = prefer
        try:
            if strategy == "direct":
                plan = self._direct(pose, rng, seed, started)
            elif in_place:
                plan = self._in_place(pose, seed, started)
            else:
                plan = self._pregrasp(pose, rng, seed, started, must_slide)
        except PlanningFailure as failure:
            plan = self._failed(pose, strategy, seed, str(failure), started)
        finally:
            self.grasps.preferred = None
        return plan

    def search_grasp(self, grasp_types: Sequence, pose: TablePose) -> GraspResult:
        """Phase 4 alone (§4.6): the first stable grasp of `grasp_types` (in order) for the object
        at rest at `pose`, from home, with this plan's budgets and the physics check."""
        self._reset(self.home)
        self.query.set_configuration(self.home, pose)
        return self._grasp(list(grasp_types), pose, time.perf_counter())

    # ------------------------------------------------------------------------------------------
    def _budget_left(self, started: float) -> float:
        left = self.config.time_budget_s - (time.perf_counter() - started)
        if left <= 0:
            self.stats["budget_cut"] = True  # the wall-clock safety net ended the search: not repeatable
        return left

    def _timed(self, key: str, fn, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            self.timers[key] += time.perf_counter() - t0

    def _classification(self) -> Classification:
        obj = self.scene.object
        return classify(obj.mesh, obj.mass)

    def _category(self) -> ObjectCategory:
        return self.db.category_for(self._classification().category)

    def _categories(self) -> list[ObjectCategory]:
        """The categories whose templates a plan tries, in order: the classified one (its
        `TemplateDatabase.category_for`), then the database's others that have a grasp type the
        robot's hands can make and whose aperture spans the object (`_fits`; with none, every
        grasp search of that category is empty), by the share of their grasp types that fit
        (how well the category's final grasps match the object's size), ties by the classifier's
        evidence (`category_evidence` through the database's assignment)."""
        classification = self._classification()
        own = self.db.category_for(classification.category)
        evidence = category_evidence(classification.probabilities, self.db.assignment)
        scored = []
        for k, category in enumerate(self.db.categories.values()):
            if category.name == own.name:
                continue
            types = [self.db.grasp_types[g] for g in dict.fromkeys(g for p in category.preshapes for g in p.grasp_types)]
            fit = sum(1 for g in types if self._has_hands_for(g) and self._fits(g)) / len(types) if types else 0.0
            if fit > 0:
                scored.append((-fit, -evidence.get(category.name, 0.0), k, category))
        return [own, *(c for *_, c in sorted(scored, key=lambda item: item[:3]))]

    def _regions(self, category: ObjectCategory, pose: TablePose) -> dict[str, RegionBounds]:
        depth = object_depth(self.scene, pose)
        return {m: resolve_region(self.db.regions[self.db.manipulations[m].final_region], self.anchors, depth) for m in category.manipulations}

    def _grant(self, share: float, keep: bool = False) -> None:
        """Give the next category attempt (or §4.2 restart) `share` of each of the plan's count
        budgets (grasp candidates, physics checks, slides in physics) on top of what the plan has
        used; `keep`: never less than the caps left before."""
        cfg = self.config
        granted = Budgets(self.grasp_candidates_used + math.ceil(share * cfg.plan_grasp_candidates),
                          self.physics_checks_used + math.ceil(share * cfg.physics_checks),
                          self.physics_slides_used + math.ceil(share * cfg.physics_slides))
        if keep:
            granted = Budgets(*(max(a, b) for a, b in zip(astuple(granted), astuple(self.caps))))
        self.caps = granted

    def _pregrasp(self, pose: TablePose, rng: np.random.Generator, seed: int, started: float, must_slide: bool = False) -> Plan:
        """The classified category's templates (`_with_category`); when they give no plan, the
        other categories' (`_categories`), each with its `fallback_shares` of the plan's budgets.
        Beyond the paper (its planner fails there): §7.2's remedy for a misclassified object,
        "consider hand shapes from similar grasp classes instead of only the selected class",
        taken to whole templates (preshapes, manipulations, regions, grasp types)."""
        categories = self._timed("pregrasp", self._categories)[: 1 + len(self.config.fallback_shares)]
        failures: list[str] = []
        tried_in_place: set[str] = set()  # grasp types already searched where the object lies at `pose`
        for k, category in enumerate(categories):
            if k > 0:
                if self._budget_left(started) <= 0:
                    break
                self._grant(self.config.fallback_shares[k - 1])
                self.stats["category_fallback"] = category.name  # the templates the plan comes from, when it succeeds
            reasons: list[str] = []
            # each category draws from the plan's seed afresh: its attempt is the plan it would
            # give as the classified category, budgets allowing, whatever the ones before it drew
            attempt_rng = rng if k == 0 else np.random.default_rng(seed)
            try:
                plan = self._with_category(category, pose, attempt_rng, seed, started, tried_in_place, reasons, must_slide)
            except PlanningFailure as failure:
                plan = None
                reasons.append(str(failure))
            if plan is None and k == 0 and self.config.fallback_shares and self._budget_left(started) > 0:
                # before other categories' templates: the grasp where the object lies at first,
                # with every grasp type not searched there yet (the category's §4.2 slides may
                # have moved it before its own search in place: a bat at Table 2 pose 10 and a
                # stapler at pose 5 found no plan in 94 and 36 s of three categories' slides and
                # searches; searched where they lay first, a top span grasp and a side wrap lifted
                # them, in plans of 39 and 30 s, both confirmed in physics)
                self._grant(self.config.fallback_shares[0])
                plan = self._grasped_in_place(category, pose, pose, [], tried_in_place, seed, started, reasons)
            if plan is not None:
                return plan
            text = "; ".join(dict.fromkeys(reasons))[: 2000 // len(categories)]  # each category's reasons get their part of the message
            failures.append(f"as {category.name}: {text}" if k > 0 else text)
        self.stats.pop("category_fallback", None)
        self.stats["categories_tried"] = len(categories)
        raise PlanningFailure("; ".join(f for f in failures if f) or "no plan")

    def _with_category(self, category: ObjectCategory, pose: TablePose, rng: np.random.Generator, seed: int, started: float,
                       tried_in_place: set[str], failures: list[str], must_slide: bool = False) -> Plan | None:
        """The paper's planner with one category's templates (module docstring, steps 2–4), then
        its grasp types where the object lies: a plan, or None with the reasons in `failures`.
        `tried_in_place` holds the grasp types already searched at `pose` (searched again there they
        fail again) and gains this category's."""
        regions = self._timed("pregrasp", self._regions, category, pose)
        # Fig. 7b: the object already lies in a final region: grasp it where it is (unless it must slide).
        for name, bounds in regions.items():
            if bounds.contains(pose.x, pose.y) and not must_slide:
                region = self.db.manipulations[name].final_region
                types = {g.name: g for p in category.preshapes for g in self.db.final_grasp_types(p, region)}
                tried_in_place.update(types)
                grasp = self._grasp(list(types.values()), pose, started)
                if grasp.success:
                    try:
                        return self._build(pose, pose, [], None, grasp, category, name, bounds, "pregrasp", seed, started)
                    except PlanningFailure as failure:
                        failures.append(f"in {region} already, grasp found, but {failure}")
                        continue
                failures.append(f"in {region} already but {grasp.reason}")
        current = pose
        performed: list[Performed] = []  # slides already made before a restart
        for restart in range(self.config.restarts + 1):
            adaptation = self._timed("pregrasp", adapt_preshapes, self.scene, current,
                                     category_inputs(self.db, category, self.scene, current), adapter=self.adapter)
            if not adaptation.adapted:
                failures.append("no reachable starting pose" if adaptation.counts.get("adapted", 0) == 0
                                else "no adapted preshape above the Q_p threshold")
                break
            best_partial: tuple[float, SlidePlan, AdaptedPreshape] | None = None
            detour: tuple[SlidePlan, AdaptedPreshape] | None = None  # a slide into a region without a fitting grasp
            tried_preshapes = set()
            for adapted in adaptation.adapted:
                if adapted.name in tried_preshapes:
                    continue  # the best adaptation of each preshape; worse ones of the same preshape add little
                if self._tips_everywhere(adapted, current, category):
                    # contacts too high to push the object without tipping it: a worse-rated
                    # adaptation of the same preshape may touch it lower (retargeted to its bottom)
                    failures.append(f"{adapted.name}: its contacts are too high to slide the object without tipping it")
                    continue
                tried_preshapes.add(adapted.name)
                if len(tried_preshapes) > self.config.adaptation_preshapes or self._budget_left(started) <= 0:
                    break
                if self.grasp_candidates_used >= self.caps.grasp_candidates:
                    failures.append(f"budget used up after {self.grasp_candidates_used} grasp candidates")
                    break
                preshape = category.preshape(adapted.name)
                for manipulation in self.db.final_manipulations(category, preshape):
                    region_name = manipulation.final_region
                    bounds = region_bounds(self.db, region_name, self.scene, current)
                    types = self.db.final_grasp_types(preshape, region_name)
                    if not any(self._fits(g) for g in types):
                        failures.append(f"{adapted.name}/{manipulation.name}: no grasp type of G_f fits the object")
                        if detour is None and restart < self.config.restarts:
                            # sliding there cannot end in a grasp, but it can move the object to
                            # where other preshapes and manipulations apply (§4.2)
                            slide = self._timed("pregrasp", self._slide, adapted, current, bounds, rng)
                            if slide.success:
                                detour = (slide, adapted)
                        continue
                    tried_targets: list[TablePose] = []  # §4.6: each attempt slides toward another pose in F
                    for attempt in range(self.config.other_targets + 1):
                        slide = self._timed("pregrasp", self._slide, adapted, current, bounds, rng, avoid=tried_targets)
                        tried_targets.append(slide.target)
                        if not slide.success:
                            q_m = manipulation_score(bounds.distance(slide.reached.x, slide.reached.y), 1.0 - slide.valid_fraction, False,
                                                     ManipulationWeights(*self.db.rating.beta))
                            if best_partial is None or q_m > best_partial[0]:
                                best_partial = (q_m, slide, adapted)
                            failures.append(f"{adapted.name}/{manipulation.name}: {slide.reason}")
                            break
                        # with physics: first whether the goal offers a stable grasp by kinematics alone;
                        # `_landed` plays the slide, then searches the grasp with physics checks
                        grasp = self._grasp_after(types, slide, slide.target, started, physics=not self.config.physics_check)
                        if grasp.success:
                            try:
                                landed = slide.target
                                if self.config.physics_check:  # where physics puts the object, not where the slide aimed
                                    slide, landed, grasp = self._landed(pose, performed, adapted, current, slide, types, bounds,
                                                                        seed, started, grasp)
                                if grasp.success:
                                    return self._build(pose, landed, [*performed, (adapted, slide, landed)], preshape.name, grasp,
                                                       category, manipulation.name, bounds, "pregrasp", seed, started)
                            except PlanningFailure as failure:  # the arm motions or the slide in physics failed: go on searching
                                failures.append(f"{adapted.name}/{manipulation.name}: {failure}")
                                if isinstance(failure, FellShort):  # a partial manipulation by Q_m (eq. 8)
                                    q_m = manipulation_score(bounds.distance(failure.landed.x, failure.landed.y), 0.0, False,
                                                             ManipulationWeights(*self.db.rating.beta))
                                    if best_partial is None or q_m > best_partial[0]:
                                        best_partial = (q_m, failure.slide, adapted)
                                    # its slide and the corrections aimed past it all ended outside F:
                                    # another pose in the same F needs as far a slide, and the pads lose
                                    # the object on the way (a ruler's spread-fingertip drag landed 10-13 cm
                                    # short toward two targets, four of a plan's six slides in physics)
                                    break
                                continue
                        failures.append(f"{adapted.name}/{manipulation.name}: slid, but {grasp.reason}")
                        # a slide that reached F is the best manipulation by Q_m (d = 0, no violation):
                        # the §4.2 restart may go on from where it left the object
                        q_m = manipulation_score(0.0, 0.0, False, ManipulationWeights(*self.db.rating.beta))
                        if best_partial is None or q_m > best_partial[0]:
                            best_partial = (q_m, slide, adapted)
            # §4.2: no manipulation reached F — perform the best partial one and adapt again there;
            # with none, the detour (a complete slide into a region whose grasps do not fit)
            if best_partial is None and detour is not None:
                best_partial = (0.0, *detour)
                failures.append(f"{detour[1].name}: slid to where other preshapes may apply, then adapted again")
            if best_partial is None or restart == self.config.restarts:
                break
            reached = best_partial[1].reached
            self._grant(self.config.restart_share, keep=True)
            if self.config.physics_check:  # the next slide starts where physics leaves the object
                try:
                    reached = self._physics_slides(pose, [*performed, (best_partial[2], best_partial[1], reached)], seed).landed
                except PlanningFailure as failure:
                    failures.append(f"{best_partial[2].name}: the partial slide, but {failure}")
                    break
            if np.hypot(reached.x - current.x, reached.y - current.y) < 0.01:
                break
            self.stats["restarts"] = self.stats.get("restarts", 0) + 1
            performed.append((best_partial[2], best_partial[1], reached))
            current = reached
        return self._grasped_in_place(category, pose, current, performed, tried_in_place if current is pose else set(), seed,
                                      started, failures)  # §4.2 slides moved the object: every grasp type is new there

    def _grasped_in_place(self, category: ObjectCategory, pose: TablePose, current: TablePose, performed: Sequence[Performed],
                          searched: set[str], seed: int, started: float, failures: list[str]) -> Plan | None:
        """Beyond the paper (its planner fails here): no manipulation ended in a grasp — try the
        category's grasp types where the object lies at `current` (after the slides `performed`
        from `pose`), then the database's others (§7.2's "hand shapes from similar grasp
        classes": where a §4.2 slide left a jug, a box's two-handed side grasp held it), none of
        `searched` (the grasp types already searched there), which gains what the search covers;
        whether one fits comes out of the grasp search (a narrow box that would tip when slid
        may still be graspable in place). The plan's whole rest of the budgets."""
        own, types = self._in_place_types(category)
        untried = [g for name, g in types.items() if name not in searched]
        if not untried or self._budget_left(started) <= 0:
            return None
        grasp = self._grasp(untried, current, started, share=False)
        cut = (self.grasp_candidates_used >= self.caps.grasp_candidates or self.physics_checks_used >= self.caps.physics_checks
               or self.stats.get("budget_cut", False))
        # a search the budgets cut may not have reached the others (extras on this category's
        # budget): their own categories' attempts search them again with theirs
        searched.update(own if cut else (g.name for g in untried))
        if not grasp.success:
            failures.append(f"where it lies: {grasp.reason}")
            return None
        self.stats["grasped_in_place"] = True
        if grasp.grasp_type not in own:
            self.stats["grasp_type_outside_category"] = True
        try:
            return self._build(pose, current, performed, performed[-1][0].name if performed else None, grasp, category,
                               None, None, "pregrasp", seed, started)
        except PlanningFailure as failure:
            failures.append(f"where it lies, grasp found, but {failure}")
            return None

    def _in_place(self, pose: TablePose, seed: int, started: float) -> Plan:
        """The final grasp where the object lies, no slide: the classified category's grasp types,
        then the database's others, with the plan's whole budgets (the closed loop's re-planning
        of a plan whose rest is a grasp in place, `pregrasp.sim.closed_loop`)."""
        category = self._category()
        grasp = self._grasp(list(self._in_place_types(category)[1].values()), pose, started, share=False)
        if not grasp.success:
            raise PlanningFailure(f"where it lies: {grasp.reason}")
        self.stats["grasped_in_place"] = True
        return self._build(pose, pose, [], None, grasp, category, None, None, "pregrasp", seed, started)

    def _in_place_types(self, category: ObjectCategory) -> tuple[dict, dict]:
        """The grasp types searched where the object lies, by name: (the category's own, those
        followed by the database's others)."""
        own = {g: self.db.grasp_types[g] for p in category.preshapes for g in p.grasp_types}
        return own, {**own, **{name: g for name, g in self.db.grasp_types.items() if name not in own}}

    def _direct(self, pose: TablePose, rng: np.random.Generator, seed: int, started: float) -> Plan:
        types = list(self.db.grasp_types.values())
        order = rng.permutation(len(types))[: self.config.direct_grasp_types]
        reasons = []
        for i in order:
            if self._budget_left(started) <= 0 or self.grasp_candidates_used >= self.caps.grasp_candidates:
                reasons.append(f"budget used up after {self.grasp_candidates_used} grasp candidates")
                break
            grasp = self._grasp([types[i]], pose, started)
            if grasp.success:
                try:
                    return self._build(pose, pose, [], None, grasp, None, None, None, "direct", seed, started)
                except PlanningFailure as failure:
                    reasons.append(f"{types[i].name}: grasp found, but {failure}")
                    continue
            reasons.append(f"{types[i].name}: {grasp.reason}")
        raise PlanningFailure("no stable, reachable, collision-free grasp: " + "; ".join(reasons))

    def _slide(self, adapted: AdaptedPreshape, pose: TablePose, bounds: RegionBounds, rng: np.random.Generator | None,
               target: TablePose | None = None, lag: Sequence[float] = (0.0, 0.0), avoid: Sequence[TablePose] = ()) -> SlidePlan:
        """A slide of the object from `pose` into `bounds` (seeded targets, none near `avoid`), or
        toward `target` with the object expected to trail the hand by `lag`."""
        self.query.set_configuration(self.home, pose)
        sides = [h.side for h in adapted.hands]
        arm_q = {h.side: np.asarray(h.arm_q) for h in adapted.hands}
        hand_q = {h.side: dict(h.hand_q) for h in adapted.hands}
        if target is not None:
            return self.slider.plan_to(sides, arm_q, hand_q, pose, target, lag)
        return self.slider.plan(sides, arm_q, hand_q, pose, bounds, rng, avoid)

    def _tips_everywhere(self, adapted: AdaptedPreshape, pose: TablePose, category: ObjectCategory) -> bool:
        """Whether a push at the adaptation's contact height h would tip the object
        (`SlidePlanner.tips_over`: μ h (d·n_e) > r_e) toward the nearest point and the corners of
        the final region of each of its manipulations, so that its slides would all be refused."""
        self.query.set_configuration(self.home, pose)
        for h in adapted.hands:
            self.query.set_arm(h.side, np.asarray(h.arm_q))
            self.query.set_joints(dict(h.hand_q))
        height = self.slider.contact_height([h.side for h in adapted.hands])
        for manipulation in self.db.final_manipulations(category, category.preshape(adapted.name)):
            b = region_bounds(self.db, manipulation.final_region, self.scene, pose)
            near = (min(max(pose.x, b.x_min), b.x_max), min(max(pose.y, b.y_min), b.y_max))
            for x, y in (near, (b.x_min, b.y_min), (b.x_min, b.y_max), (b.x_max, b.y_min), (b.x_max, b.y_max)):
                if not self.slider.tips_over(pose, TablePose(x, y, pose.yaw), height):
                    return False
        return True

    def _grasp_after(self, types: Sequence, slide: SlidePlan, pose: TablePose, started: float, physics: bool = True,
                     robot: np.ndarray | None = None) -> GraspResult:
        """The final grasp search at `pose` after `slide`: the arm is at the object after the
        slide, so its end pose seeds the grasp IK, and its candidates' physics checks start from
        `robot` (`SlideOutcome.robot`). `physics=False`: kinematics only, without the physics
        check (`_physics_check`) of its candidates, and not counted in the candidate budget (the
        search with physics that follows evaluates the same candidates again)."""
        self.grasps.seeds = {s: (path[-1],) for s, path in slide.arm_paths.items()}
        validate, used = self.grasps.validate, self.grasp_candidates_used
        if not physics:
            self.grasps.validate = None
        try:
            with self._checks_from(robot):
                return self._grasp(types, pose, started)
        finally:
            self.grasps.seeds = {}
            self.grasps.validate = validate
            if not physics:
                self.grasp_candidates_used = used

    def _physics_slides(self, start_pose: TablePose, slides: Sequence[Performed], seed: int,
                        region: RegionBounds | None = None, replay: bool = False) -> SlideOutcome:
        """Execute the plan's slide phases (`_TrajectoryBuilder.slide_phases`) in physics, with
        the object at `start_pose`, as `pregrasp.sim` will (from the end of the first slide's free
        approach, `_play_slides`): whether the last slide ended in `region` the way the judge
        reads it, where the object comes to rest within `slide_rest_s` after the hand's retreat,
        and whether the hand let go of it before the slide's end (`SlideOutcome`). Raises
        `PlanningFailure` when the object no longer lies upright on the table.
        The kinematic slide assumes the object moves rigidly with the hand; in physics the pads
        creep under the drag (a 0.45 kg tin pulled by its lid slipped 8 cm in the hand over
        50 cm), the fingers bend back, the arm lags, and making and breaking contact pushes the
        object (the tin: 4 cm away before the slide starts). A `replay` does not count against
        the budget of slides in physics (`_play_slides`)."""
        key = (start_pose, tuple(l for _, _, l in slides[:-1]),
               *((a.name, s.object_poses[0], s.target, s.reached, s.lag, s.slow, *(tuple(np.round(p[-1], 6)) for p in s.arm_paths.values()))
                 for a, s, _ in slides))
        if key not in self._physics_landings:  # the same slide again (the §4.6 attempts may pick the same target)
            try:
                self._physics_landings[key] = self._play_slides(start_pose, slides, seed, replay)
            except PlanningFailure as failure:
                self._physics_landings[key] = str(failure)
        played = self._physics_landings[key]
        if isinstance(played, str):
            raise PlanningFailure(played)
        record, robot = played
        ended_in = judge(record, Rectangle(region.x_min, region.x_max, region.y_min, region.y_max) if region else None).slide_ok
        # where the object comes to rest after the retreat: a bat released from a drag rolls on
        # (1.2 cm during the arm's next motion), and the grasp must be planned where it stops
        landed = table_pose_of(record.hold.object_final, self.scene.object.roll_axis)
        if landed is None:
            raise PlanningFailure("in physics the slide tipped the object over")
        return SlideOutcome(bool(ended_in), landed, let_go_before_end(record.phases, self.config.let_go), robot)

    def _play_slides(self, start_pose: TablePose, slides: Sequence[Performed], seed: int,
                     replay: bool = False) -> tuple[ExecutionRecord, np.ndarray]:
        """The slide phases executed in physics (`_physics_slides`), and the robot's joint values
        after them (`commanded_state`). A `replay` (the last slide played again slowly, `_played`)
        is part of that slide's attempt: it does not count against the budget of slides in
        physics, so at most that many replays come on top."""
        if not replay and self.physics_slides_used >= self.caps.physics_slides:
            raise PlanningFailure(SLIDES_USED_UP)
        builder = _TrajectoryBuilder(self, seed)
        builder.slide_phases(start_pose, slides)
        if replay:
            self.stats["slow_replays"] = self.stats.get("slow_replays", 0) + 1
        else:
            self.physics_slides_used += 1
            self.stats["physics_slides"] = self.physics_slides_used
        # the first slide's free approach (shape the preshape, move there, let the servos arrive)
        # is planned clear of the object, which rests untouched meanwhile: physics starts where it
        # ends, as the physics check starts at the grasp approach (a stapler's 8 of 19 s simulated),
        # with the fingers' tendon-coupled joints where those commands leave them (`commanded_state`)
        initial = commanded_state(self.scene, self.start, [p.trajectory for p in builder.phases[: builder.first_contact_phase]])
        contact = builder.phases[builder.first_contact_phase:]
        phases = [Phase(p.name, p.kind, p.trajectory) for p in contact]
        record = self._timed("pregrasp", execute, self.scene, phases, initial, start_pose,
                             hold_s=self.config.slide_rest_s, hold_until_still=True, disturbance=None,
                             cache=self._physics_states)  # a slide aimed anew begins with the same approach and press
        return record, commanded_state(self.scene, initial, [p.trajectory for p in contact])

    def _landed(self, start_pose: TablePose, performed: Sequence[Performed], adapted: AdaptedPreshape, current: TablePose,
                slide: SlidePlan, types: Sequence, bounds: RegionBounds, seed: int,
                started: float, kinematic: GraspResult) -> tuple[SlidePlan, TablePose, GraspResult]:
        """The slide as physics plays it (`_played`): the slide, where it leaves the object (l),
        and the grasp there. At each landing l in F, the grasp found at the slide's goal g by
        kinematics alone (`kinematic`) is lifted in physics at l (one check, from where the
        slides leave the hands). When l lies outside F, or the grasp does not lift the object
        at l but does at g (checked once), the slide is aimed past its target by the shortfall
        (`_aimed`), up to `slide_corrections` times, unless the hand let go of the object before
        the slide's end (`SlideOutcome.let_go`); kinematics ruling out the grasp's lift
        (`ARMS_CANNOT_LIFT`: the search by kinematics alone does not plan the lift) or no check
        left also end the corrections. At last the grasp is searched, each candidate checked in
        physics, at the landing in F nearest g, and that search is returned as it is. Raises
        `FellShort` (a partial manipulation, §4.2) with the landing nearest to F when no landing
        lies in F.
        No grasp is searched in physics before the slides have left the object upright in F, and
        it is searched where the object is, not where it was aimed: a slide that tips the object
        over or falls short costs no grasp checks (a stapler's top grasp passed its check at six
        slides' goals, and each slide then tipped the stapler over; a ruler's four searches at
        the goals of slides that fell short used 7 of its 12 checks and 750 of its 1800
        candidates), and a grasp refused in physics at g may lift the object at l (a ruler whose
        landing had turned 10° from g: no grasp at g lifted it there, one searched at l did)."""
        goal = slide.target
        slide, outcome = self._played(start_pose, performed, adapted, slide, goal, bounds, seed)
        landings: list[tuple[float, SlidePlan, SlideOutcome]] = []  # the landings in F, by distance to g
        nearest: tuple[float, SlidePlan, TablePose] | None = None  # the landing nearest to F
        lifts_at_goal: bool | None = None  # whether the grasp lifts the object at g: checked once, before the first aim
        for k in range(self.config.slide_corrections + 1):
            landed = outcome.landed
            last = k == self.config.slide_corrections or outcome.let_go  # no aim past the target follows this landing
            if _landed_in(bounds, outcome):
                why = self._lift_after_slides(kinematic.hands, outcome)
                if why is None:
                    return slide, landed, kinematic
                landings.append((float(np.hypot(landed.x - goal.x, landed.y - goal.y)), slide, outcome))
                if last or why in (ARMS_CANNOT_LIFT, CHECKS_USED_UP):  # the latter: no aim makes it lift wherever the object lands
                    break
                if lifts_at_goal is None:  # an aim nearer g helps only a grasp that lifts the object at g
                    with self._checks_from(outcome.robot):
                        lifts_at_goal = self._physics_check(kinematic.hands, goal) is None
                if not lifts_at_goal:
                    break
            elif nearest is None or bounds.distance(landed.x, landed.y) < nearest[0]:
                nearest = (bounds.distance(landed.x, landed.y), slide, landed)
            if last:
                break
            aimed = self._aimed(start_pose, performed, adapted, current, slide, goal, landed, bounds, seed)
            if aimed is None:
                break
            slide, outcome = aimed
        if landings:
            _, slide, outcome = min(landings, key=lambda item: item[0])
            return slide, outcome.landed, self._grasp_after(types, slide, outcome.landed, started, robot=outcome.robot)
        _, slide, landed = nearest
        raise FellShort(f"in physics the slide leaves the object at ({landed.x:.3f}, {landed.y:.3f}), outside the final region", slide, landed)

    def _lift_after_slides(self, hands: Sequence[HandGrasp], outcome: SlideOutcome) -> str | None:
        """Why the hands, from where the slides just played leave them (`SlideOutcome.robot`),
        fail to reach their approach poses free (`_approach_free`) or to lift the object where it
        landed in physics (`_physics_check`); None when they lift it."""
        with self._checks_from(outcome.robot):
            if not self._approach_free(hands, outcome.landed):
                return NO_FREE_APPROACH
            return self._physics_check(hands, outcome.landed)

    def _played(self, start_pose: TablePose, performed: Sequence[Performed], adapted: AdaptedPreshape, slide: SlidePlan,
                goal: TablePose, bounds: RegionBounds, seed: int) -> tuple[SlidePlan, SlideOutcome]:
        """`_physics_slides` of the slide at its cruise speed; when that leaves the object outside
        F (or tips it over), the slide played at the slow speed throughout (`SlidePlan.slow`)
        instead, if that ends in F or nearer to it. (the slide as played, its outcome)."""
        careful = replace(slide, slow=True)

        def play(s: SlidePlan) -> tuple[SlidePlan, SlideOutcome]:
            return s, self._physics_slides(start_pose, [*performed, (adapted, s, goal)], seed, bounds, replay=s is careful)

        try:
            cruised = play(slide)
        except PlanningFailure as failure:
            if slide.slow or str(failure) == SLIDES_USED_UP:
                raise
            try:
                return play(careful)
            except PlanningFailure:
                raise failure from None
        if slide.slow or _landed_in(bounds, cruised[1]):
            return cruised
        try:
            slowed = play(careful)
        except PlanningFailure:
            return cruised

        def away(outcome: SlideOutcome) -> float:
            return bounds.distance(outcome.landed.x, outcome.landed.y)

        return slowed if _landed_in(bounds, slowed[1]) or away(slowed[1]) < away(cruised[1]) else cruised

    def _approach_free(self, hands: Sequence[HandGrasp], object_pose: TablePose) -> bool:
        """Whether the opened hands at their approach poses are collision-free with the object at
        `object_pose`: the goal of the free motion to the grasp (`_TrajectoryBuilder.build`). A
        grasp found at a slide's goal and reused where physics left the object (turned by a few
        degrees) may have its approach inside the object there."""
        self.query.set_configuration(self.home, object_pose)
        for h in hands:
            self.query.set_arm(h.side, np.asarray(h.approach_arm_q))
            self.query.set_joints(h.open_hand_q)
        return not self.query.in_collision()

    def _aimed(self, start_pose: TablePose, performed: Sequence[Performed], adapted: AdaptedPreshape, current: TablePose,
               slide: SlidePlan, goal: TablePose, landed: TablePose, bounds: RegionBounds,
               seed: int) -> tuple[SlidePlan, SlideOutcome] | None:
        """The slide aimed past its target t by the shortfall, t' = t + (g − l) (a fixed-point
        iteration on the physical landing l of the goal g), or by half of it when the arm cannot
        make that slide or retreat from it; with its outcome in physics (`_physics_slides`).
        None when neither can be made."""
        for step in (1.0, 0.5):
            aim = TablePose(slide.target.x + step * (goal.x - landed.x), slide.target.y + step * (goal.y - landed.y), slide.target.yaw)
            lag = (aim.x - goal.x, aim.y - goal.y)  # where the object is expected to trail the hand
            again = self._slide(adapted, current, bounds, None, target=aim, lag=lag)
            if not again.success:
                continue
            again = replace(again, slow=slide.slow)  # at the speed the slide it corrects was played
            try:
                return again, self._physics_slides(start_pose, [*performed, (adapted, again, goal)], seed, bounds)
            except PlanningFailure:
                continue
        return None

    def _has_hands_for(self, grasp_type) -> bool:
        """Whether the robot has every hand the grasp type uses."""
        return set(grasp_type.hand_names) <= set(self.robot.sides)

    def _fits(self, grasp_type) -> bool:
        """Whether the object's extent across the grasp lies in the grasp type's aperture (±20 %).

        The extent the hand spans: through the object's thickness when the hand comes from its
        near or far side or from below (the edge grasps: thumb under, fingers on top), across its
        footprint (the narrower horizontal extent) when it comes from above or a lateral side."""
        extents = np.asarray(self.scene.object.extents, dtype=float)
        low, high = grasp_type.aperture
        lead = grasp_type.hand_names[0]
        approach = grasp_type.approach.get(lead, "top")
        span = float(extents[2]) if approach in ("near", "far", "bottom") else float(min(extents[0], extents[1]))
        return 0.8 * low <= span <= 1.2 * high

    def _grasp(self, grasp_types: Sequence, pose: TablePose, started: float, share: bool = True) -> GraspResult:
        """The first stable grasp of `grasp_types` (in order) at `pose`. With `share` the search
        uses at most `grasp_candidates` candidates over all its types and `search_physics_checks`
        physics checks, else whatever the plan's current caps leave."""
        search_left = self.config.grasp_candidates if share else self.caps.grasp_candidates
        if share:
            self._check_limit = min(self.caps.physics_checks, self.physics_checks_used + self.config.search_physics_checks)
        try:
            return self._timed("grasp", self._search_types, grasp_types, pose, search_left)
        finally:
            self._check_limit = None

    def _search_types(self, grasp_types: Sequence, pose: TablePose, search_left: int) -> GraspResult:
        """`_grasp`'s search, the grasp types in turn, with at most `search_left` candidates."""
        last = None
        fitting = [g for g in grasp_types if self._fits(g)]
        self.stats["grasp_types_pruned"] = self.stats.get("grasp_types_pruned", 0) + len(grasp_types) - len(fitting)
        grasp_types = fitting
        if self.scene.object.roll_axis is not None:
            # a body of revolution lying on its side rolls out of a pinch (its contacts on either
            # side move apart tangentially as the fingers give under the load); a power grasp
            # rests the palm on it and curls the fingers under it: those first
            grasp_types = sorted(grasp_types, key=lambda g: g.palm_hold is None)
        if self.grasps.preferred is not None:  # the preferred grasp's type first
            grasp_types = sorted(grasp_types, key=lambda g: g.name != self.grasps.preferred.grasp_type)
        for grasp_type in grasp_types:
            if not self._has_hands_for(grasp_type):
                continue
            left = min(self.caps.grasp_candidates - self.grasp_candidates_used, search_left)
            if left <= 0:
                break
            self.query.set_configuration(self.home, pose)
            result = self.grasps.search(template_from_grasp_type(grasp_type), pose, limit=left)
            self.grasp_candidates_used += result.candidates
            search_left -= result.candidates
            if result.reason.endswith("(time limit)"):
                self.stats["budget_cut"] = True  # the search's wall-clock safety net: not repeatable
            last = result
            if result.success or result.reason.endswith(f"({CHECKS_USED_UP})"):
                break
        if last is None:
            why = ("the plan's grasp search budget is used up" if self.grasp_candidates_used >= self.caps.grasp_candidates
                   else "no grasp type whose aperture fits the object, for the robot's hands")
            return GraspResult(False, "", (), (), 0.0, 0, why, 0.0)
        if not last.success:
            why = ", ".join(f"{k} {v}" for k, v in sorted(self.grasps.rejections.items(), key=lambda kv: -kv[1])[:3])
            last = replace(last, reason=f"no stable grasp ({why})" if why else last.reason)
        return last

    @contextlib.contextmanager
    def _checks_from(self, q: np.ndarray | None):
        """Physics checks made meanwhile start the hands from `q` (`_physics_check`; None: the plan's start)."""
        previous, self._check_from = self._check_from, q
        try:
            yield
        finally:
            self._check_from = previous

    def _physics_check(self, hands: Sequence[HandGrasp], object_pose: TablePose) -> str | None:
        """Close, squeeze and lift a kinematically stable grasp in physics (`pregrasp.sim`, the
        judge's contact model): the hands start at their approach poses with the fingers open and
        the object at rest at `object_pose`; the phases are the plan's own (approach, dwell,
        `grasp_tail`, the whole lift) and a hold of `physics_hold_s`. Fails when the object rose less than `physics_rise` of it
        (the kinematic test assumes rigid contacts at the planned points; in physics the pads
        squeeze, roll and slip). The hands come to the approach from where the slides just played
        leave them (in a search after them, `_checks_from`), else from the plan's start: that
        decides where the fingers' tendon-coupled joints hang (`commanded_state`; opened after a
        slide's press, a CD's J0 stood 0.155 rad more flexed than the open hand's nominal values).
        Returns the reason it failed, or None."""
        builder = _TrajectoryBuilder(self, 0)
        for h in hands:
            builder.state.update(builder._ik_joint_values(h.side, h.approach_arm_q))
            builder.state.update(h.open_hand_q)
        before = self.start if self._check_from is None else self._check_from
        opened = np.array([builder.state[n] for n in self._names])
        moved = [k for k, n in enumerate(self._names) if opened[k] != before[k]]
        initial = commanded_state(self.scene, before, [JointTrajectory.from_samples(
            tuple(self._names[k] for k in moved), np.stack([before[moved], opened[moved]]), self.config.dt)] if moved else [])
        followers = [p.follower for p in tendon_plays(self.scene)]
        key = (round(object_pose.x, 4), round(object_pose.y, 4), round(object_pose.yaw, 4), *np.round(initial[followers], 3),
               *((h.side, *np.round(h.arm_q, 4), *np.round(list(h.hand_q.values()), 4)) for h in hands))
        if key in self._physics_verdicts:  # the same grasp again (e.g. after a §4.2 restart)
            return self._physics_verdicts[key]
        if self.physics_checks_used >= (self.caps.physics_checks if self._check_limit is None else self._check_limit):
            return CHECKS_USED_UP
        try:
            builder.grasp_tail(hands, object_pose)  # the plan's own last phases
        except PlanningFailure:  # kinematics alone rules it out: no physics check spent on it
            self._physics_verdicts[key] = ARMS_CANNOT_LIFT
            return ARMS_CANNOT_LIFT
        self.physics_checks_used += 1
        self.stats["physics_checks"] = self.physics_checks_used
        self._physics_verdicts[key] = why = self._physics_lift(builder, initial, hands, object_pose)
        return why

    def _physics_lift(self, builder: _TrajectoryBuilder, initial: np.ndarray, hands: Sequence[HandGrasp], object_pose: TablePose) -> str | None:
        cfg = self.config
        phases = [Phase(p.name, p.kind, p.trajectory, hands[0].side) for p in builder.phases]
        ended = []

        def unlifted(phase: PhaseRecord, rest: np.ndarray) -> bool:
            """After the last phase: the object is lower than the judge's `lifted` needs, so the
            check has failed whatever the hold would do; no hold is simulated."""
            ended.append(phase.name)
            return len(ended) == len(phases) and float(phase.object_final[2] - rest[2]) < LIFT_MIN_M

        rest_z = float(self.scene.object_pose_qpos(object_pose)[2])
        at_lift: list[float] = []  # palm and object heights when the lift begins

        def falling_behind(name: str, obj: np.ndarray, palm: np.ndarray) -> bool:
            """During the lift: the object has slipped so far down in the hand that, slipping no
            further, it ends below `physics_rise` of the lift, the check's pass mark (drop d of
            the object relative to the palm since the lift began, rise r0 of the object above its
            rest then: it ends at most lift_height − d + r0 up), with `LIFT_ABORT_MARGIN_M` to
            spare. An object that slid down a hand does not climb back up it."""
            if name != "lift":
                return False
            if not at_lift:
                at_lift.extend((float(palm[2]), float(obj[2])))
                return False
            drop = (float(palm[2]) - at_lift[0]) - (float(obj[2]) - at_lift[1])
            best = cfg.lift_height - drop + (at_lift[1] - rest_z)
            return best < cfg.physics_rise * cfg.lift_height - LIFT_ABORT_MARGIN_M

        record = execute(self.scene, phases, initial, object_pose, settle_s=0.02, hold_s=cfg.physics_hold_s, disturbance=None,
                         stop=unlifted, watch=falling_behind)
        verdict = judge(record)  # the judge's own lifted and held tests, and at least `physics_rise` of the lift
        rise = float(record.hold.object_final[2] - record.rest_pose[2])
        if not verdict.lifted or rise < cfg.physics_rise * cfg.lift_height:
            return "not lifted in physics"
        if not verdict.held:
            return "not held in physics"
        return None

    # ------------------------------------------------------------------------------------------
    def _failed(self, pose: TablePose, strategy: str, seed: int, reason: str, started: float) -> Plan:
        obj = self.scene.object
        total = time.perf_counter() - started
        return Plan(
            robot=self.robot.description.name, object=obj.name, object_mass=obj.mass, object_extents=tuple(map(float, obj.extents)),
            strategy=strategy, seed=seed, success=False, failure=reason, start_pose=pose, final_pose=None, category=None,
            preshape=None, manipulation=None, grasp_type=None, epsilon=None, slid=False, final_region=None, hands=(),
            initial_configuration=dict(zip(self._names, map(float, self.start))), phases=(),
            timings_s={**self.timers, "total": total}, stats={**self.stats, "grasp_rejections": dict(self.grasps.rejections)},
        )

    def _build(self, start_pose: TablePose, grasp_pose: TablePose, slides: Sequence[Performed],
               preshape: str | None, grasp: GraspResult, category: ObjectCategory | None, manipulation: str | None,
               bounds: RegionBounds | None, strategy: str, seed: int, started: float) -> Plan:
        t0 = time.perf_counter()
        try:
            phases = _TrajectoryBuilder(self, seed).build(start_pose, slides, grasp, grasp_pose)
        finally:
            self.timers["trajectory"] += time.perf_counter() - t0
        obj = self.scene.object
        total = time.perf_counter() - started
        return Plan(
            robot=self.robot.description.name, object=obj.name, object_mass=obj.mass, object_extents=tuple(map(float, obj.extents)),
            strategy=strategy, seed=seed, success=True, failure="", start_pose=start_pose, final_pose=grasp_pose,
            category=category.name if category else None, preshape=preshape, manipulation=manipulation, grasp_type=grasp.grasp_type,
            epsilon=grasp.epsilon, slid=bool(slides),
            final_region={"x_min": bounds.x_min, "x_max": bounds.x_max, "y_min": bounds.y_min, "y_max": bounds.y_max} if bounds else None,
            hands=tuple(h.side for h in grasp.hands), initial_configuration=dict(zip(self._names, map(float, self.start))),
            phases=tuple(phases), timings_s={**self.timers, "total": total},
            stats={**self.stats, "grasp_candidates": grasp.candidates}, grasp_object_pose=grasp.object_pose,
        )


class _TrajectoryBuilder:
    """Turns the chosen preshape, slide and grasp into timed joint trajectories (module docstring)."""

    def __init__(self, planner: Planner, seed: int):
        self.p = planner
        self.query = planner.query
        self.robot = planner.robot
        self.seed = seed
        self.dt = planner.config.dt
        self.state = {n: float(v) for n, v in zip(planner._names, planner.start)}
        self.phases: list[PlanPhase] = []
        self.first_contact_phase = 0  # phases before it move in free space only (`slide_phases`)
        self.settle_s = planner.settle_s
        self.servo_speed = planner.servo_speed

    # -- helpers
    def _joints(self, sides: Sequence[str]) -> list[str]:
        return [j for s in sides for j in self.robot.ik_joints(s) + self.robot.finger_joints(s)]

    def _vector(self, names: Sequence[str], values: Mapping[str, float] | None = None) -> np.ndarray:
        source = {**self.state, **(values or {})}
        return np.array([source[n] for n in names])

    def _sync_query(self, object_pose: TablePose) -> None:
        self.query.set_configuration(np.array([self.state[n] for n in self.p._names]), object_pose)

    def _append(self, name: str, kind: str, trajectory: JointTrajectory, object_moves: bool = False) -> None:
        self.phases.append(PlanPhase(name, kind, trajectory, object_moves))
        self.state.update(zip(trajectory.joint_names, map(float, trajectory.end)))

    def _straight(self, name: str, kind: str, names: Sequence[str], goal: Mapping[str, float], object_moves: bool = False) -> None:
        """A straight joint-space move, time-parametrised within the limits."""
        start = self._vector(names)
        end = self._vector(names, goal)
        self._append(name, kind, time_parametrize(np.stack([start, end]), tuple(names), *self._motion_limits(names), self.dt), object_moves)

    def _motion_limits(self, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """Per joint, the velocity and acceleration limits of free and approach motions: `arm_speed`
        s of the joint limits (accelerations s²), velocities at most what the joint's servo can
        follow (`_servo_speed_limits`). Per joint, so that a joint the servo slows does not slow
        the others, nor their accelerations (a path slowed as a whole by the slowest servo's
        ratio 0.2 had 0.2 rad/s² left: a CD's 5-waypoint move to the grasp took 14.5 s, 6.6 s
        with these limits)."""
        speed = self.p.config.arm_speed
        vmax = np.minimum(speed * velocity_limits(self.robot, names), self._servo_limits(names))
        return vmax, speed**2 * acceleration_limits(self.robot, names)

    def _planned(self, name: str, kind: str, names: Sequence[str], goal: Mapping[str, float], object_pose: TablePose, allow=()) -> None:
        """A collision-free motion by RRT-Connect (straight when the segment is free). When the
        joint motion of two arms is not found, the arms move one after the other, in either
        order (the other arm held at its start, then at its goal): a sequence of two motions in
        the 31-D subspaces of one arm and hand is much easier for RRT-Connect to find than one
        in their 62-D product, and it exists whenever each arm's path avoids the other arm's
        end pose (e.g. two palms coming down on either side of a box)."""
        try:
            self._planned_once(name, kind, names, goal, object_pose, allow)
            return
        except PlanningFailure as failure:
            sides = [s for s in self.robot.sides if any(n in names for n in self._joints([s]))]
            if len(sides) < 2:
                raise
            first = failure
        for order in (sides, sides[::-1]):
            count, state = len(self.phases), dict(self.state)
            try:
                for side in order:
                    part = [n for n in self._joints([side]) if n in names]
                    self._planned_once(name, kind, part, {n: goal[n] for n in part if n in goal}, object_pose, allow)
                return
            except PlanningFailure:
                del self.phases[count:]
                self.state = state
        raise first

    def _planned_once(self, name: str, kind: str, names: Sequence[str], goal: Mapping[str, float], object_pose: TablePose,
                      allow=()) -> None:
        """One RRT-Connect motion of `names` (`_planned`)."""
        self._sync_query(object_pose)
        start = self._vector(names)
        end = self._vector(names, goal)
        vmax, amax = self._motion_limits(names)
        cfg = self.p.config

        def motion(clearance: float):
            return plan_motion(self.query, names, start, end, allow_object=allow, seed=self.seed, time_limit=cfg.motion_time_s,
                               max_checks=cfg.motion_checks, dt=self.dt, vmax=vmax, amax=amax, object_clearance=clearance)

        result = motion(cfg.move_clearance)
        if not result.success and result.path.invalid_endpoint is not None:
            result = motion(0.0)  # its start or goal lies nearer the object than the clearance: as near as they are
            self.p.stats["moves_without_clearance"] = self.p.stats.get("moves_without_clearance", 0) + 1
        if not result.success:
            raise PlanningFailure(f"no collision-free arm motion for '{name}': {result.reason}")
        self._append(name, kind, result.trajectory)

    def _servo_limits(self, names: Sequence[str]) -> np.ndarray:
        return np.array([self.servo_speed.get(n, np.inf) for n in names])

    def _through(self, name: str, kind: str, names: Sequence[str], waypoints: np.ndarray,
                 step_time: float | np.ndarray, object_moves: bool) -> None:
        """Motion through dense waypoints (a slide or a lift): step k takes at least `step_time`
        (one value for all steps, or one per step) and no joint exceeds its velocity limit."""
        vmax = np.minimum(velocity_limits(self.robot, names), self._servo_limits(names))
        least = np.broadcast_to(np.asarray(step_time, dtype=float), (max(len(waypoints) - 1, 0),))
        samples = [waypoints[0]]
        for a, b, t in zip(waypoints[:-1], waypoints[1:], least):
            duration = max(float(t), float(np.max(np.abs(b - a) / vmax)))
            n = max(1, int(np.ceil(duration / self.dt)))
            samples += [a + (b - a) * k / n for k in range(1, n + 1)]
        self._append(name, kind, JointTrajectory.from_samples(tuple(names), np.array(samples), self.dt), object_moves)

    def _dwell(self, name: str, kind: str, names: Sequence[str], duration: float | None = None) -> None:
        """Hold the last command for `duration` (default: the servos' settling time) so that the
        arm arrives where the plan says before the next phase starts (physics: position servos
        lag behind a moving command)."""
        q = self._vector(names)
        n = max(1, int(np.ceil((self.settle_s if duration is None else duration) / self.dt)))
        self._append(name, kind, JointTrajectory.from_samples(tuple(names), np.repeat(q[None], n + 1, axis=0), self.dt))

    def _press_directions(self, adapted: AdaptedPreshape, object_pose: TablePose) -> dict[str, float]:
        """Per joint of each touching finger, the direction (largest joint ±1) that moves its pad
        into the object at the contact pose. The adaptation moved each finger from the template
        toward the surface: along hand_q − template_hand_q when the template's pad lay outside
        the object, back out of it (the reverse) when the template's pad lay inside."""
        out: dict[str, float] = {}
        for h in adapted.hands:
            q = dict(h.hand_q)
            self.query.set_configuration(np.array([self.state[n] for n in self.p._names]), object_pose)
            self.query.set_arm(h.side, np.asarray(h.arm_q))
            self.query.set_joints(dict(h.template_hand_q))
            touching = {c.finger for c in h.contacts if c.in_contact}
            for chain in finger_chains(self.p.scene, h.side):
                if chain.name not in touching:
                    continue
                joints = [j for j in chain.joints if j in q and j in h.template_hand_q]
                delta = np.array([q[j] - h.template_hand_q[j] for j in joints])
                if np.max(np.abs(delta), initial=0.0) < 1e-6:
                    continue
                inside = self.query.geom_distance(chain.distal_geom)[0] < 0.0
                direction = (-delta if inside else delta) / np.max(np.abs(delta))
                out.update(zip(joints, map(float, direction)))
        return out

    def drag_pads(self, adapted: AdaptedPreshape, object_pose: TablePose) -> list[tuple[FingerChain, np.ndarray, np.ndarray]]:
        """The touching pads on the object's top and the force each applies to it for a drag by
        friction (§3.1): the pads' friction must beat the table's, μ_h F ≥ μ_t (m g + F), so
        F = s μ_t m g / (μ_h − μ_t) (s = `press_force_safety`; μ_h the hand's, μ_t the object's
        on the table), shared equally, pressed into the top along its inward normal. [(chain,
        contact point, force on the object)]; empty when no pad is on the top, or when μ_h ≤ μ_t
        (no press drags the object by friction then)."""
        obj = self.p.scene.object
        mu_h, mu_t = HAND_FRICTION, obj.friction
        if mu_h <= mu_t:
            return []
        rot = yaw_rotation(object_pose.yaw)
        hull = obj.mesh.convex_hull
        normals = np.asarray(hull.face_normals) @ rot.T
        centre = np.array([object_pose.x, object_pose.y, self.p.scene.table.top_z + obj.extents[2] / 2])
        offsets = -np.einsum("ij,ij->i", normals, np.asarray(hull.vertices)[np.asarray(hull.faces)[:, 0]] @ rot.T)
        pads = []
        for h in adapted.hands:
            chains = {c.name: c for c in finger_chains(self.p.scene, h.side)}
            for c in h.contacts:
                if not c.in_contact or c.finger not in chains:
                    continue
                point = np.asarray(c.object_point)
                face = int(np.argmax(normals @ (point - centre) + offsets))  # the face the pad lies on
                if normals[face, 2] > 0.7:
                    pads.append((chains[c.finger], point, normals[face]))
        force = self.p.config.press_force_safety * mu_t * obj.mass * GRAVITY / (mu_h - mu_t)
        return [(chain, point, -force / len(pads) * n) for chain, point, n in pads]

    def _finger_push(self, pads: Sequence[tuple[FingerChain, np.ndarray, np.ndarray]]) -> dict[str, float]:
        """Finger joint offsets past contact whose servo torques τ = Jᵀ f push each pad with its
        force f (Δq = K⁻¹ Jᵀ f, J the pad point's Jacobian in the finger's independent joints,
        followers by their tendon coupling), at the query's current state (the contact pose)."""
        out: dict[str, float] = {}
        for chain, point, force in pads:
            jac = chain.fold_jacobian(self.query.point_jacobian(chain.distal_body, point, chain.dofs))
            free = [chain.joints[i] for i in chain.free]
            delta = np.zeros(len(chain.joints))
            delta[chain.free] = [t / self.p.servo_gains[j] if j in self.p.servo_gains else 0.0 for j, t in zip(free, jac.T @ force)]
            for follower, leader, ratio in chain.couplings:
                delta[follower] = ratio * delta[leader]
            out.update(zip(chain.joints, map(float, delta)))
        return out

    def _arm_push(self, adapted: AdaptedPreshape, pads: Sequence[tuple[FingerChain, np.ndarray, np.ndarray]],
                  paths: Mapping[str, np.ndarray], object_pose: TablePose, fingers: Mapping[str, float]) -> dict[str, np.ndarray]:
        """Each arm's slide path with its joints commanded past the path by the offsets whose
        servo torques τ = Σ_i J(p_i)ᵀ f_i push the pads with their forces (Δq = K⁻¹ τ, J the pad
        point's Jacobian in the arm and wrist joints, the points carried along with the palm at
        each waypoint), within the joint limits. Also sets the query to the contact pose."""
        m = self.p.scene.model
        out = {s: p.copy() for s, p in paths.items()}
        self._sync_query(object_pose)
        self.query.set_joints(dict(fingers))
        for h in adapted.hands:
            own = [(chain, point, force) for chain, point, force in pads if chain.side == h.side]
            if not own:
                continue
            joints = self.robot.ik_joints(h.side)
            dofs, _ = arm_servo_limits(self.p.scene, h.side)
            gains = np.array([self.p.servo_gains[j] for j in joints])
            limits = np.array([m.joint(j).range for j in joints])
            self.query.set_arm(h.side, paths[h.side][0])
            palm0 = self.query.palm_pose(h.side)
            local = [(chain, palm0.rot.T @ (point - palm0.pos), force) for chain, point, force in own]
            for k, q in enumerate(paths[h.side]):
                self.query.set_arm(h.side, q)
                palm = self.query.palm_pose(h.side)
                torque = sum(self.query.point_jacobian(chain.distal_body, palm.pos + palm.rot @ p, dofs).T @ f for chain, p, f in local)
                out[h.side][k] = np.clip(q + torque / gains, limits[:, 0], limits[:, 1])
        self._sync_query(object_pose)
        return out

    def _pressed(self, adapted: AdaptedPreshape, directions: Mapping[str, float], amount: float) -> dict[str, float]:
        """The adapted fingers commanded `amount` rad (largest joint of each finger) past contact
        into the object (negative: away from it), within the joint limits."""
        m = self.p.scene.model
        q = {k: v for h in adapted.hands for k, v in h.hand_q.items()}
        return {k: float(np.clip(v + amount * directions.get(k, 0.0), *m.joint(k).range)) for k, v in q.items()}

    def _ik_joint_values(self, side: str, q: Sequence[float]) -> dict[str, float]:
        return dict(zip(self.robot.ik_joints(side), map(float, q)))

    # -- the phases
    def build(self, start_pose: TablePose, slides: Sequence[Performed], grasp: GraspResult, grasp_pose: TablePose) -> list[PlanPhase]:
        """Phases for the slides performed in order (more than one after a §4.2 restart), then the
        grasp of the object lying at `grasp_pose`."""
        self.slide_phases(start_pose, slides)
        sides = [h.side for h in grasp.hands]
        names = self._joints(sides)
        opened = {k: v for h in grasp.hands for k, v in h.open_hand_q.items()}
        approach_q = {k: v for h in grasp.hands for k, v in self._ik_joint_values(h.side, h.approach_arm_q).items()}
        self._planned("to grasp", "move", names, {**opened, **approach_q}, grasp_pose)
        self._dwell("arrive at grasp approach", "move", names)
        self.grasp_tail(grasp.hands, grasp_pose)
        return self.phases

    def slide_phases(self, start_pose: TablePose, slides: Sequence[Performed]) -> None:
        """Per slide: shape the preshape, approach, reach the object, press, slide, release and
        retreat. Each slide starts where the one before left the object (its `landed` pose); the
        retreat is checked against where the slide expects the object (`SlidePlan.expected_end`:
        the same in planning, in its physics prediction and in the plan)."""
        cfg = self.p.config
        object_pose = start_pose
        for k, (adapted, slide, landed) in enumerate(slides):
            sides = [h.side for h in adapted.hands]
            names = self._joints(sides)
            template = {k: v for h in adapted.hands for k, v in h.template_hand_q.items()}
            self._straight("shape preshape", "preshape", names, template)
            start_q = {k: v for h in adapted.hands for k, v in self._ik_joint_values(h.side, h.start_arm_q).items()}
            self._planned("approach preshape", "approach", names, start_q, object_pose)
            self._dwell("arrive at preshape", "approach", names)
            if k == 0:
                self.first_contact_phase = len(self.phases)
            contact_q = {k: v for h in adapted.hands for k, v in self._ik_joint_values(h.side, h.arm_q).items()}
            self._straight("reach object", "approach", names, contact_q)
            self._dwell("arrive at object", "approach", names)
            directions = self._press_directions(adapted, object_pose)
            # the pads on the top press with the force whose friction drags the object (`drag_pads`):
            # fingers and arm commanded past contact by what their servos need for it
            pads = self.drag_pads(adapted, object_pose)
            pressed = self._pressed(adapted, directions, cfg.press)
            self._sync_query(object_pose)  # the hand at the contact, its fingers as adapted: the pads' Jacobians
            self.query.set_joints({k: v for h in adapted.hands for k, v in h.hand_q.items()})
            m = self.p.scene.model
            for joint, offset in self._finger_push(pads).items():
                pressed[joint] = float(np.clip(pressed[joint] + offset, *m.joint(joint).range))
            paths = {s: np.array(slide.arm_paths[s]) for s in sides}
            pushed = self._arm_push(adapted, pads, paths, object_pose, pressed)
            self._straight("press fingers", "squeeze", names,
                           {**pressed, **{k: v for s in sides for k, v in self._ik_joint_values(s, pushed[s][0]).items()}})
            self._dwell("hold press", "squeeze", names)
            waypoints = np.array([
                np.concatenate([np.concatenate([pushed[s][k], self._vector(self.robot.finger_joints(s))]) for s in sides])
                for k in range(len(slide.object_poses))
            ])
            cruise = cfg.slide_slow_speed if slide.slow else cfg.slide_speed
            times = slide_step_times(slide.object_poses, cruise, cfg.slide_slow_speed, cfg.slide_slow_start, cfg.slide_slow_end)
            self._through("slide", "slide", names, waypoints, np.maximum(times, self.dt), object_moves=True)
            self._dwell("arrive at slide end", "slide", names)
            # unload the pads, then open away from the object (the template may lie inside it:
            # returning there would press harder). Unloading lifts the palms off by `lift_off`
            # with the fingers at contact: opening fingers that still press sweep their tips
            # along the object (a 15 cm ruler held by a key drag moved 2.3 cm while they opened)
            self._straight("release", "release", names,
                           {**self._pressed(adapted, directions, 0.0),
                            **{k: v for s in sides for k, v in self._ik_joint_values(s, self._lifted_off(s, paths[s][-1])).items()}})
            self._straight("open fingers", "release", names, self._pressed(adapted, directions, -cfg.press))
            self._retreat(sides, names, slide.expected_end)
            object_pose = landed
            self._sync_query(landed)
            if self.query.in_collision():
                # physics left the object nearer the retreated hand than the slide expected (a
                # 3.85 kg jug pushed by the palm to the body centre came to rest 3.6 mm into the
                # wrist's link there): up and away once more before the next motion is planned (a
                # move, not a retreat: the closed loop counts slides by their retreats)
                self._retreat(sides, names, landed, name="clear the object", kind="move")

    def grasp_tail(self, hands: Sequence[HandGrasp], object_pose: TablePose) -> None:
        """From the hands at their approach poses: in to the grasp, (two hands) press the palms
        toward each other, close (squeezed past contact), hold, lift by `lift_height`."""
        names = self._joints([h.side for h in hands])
        grasp_q = {k: v for h in hands for k, v in self._ik_joint_values(h.side, h.arm_q).items()}
        self._straight("grasp approach", "grasp", names, grasp_q)
        self._dwell("arrive at grasp", "grasp", names)
        if len(hands) > 1:
            self._press_palms(hands, names, object_pose)
        closed = {k: v for h in hands for k, v in h.hand_q.items()}
        opened = {k: v for h in hands for k, v in h.open_hand_q.items()}
        self._straight("close hand", "close", names, _squeezed(self.robot, closed, self.p.config.squeeze, opened))
        self._dwell("hold grip", "close", names)
        self._lift(hands, names, object_pose, self.p.config.lift_height)

    def _lifted_off(self, side: str, q: np.ndarray) -> np.ndarray:
        """The arm joints `q` with the palm raised straight up by `lift_off`, its orientation kept
        (IK from `q`); `q` itself where the arm cannot rise that far."""
        self.query.set_arm(side, q)
        palm = self.query.palm_pose(side)
        result = arm_ik(self.robot, side).solve(Pose(palm.pos + np.array([0.0, 0.0, self.p.config.lift_off]), palm.rot), seed=q)
        return result.q if result.success else np.asarray(q)

    def _retreat(self, sides: Sequence[str], names: Sequence[str], object_pose: TablePose, name: str = "retreat",
                 kind: str = "retreat") -> None:
        """Each palm straight up by `retreat`, or by half of it where the arm cannot go that high
        collision-free (a hand close to the body: raising it folds the elbow onto the shoulder);
        failing both, the same distances up and away from the shoulder at 45° (the elbow
        unfolds as the hand rises)."""
        goal = {}
        self._sync_query(object_pose)
        for side in sides:
            palm = self.query.palm_pose(side)
            def free(q: np.ndarray, side: str = side) -> bool:
                self.query.set_arm(side, q)
                return not self.query.in_collision()

            seed = self._vector(self.robot.ik_joints(side))
            outward = palm.pos[:2] - self.query.shoulder_position(side)[:2]
            outward = outward / max(float(np.linalg.norm(outward)), 1e-9)
            up, away = np.array([0.0, 0.0, 1.0]), np.array([outward[0], outward[1], 1.0]) / np.sqrt(2.0)
            for direction, height in itertools.product((up, away), (self.p.config.retreat, self.p.config.retreat / 2)):
                result = arm_ik(self.robot, side).solve(Pose(palm.pos + height * direction, palm.rot), seed=seed, accept=free)
                if result.success:
                    break
            if not result.success:
                raise PlanningFailure(f"the {side} hand cannot retreat from the object after the slide")
            goal.update(self._ik_joint_values(side, result.q))
        self._straight(name, kind, names, goal)

    def _press_palms(self, hands: Sequence[HandGrasp], names: Sequence[str], object_pose: TablePose) -> None:
        """Move each palm along its normal, into the object, by `palm_depth`: with two hands the
        palms squeeze the object between them (physics: finger servos alone press ~1–5 N per
        digit, and the arms' soft distal joints give way ~7 mm, which drops a heavy box). Where
        an arm cannot reach that deep, both press with one multiple of the carrying force fewer,
        down to the force that just carries the object; the plan's physics check says whether
        that lifts it (a 3.85 kg jug far right: the left palm could not reach the depth of 3
        multiples, and pressing with fewer the jug was lifted and held)."""
        self._sync_query(object_pose)
        palms = {h.side: self.query.palm_pose(h.side) for h in hands}
        seeds = {h.side: self._vector(self.robot.ik_joints(h.side)) for h in hands}
        safety = self.p.config.palm_force_safety
        for multiple in (safety, *range(math.ceil(safety) - 1, 0, -1)):  # e.g. 3, 2, 1
            goal = {}
            for h in hands:
                palm = palms[h.side]
                normal = -palm.rot[:, 1]  # palm frame y = −r, r the palm normal
                depth = self.palm_depth(h.side, palm.pos + palm.rot @ self.p.grasps.palm_contact(h.side), normal, len(hands), multiple)
                result = arm_ik(self.robot, h.side).solve(Pose(palm.pos + depth * normal, palm.rot), seed=seeds[h.side], max_iterations=40)
                if not result.success:
                    unreached = h.side
                    break
                goal.update(self._ik_joint_values(h.side, result.q))
            else:
                self._straight("press palms", "close", names, goal)
                return
        raise PlanningFailure(f"the {unreached} palm cannot press the object")

    def arm_compliance(self, side: str, point: np.ndarray, direction: np.ndarray) -> float:
        """The compliance (m/N) of the `side` arm's and wrist's position servos at `point` of its
        palm along the unit `direction`: c = dᵀ J K⁻¹ Jᵀ d, J the point's Jacobian in the arm and
        wrist joints at the current state, K their servo gains (a force F along d moves the point
        F c back from where the servos are commanded)."""
        dofs, _ = arm_servo_limits(self.p.scene, side)
        jac = self.query.point_jacobian(self.p.scene.model.body(self.robot.palm_body(side)).id, point, dofs)
        return float(direction @ jac @ np.diag([1.0 / self.p.servo_gains[j] for j in self.robot.ik_joints(side)]) @ jac.T @ direction)

    def palm_depth(self, side: str, point: np.ndarray, normal: np.ndarray, palms: int, safety: float | None = None) -> float:
        """How far (m) a palm is commanded into the object (at least `palm_press`) so that its
        position servos press it with the force whose friction carries the object, times
        `safety` (default `palm_force_safety`): F = s m g / (palms μ), μ the hand's friction, through the servos'
        compliance along the palm normal at its contact point (`arm_compliance`) (physics: a
        1.5 kg book squeezed by two palms 1 cm deep, ~10 N each, slid out of them; 1.5 cm,
        ~19 N, lifted it at one pose; at others it still slid out: `palm_force_safety`)."""
        safety = self.p.config.palm_force_safety if safety is None else safety
        force = safety * self.p.scene.object.mass * GRAVITY / (palms * HAND_FRICTION)
        return max(self.p.config.palm_press, force * self.arm_compliance(side, point, normal))

    def _wrist_locked_ik(self, side: str, q: np.ndarray):
        """The arm's IK solver with the wrist joints held at their values in `q` (physics: the
        hand's wrist servos are soft, kp 5 N m/rad; a wrist that turns during a lift rolls the
        object out of the grip, so the arm alone carries the palm)."""
        return arm_ik(self.robot, side).holding(self.robot.wrist_joints(side), q)

    def _robot_contacts(self) -> set[tuple[str, str]]:
        """The pairs of robot geoms in contact with each other at the query's state."""
        return {(c.geom1, c.geom2) for c in self.query.collisions() if c.kind == "robot-robot"}

    def _lift(self, hands: Sequence[HandGrasp], names: Sequence[str], object_pose: TablePose, height: float) -> None:
        """Raise the palm(s) straight up by `height` in 1 cm steps (IK, seeded step to step); no
        step may bring robot parts into contact that were not in contact at the grasp (physics:
        two palms on a book in front of the body, the left elbow met the right shoulder 8 cm up
        and pushed the left palm off the book)."""
        steps = max(1, int(round(height / 0.01)))
        self._sync_query(object_pose)
        palms = {h.side: self.query.palm_pose(h.side) for h in hands}
        seeds = {h.side: self._vector(self.robot.ik_joints(h.side)) for h in hands}
        fingers = {s: self._vector(self.robot.finger_joints(s)) for s in palms}
        waypoints = [self._vector(names)]
        solvers = {side: self._wrist_locked_ik(side, seeds[side]) for side in palms}
        touching = self._robot_contacts()  # e.g. two hands' fingertips meeting round the object: they rise together
        for k in range(1, steps + 1):
            row = []
            for side, palm in palms.items():
                target = Pose(palm.pos + np.array([0.0, 0.0, 0.01 * k]), palm.rot)
                result = solvers[side].solve(target, seed=seeds[side], max_iterations=30)
                if not result.success:
                    raise PlanningFailure(f"the {side} arm cannot lift the object {0.01 * k:.2f} m")
                seeds[side] = result.q
                row.append(np.concatenate([result.q, fingers[side]]))
            for side in palms:
                self.query.set_arm(side, seeds[side])
            new = self._robot_contacts() - touching
            if new:
                a, b = sorted(new)[0]
                raise PlanningFailure(f"the arms collide when they lift the object {0.01 * k:.2f} m ({a} / {b})")
            waypoints.append(np.concatenate(row))
        self._through("lift", "lift", names, np.array(waypoints), 0.01 / self.p.config.lift_speed, object_moves=True)


def _squeezed(robot, values: Mapping[str, float], amount: float, opened: Mapping[str, float]) -> dict[str, float]:
    """Finger joints commanded `amount` rad (the largest joint of each finger, thumb included)
    past the planned contact along the finger's closing direction `opened` → `values`, so that
    the position servos press (physics: a servo at its set point exerts no force; the fingers'
    J0–J1 tendon slack swallows the first ~0.1 rad). Fingers that did not close keep their
    values; joint limits are applied by the servos."""
    out = dict(values)
    groups = [robot.finger_joints(side, finger) for side in robot.sides for finger in robot.finger_names()]
    for joints in groups:
        joints = [j for j in joints if j in values and j in opened]
        delta = np.array([values[j] - opened[j] for j in joints])
        if not joints or np.max(np.abs(delta)) < 1e-6:
            continue
        direction = delta / np.max(np.abs(delta))
        out.update({j: values[j] + amount * d for j, d in zip(joints, direction)})
    return out


def _servo_speed_limits(scene: Scene, robot, margin: float = 0.5) -> dict[str, float]:
    """Per arm joint, the speed (rad/s) a position servo can follow: its joint damping b resists
    b·v, and its torque is capped at the actuator's force range F, so above F / b it saturates
    and falls behind (a Panda's shoulder: 87 N m / 100 N m s = 0.87 rad/s, half its velocity
    limit; a lagging wrist jammed on the table edge). `margin` of that leaves torque to
    accelerate and to hold the arm against the path's curvature."""
    m = scene.model
    arm = {j for s in robot.sides for j in robot.arm_joints(s)}
    out = {}
    for a in range(m.nu):
        joint = m.joint(int(m.actuator_trnid[a, 0]))
        damping = float(m.dof_damping[m.jnt_dofadr[joint.id]])
        force = float(np.max(np.abs(m.actuator_forcerange[a]))) if m.actuator_forcelimited[a] else np.inf
        if joint.name in arm and damping > 0 and np.isfinite(force):
            out[joint.name] = margin * force / damping
    return out


def _servo_gains(scene: Scene, robot) -> dict[str, float]:
    """Per arm, wrist and finger joint with a position servo of its own, the servo's gain kp
    (N m/rad), from the model (a tendon-coupled follower has none)."""
    m = scene.model
    joints = {j for s in robot.sides for j in (*robot.ik_joints(s), *robot.finger_joints(s))}
    out = {}
    for a in range(m.nu):
        if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            continue
        joint = m.joint(int(m.actuator_trnid[a, 0]))
        if joint.name in joints and m.actuator_gainprm[a, 0] > 0:
            out[joint.name] = float(m.actuator_gainprm[a, 0])
    return out


def _landed_in(bounds: RegionBounds, outcome: SlideOutcome) -> bool:
    """Whether a slide played in physics left the object in F: the judge's reading at the end of
    the slide (`ended_in`) and where it rests after the retreat (`landed`) both inside `bounds`."""
    return outcome.ended_in and bounds.contains(outcome.landed.x, outcome.landed.y)


def let_go_before_end(phases: Sequence[PhaseRecord], distance: float) -> bool:
    """Whether the acting hand let go of the object during the last slide of `phases` (the last
    run of phases of kind "slide"): its palm travelled more than `distance` along the slide after
    the last sample with a hand contact on the object (all of it when there was none)."""
    end = max((k for k, p in enumerate(phases) if p.kind == "slide"), default=None)
    if end is None:
        return False
    start = end
    while start > 0 and phases[start - 1].kind == "slide":
        start -= 1
    slide = phases[start:end + 1]
    palm = np.concatenate([p.palm_pose[:, :3] for p in slide])
    touching = np.concatenate([p.hand_contacts for p in slide]) > 0
    last = int(np.nonzero(touching)[0][-1]) if touching.any() else 0
    return float(np.linalg.norm(np.diff(palm[last:], axis=0), axis=1).sum()) > distance


def slide_step_times(poses: Sequence[TablePose], cruise: float, slow: float, slow_start: float, slow_end: float) -> np.ndarray:
    """Per step of a slide's object path, its duration (s): the step's length over the object's
    speed there, `slow` m/s over the first `slow_start` and the last `slow_end` m of the path
    (the middle of the step decides) and `cruise` m/s between. Steps that only turn the object
    last 0 s here (the joints' velocity limits time them)."""
    xy = np.array([[p.x, p.y] for p in poses], dtype=float).reshape(-1, 2)
    steps = np.hypot(*np.diff(xy, axis=0).T) if len(xy) > 1 else np.zeros(0)
    along = np.concatenate([[0.0], np.cumsum(steps)])
    middle = (along[:-1] + along[1:]) / 2
    speed = np.where((middle < slow_start) | (along[-1] - middle < slow_end), slow, cruise)
    return steps / speed


def _servo_settle_time(scene: Scene, robot, factor: float = 5.0) -> float:
    """Time (s) for the arms' position servos to close ~99 % of a step in their command: five
    times the slowest arm joint's time constant damping / kp (a robot property, from the model)."""
    m = scene.model
    taus = []
    arm = {j for s in robot.sides for j in robot.arm_joints(s)}
    for a in range(m.nu):
        joint = m.joint(int(m.actuator_trnid[a, 0]))
        if joint.name in arm and m.actuator_gainprm[a, 0] > 0:
            taus.append(float(m.dof_damping[m.jnt_dofadr[joint.id]]) / float(m.actuator_gainprm[a, 0]))
    return factor * max(taus, default=0.1)
