"""Pre-grasp sliding (paper §4.5, §5.3): move the object into its final region F with the hand.

The adapted preshape fixes the hand relative to the object (T_oh = T_wo⁻¹ T_wh at the contact
pose). Target object poses are sampled in F — positions uniform in the region, yaw the start
yaw plus a seeded turn ("to find reachable locations, the hand orientation has to be altered
within the final region", §5.3) — shortest slides first. For a target, the end palm pose
T_wo(target) T_oh must have a collision-free arm solution; then the slide is interpolated
(object position linearly, yaw linearly, steps ≤ `step` m and ≤ `turn_step` rad) with the object
moving rigidly with the hand, as the paper assumes, and IK is solved along it seeded from the
previous step. A direction in which the push would tip the object over (friction at its base
against the push at the pads' height) is not slid (`tips_over`), nor one across the axis of a
body of revolution lying on its side dragged from above (it rolls under the pads, `rolls_under`). C_M is checked at every step:
the arm solution exists and is continuous
(every joint moves less than `max_joint_step` rad between steps), nothing collides except the
hand with the object, and the object stays supported (its centre over the table). The finger
joints do not change, so the pads keep their contacts by construction.

`SlidePlanner.plan_to` slides toward one given target: the planner aims a slide that falls short
in physics past its goal, and the object is then expected to trail the hand by that lag (the
support check applies to where it is expected).

A failed slide still reports how far it got (the object pose of its last valid step and the
fraction of the path that was valid): the inputs of Q_m (eq. 8) for the fallback of §4.2.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

from pregrasp.adapt.preshapes import HAND_FRICTION
from pregrasp.knowledge.regions import RegionBounds
from pregrasp.world.kinematics import Pose, SceneQuery, arm_ik
from pregrasp.world.scene import TablePose, yaw_rotation


@dataclass(frozen=True)
class SlideConfig:
    targets: int = 8  # target poses tried in F
    max_turn: float = 0.6  # rad: largest change of yaw over a slide
    step: float = 0.01  # m of object motion between IK steps
    turn_step: float = 0.05  # rad of object yaw between IK steps
    max_joint_step: float = 0.15  # rad: C_M continuity threshold (the database's max_joint_step)
    margin: float = 0.02  # m: targets keep this far inside the region's edges ...
    margin_fraction: float = 0.25  # ... or this fraction of the region's width, whichever is more
    slip_allowance: float = 0.03  # m: the first target lies this much deeper in the region along the slide (measured shortfalls 1.4–3.8 cm over 30–40 cm slides)
    edge_clearance: float = 0.003  # m: ... but at least this far inside the region's edges
    distinct: float = 0.03  # m (+ 0.1 m per rad of yaw): a target this close to an avoided one is the same attempt (slides in physics end 1–3 cm from their target)
    roll_across: float = 0.02  # m: a drag from above may move a body of revolution lying on its side this far across its axis (`rolls_under`)
    hand_friction: float = HAND_FRICTION  # μ_h of the hand on the object: atan(0.8 μ_h) is the half-angle of a side contact's push cone (`drives`)


@dataclass(frozen=True)
class SlidePlan:
    """A slide: the object's planned poses and, per step, the IK joints of each acting arm."""

    success: bool
    target: TablePose
    reached: TablePose  # the last valid object pose (= target on success)
    object_poses: tuple[TablePose, ...]
    arm_paths: dict[str, np.ndarray]  # side -> (steps, IK joints)
    valid_fraction: float  # of the path that satisfied C_M
    reason: str
    lag: tuple[float, float] = (0.0, 0.0)  # m (x, y): how far the object is expected to trail the hand at the end
    slow: bool = False  # executed at the planner's slow slide speed throughout (its fallback when the cruise falls short in physics)

    @property
    def expected_end(self) -> TablePose:
        """Where the object is expected at the end: `reached` minus the lag."""
        return TablePose(self.reached.x - self.lag[0], self.reached.y - self.lag[1], self.reached.yaw)


def _pose_matrix(pose: TablePose, centre_z: float) -> Pose:
    return Pose(np.array([pose.x, pose.y, centre_z]), yaw_rotation(pose.yaw))


def _separation(a: TablePose, b: TablePose) -> float:
    """The targets' order and distinctness measure: metres apart plus 0.1 m per radian of yaw."""
    return math.hypot(a.x - b.x, a.y - b.y) + 0.1 * abs(a.yaw - b.yaw)


def sample_targets(start: TablePose, region: RegionBounds, config: SlideConfig, rng: np.random.Generator,
                   avoid: Sequence[TablePose] = ()) -> list[TablePose]:
    """Seeded target poses in the region, nearest first, none within `distinct` of `avoid` (the
    targets of earlier attempts: §4.6's "the same manipulation toward another pose in F"). The
    region is shrunk on each side by the larger of `margin` and `margin_fraction` of its width (a
    slide executed in physics ends within ~1–3 cm of its target: pads slip, servos lag),
    collapsing to its centre line."""
    mx = max(config.margin, config.margin_fraction * (region.x_max - region.x_min))
    my = max(config.margin, config.margin_fraction * (region.y_max - region.y_min))
    x0, x1 = region.x_min + mx, region.x_max - mx
    y0, y1 = region.y_min + my, region.y_max - my
    if x0 > x1:
        x0 = x1 = (region.x_min + region.x_max) / 2
    if y0 > y1:
        y0 = y1 = (region.y_min + region.y_max) / 2
    targets = []
    for _ in range(config.targets):
        turn = float(rng.uniform(-config.max_turn, config.max_turn))
        targets.append(TablePose(float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)), start.yaw + turn))
    # the nearest point of the region, without turning, first: the shortest slide, aimed up to
    # `slip_allowance` deeper into the region along the slide (slides in physics fall short)
    near = np.array([min(max(start.x, x0), x1), min(max(start.y, y0), y1)])
    along = near - np.array([start.x, start.y])
    if np.linalg.norm(along) > 1e-9:
        edge = config.edge_clearance
        deeper = near + config.slip_allowance * along / np.linalg.norm(along)
        near = np.clip(deeper, [region.x_min + edge, region.y_min + edge], [region.x_max - edge, region.y_max - edge])
    targets.insert(0, TablePose(float(near[0]), float(near[1]), start.yaw))
    targets.sort(key=lambda t: _separation(t, start))
    return [t for t in targets if all(_separation(t, a) >= config.distinct for a in avoid)]


def interpolate(start: TablePose, target: TablePose, step: float, turn_step: float) -> list[TablePose]:
    """Object poses from start to target (both included), steps ≤ `step` m and ≤ `turn_step` rad."""
    distance = math.hypot(target.x - start.x, target.y - start.y)
    n = max(1, math.ceil(distance / step), math.ceil(abs(target.yaw - start.yaw) / turn_step))
    return [
        TablePose(start.x + (target.x - start.x) * k / n, start.y + (target.y - start.y) * k / n, start.yaw + (target.yaw - start.yaw) * k / n)
        for k in range(n + 1)
    ]


class SlidePlanner:
    """Plans slides on one scene for a hand (or hands) holding the object at given arm joints."""

    def __init__(self, query: SceneQuery, config: SlideConfig = SlideConfig()):
        self.query = query
        self.scene = query.scene
        self.config = config
        self._ik = {s: arm_ik(self.scene.robot, s) for s in self.scene.robot.sides}
        self._hand_geoms = {s: query.hand_geoms(s) for s in self.scene.robot.sides}
        self.centre_z = self.scene.table.top_z + float(self.scene.object.extents[2]) / 2

    def _hold(self, sides: Sequence[str], arm_q: dict[str, np.ndarray], start: TablePose) -> dict[str, Pose]:
        """T_oh for each hand: the palm in the object frame at the start."""
        obj = _pose_matrix(start, self.centre_z)
        hold = {}
        for side in sides:
            self.query.set_arm(side, arm_q[side])
            hold[side] = obj.inverse().compose(self.query.palm_pose(side))
        return hold

    def _step_valid(self, sides: Sequence[str], pose: TablePose, hold: dict[str, Pose], seeds: dict[str, np.ndarray],
                    support: np.ndarray) -> dict[str, np.ndarray] | None:
        obj = _pose_matrix(pose, self.centre_z)
        self.query.set_object(pose)
        solved = {}
        for side in sides:
            result = self._ik[side].solve(obj.compose(hold[side]), seed=seeds[side], max_iterations=30)
            if not result.success or np.max(np.abs(result.q - seeds[side])) > self.config.max_joint_step:
                return None
            self.query.set_arm(side, result.q)
            solved[side] = result.q
        allowed = frozenset().union(*(self._hand_geoms[s] for s in sides))
        if self.query.in_collision(allow_object=allowed, tolerance=2e-3):
            return None
        if not bool(self.scene.table.contains(support)[0]):
            return None  # the object's centre would leave the table
        return solved

    def plan(self, sides: Sequence[str], arm_q: dict[str, np.ndarray], hand_q: dict[str, dict[str, float]], start: TablePose,
             region: RegionBounds, rng: np.random.Generator, avoid: Sequence[TablePose] = ()) -> SlidePlan:
        """The first valid slide into `region` toward a target not near `avoid` (module
        docstring); the best partial one otherwise."""
        hold = self._grip(sides, arm_q, hand_q, start)
        best: SlidePlan | None = None
        for target in sample_targets(start, region, self.config, rng, avoid):
            plan = self._slide(sides, arm_q, hold, start, target)
            if plan.success:
                return plan
            if best is None or plan.valid_fraction > best.valid_fraction:
                best = plan
        if best is None:
            return SlidePlan(False, start, start, (start,), {s: np.asarray([arm_q[s]]) for s in sides}, 0.0,
                             "every target in the region was tried before")
        return best

    def plan_to(self, sides: Sequence[str], arm_q: dict[str, np.ndarray], hand_q: dict[str, dict[str, float]], start: TablePose,
                target: TablePose, lag: Sequence[float] = (0.0, 0.0)) -> SlidePlan:
        """The slide toward one given target, with the C_M checks of `plan`. `lag` (m, x and y) is
        how far the object is expected to trail the hand at the end of the slide (a slide aimed
        past its goal by the shortfall that physics predicts): the support check then applies to
        the object where it is expected, the kinematic pose minus the lag, grown linearly along
        the path (the shortfall grows with the distance dragged)."""
        hold = self._grip(sides, arm_q, hand_q, start)
        return self._slide(sides, arm_q, hold, start, target, np.asarray(lag, dtype=float))

    def pad_points(self, sides: Sequence[str]) -> np.ndarray:
        """(k, 3) the object's points the pads touch (within 2 mm), world frame, at the query's state."""
        points = [t.object_point for side in sides for t in self.query.fingertip_distances(side)
                  if t.distance <= 2e-3 and np.all(np.isfinite(t.object_point))]
        return np.asarray(points, dtype=float).reshape(-1, 3)

    def contact_normals(self, sides: Sequence[str]) -> np.ndarray:
        """(k, 3) the object's inward normals where the hands touch it (within 2 mm): pads,
        phalanges and palm (`SceneQuery.hand_contacts`), at the query's state."""
        normals = [n for side in sides for _, n in self.query.hand_contacts(side)]
        return np.asarray(normals, dtype=float).reshape(-1, 3)

    def drives(self, start: TablePose, target: TablePose, normals: np.ndarray) -> bool:
        """Whether the hands, touching the object with inward normals `normals` (`contact_normals`),
        can move it toward `target`. A contact on its top (normal within 45° of straight down)
        presses it and drags it by friction whichever way; contacts on opposite sides (normals more
        than 120° apart) squeeze it and drag it so too. A contact on its side only pushes: the
        direction d of the slide must lie in its cone of forces, within atan(0.8 μ_h) of its
        horizontal inward normal (20 % margin, as `tips_over`). Pulled along its side by the
        fingers, it stays put (physics: a 3.85 kg jug hooked on its far side and dragged 0.7 m
        across, 90° from the pads' normals, did not move; the fingers ran off it). Nothing
        touching: True (nothing to judge by)."""
        direction = np.array([target.x - start.x, target.y - start.y])
        norm = float(np.linalg.norm(direction))
        if norm < 1e-6 or not len(normals):
            return True
        direction /= norm
        if np.any(normals[:, 2] < -math.cos(math.pi / 4)):
            return True
        if len(normals) > 1 and float(np.min(normals @ normals.T)) < math.cos(math.radians(120)):
            return True
        horizontal = normals[:, :2]
        lengths = np.linalg.norm(horizontal, axis=1)
        side = lengths > 1e-9
        if not np.any(side):
            return True  # contacts under the object only (its bottom)
        cosines = (horizontal[side] @ direction) / lengths[side]
        return bool(np.any(cosines >= math.cos(math.atan(0.8 * self.config.hand_friction))))

    def contact_height(self, sides: Sequence[str]) -> float:
        """Height above the table of the highest pad touching the object (where the push acts)."""
        return self._height(self.pad_points(sides))

    def _height(self, pads: np.ndarray) -> float:
        return float(pads[:, 2].max() - self.scene.table.top_z) if len(pads) else float(self.scene.object.extents[2])

    def _grip(self, sides: Sequence[str], arm_q: dict[str, np.ndarray], hand_q: dict[str, dict[str, float]],
              start: TablePose) -> dict[str, Pose]:
        """The hands at their contact pose on the object at `start`: T_oh per hand (`_hold`), and
        the pads touching there (`_pads`) with the height of the push (`_push_height`)."""
        self._set_hands(hand_q)
        hold = self._hold(sides, arm_q, start)
        self._pads = self.pad_points(sides)
        self._normals = self.contact_normals(sides)
        self._push_height = self._height(self._pads)
        return hold

    def _set_hands(self, hand_q: dict[str, dict[str, float]]) -> None:
        for values in hand_q.values():
            self.query.set_joints(values)

    def tips_over(self, start: TablePose, target: TablePose, push_height: float) -> bool:
        """Whether pushing the object toward `target` with force applied `push_height` above the
        table tips it instead of sliding it. The table's friction μ m g at the base and the push at
        height h turn it about an edge e of its footprint (the convex hull of its horizontal
        projection) with outward normal n_e ahead of the push d: moment μ m g h (d·n_e), resisted
        by the weight with m g r_e, r_e being the edge's distance from the centre. It slides when
        μ h (d·n_e) < r_e for every edge (with a 20 % margin): a narrow box pulled across its
        width tips even when turned so that a corner leads."""
        direction = np.array([target.x - start.x, target.y - start.y])
        norm = float(np.linalg.norm(direction))
        if norm < 1e-6:
            return False
        direction /= norm
        footprint = (np.asarray(self.scene.object.mesh.convex_hull.vertices) @ yaw_rotation(start.yaw).T)[:, :2]
        edges = ConvexHull(footprint).equations  # rows (n_x, n_y, c): n·p + c = 0, |n| = 1, outward
        ahead = edges[:, :2] @ direction
        leading = ahead > 1e-9
        return bool(np.any(self.scene.object.friction * push_height * ahead[leading] > 0.8 * -edges[leading, 2]))

    def rolls_under(self, start: TablePose, target: TablePose, pads: np.ndarray) -> bool:
        """Whether a drag toward `target` by pads touching the object at the world points `pads`
        would roll it under them instead of sliding it: a body of revolution lying on its side
        (`ObjectModel.roll_axis`) moves across its axis with the pads only when one of them pushes
        it that way, on its side (its contact normal more than 45° from vertical, toward the
        motion): it then rolls along ahead of the pad. Pads on its upper part drag it only by
        friction, and about the axis the body meets no resistance but rolling: along the axis it
        slides with them, across it it rolls under them and they run off its top (physics: a
        0.88 kg bat dragged by pads 6–13° from its top 15 cm along and 14 cm across its axis moved
        0.8 cm along and 9.6 cm across, and five such slides used up the plan's slides in physics
        before the pulls from its far side were tried). True when the displacement across the
        axis exceeds `roll_across` and no pad pushes it across."""
        axis = self.scene.object.roll_axis
        if axis is None or not len(pads):
            return False
        u = yaw_rotation(start.yaw)[:, axis]
        move = np.array([target.x - start.x, target.y - start.y, 0.0])
        across = move - (move @ u) * u
        if np.linalg.norm(across) <= self.config.roll_across:
            return False
        radial = pads - np.array([start.x, start.y, self.centre_z])
        radial -= np.outer(radial @ u, u)  # from the axis out to each pad, across it
        on_side = radial[:, 2] < np.linalg.norm(radial, axis=1) * math.cos(math.pi / 4)
        pushing = -radial @ across > 0.0  # its inward normal has a component along the motion
        return not bool(np.any(on_side & pushing))

    def _slide(self, sides: Sequence[str], arm_q: dict[str, np.ndarray], hold: dict[str, Pose], start: TablePose, target: TablePose,
               lag: np.ndarray | None = None) -> SlidePlan:
        def refused(reason: str) -> SlidePlan:
            return SlidePlan(False, target, start, (start,), {s: np.asarray([arm_q[s]]) for s in sides}, 0.0, reason)

        if self.tips_over(start, target, self._push_height):
            return refused("the object would tip over rather than slide in that direction")
        if self.rolls_under(start, target, self._pads):
            return refused("the object would roll under the pads rather than slide in that direction")
        if not self.drives(start, target, self._normals):
            return refused("nothing of the hand pushes the object in that direction (it would slip along its side)")
        # the end pose first: cheap rejection of unreachable targets
        end_seeds = {s: arm_q[s] for s in sides}
        obj_end = _pose_matrix(target, self.centre_z)
        for side in sides:
            end = self._ik[side].solve(obj_end.compose(hold[side]), seed=arm_q[side])
            if not end.success:
                return refused("the hand cannot reach the object's end pose")
            end_seeds[side] = end.q
        poses = interpolate(start, target, self.config.step, self.config.turn_step)
        lag = np.zeros(2) if lag is None else lag
        seeds = {s: np.asarray(arm_q[s], dtype=float) for s in sides}
        paths = {s: [seeds[s]] for s in sides}
        for k, pose in enumerate(poses[1:], start=1):
            support = np.array([pose.x, pose.y]) - lag * k / (len(poses) - 1)
            solved = self._step_valid(sides, pose, hold, seeds, support)
            if solved is None:
                fraction = (k - 1) / (len(poses) - 1)
                return SlidePlan(False, target, poses[k - 1], tuple(poses[:k]), {s: np.asarray(p) for s, p in paths.items()}, fraction,
                                 f"C_M violated at step {k} of {len(poses) - 1} (no continuous, collision-free arm solution)")
            for s in sides:
                paths[s].append(solved[s])
            seeds = solved
        return SlidePlan(True, target, target, tuple(poses), {s: np.asarray(p) for s, p in paths.items()}, 1.0, "",
                         (float(lag[0]), float(lag[1])))
