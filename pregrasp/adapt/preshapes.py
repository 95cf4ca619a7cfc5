"""Phase 2 of the paper (§4.3, §4.4, Fig. 4): from template preshapes to adapted, rated hand poses.

For each preshape of the category and each of its 27 starting poses:

1. discard poses out of the arm's reach (a sphere test, then IK of the palm at the contact
   pose) or in collision with the table, the robot or — in free space — the object; this is
   cheap and comes before any adaptation (§4.4: "we first check each starting pose for current
   reachability");
2. move the hand once into the object (the contact pose) and adapt each finger chain to the
   object's surface (`pregrasp.adapt.fingers`);
3. rate the adaptation with Q_p (eq. 7);

and return the adaptations above the threshold, best first. When none of a preshape's starting
poses can be placed (step 1), they are made again in a turned object frame (`FRAME_TURNS`): the
template's x and y axes are retargeted to the object's bounding box in the frame turned by θ
about z (its extents along the turned axes, `turned_box`). The object's box alone does not say
which horizontal direction the template's x means: turned by 90° it is the same box with its x
and y extents swapped (for a square or round footprint nothing prefers either); turned by 45°
and 135° the template's sides fall on the object's diagonals, which the arm may reach where it
reaches none of the faces of either labelling (a jug far right of the body: its outer side,
pushed toward the body centre in the 135° frame). The turns are tried in order until one places
a starting pose.
When none is above the threshold, new starting
poses are made (Fig. 4 right, "2c"): with the template configuration c, the hand is moved toward
the closest surface points of its fingertips (the mean displacement of the pads that are not yet
touching, a least-squares translation) and the fingers are adapted again.

Every preshape is evaluated independently (`adapt_preshape`), so callers may run them in
parallel; the IK solver and the scene query are built once per process and shared.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from pregrasp.adapt.fingers import FingerAdaptation, FingerContact, adapt_fingers
from pregrasp.adapt.rating import PreshapeScore, PreshapeWeights, finger_force_capacity, preshape_score, pushing_force_needed
from pregrasp.adapt.starting_poses import StartingPose, StartingPoseTemplate, starting_poses
from pregrasp.world.kinematics import Pose, SceneQuery, arm_ik, finger_chains, set_hand
from pregrasp.world.scene import Scene, TablePose

HAND_FRICTION = 1.0  # hand–object friction (the Shadow Hand model's geoms, DESIGN.md)
FRAME_TURNS = (0.0, np.pi / 2, np.pi / 4, 3 * np.pi / 4)
"""Turns (rad, about z) of the object frame the starting poses are retargeted in, tried in this
order while none places (module docstring). A half turn more gives the same poses: the
shoulder-aligned frame (§4.3) flips the axes toward the acting shoulder either way."""


def turned_box(vertices: np.ndarray, object_pose: TablePose, turn: float) -> tuple[tuple[float, float, float], TablePose]:
    """The bounding box of an object (its mesh `vertices` in the object frame) in the object frame
    turned by `turn` about z: its extents (x', y', z) along the turned axes and the table pose of
    its centre with yaw + `turn`. With turn 0 the object's own box; with π/2 the same box, x and y
    extents swapped."""
    c, s = np.round((np.cos(turn), np.sin(turn)), 12)  # a quarter turn exactly (cos π/2 = 0)
    axes = np.array([[c, -s], [s, c]])  # columns: the turned x' and y' axes in the object frame
    vertices = np.asarray(vertices, dtype=float)
    local = vertices[:, :2] @ axes
    low, high = local.min(axis=0), local.max(axis=0)
    offset = axes @ ((low + high) / 2)  # the turned box's centre in the object frame
    cy, sy = np.cos(object_pose.yaw), np.sin(object_pose.yaw)
    centre = TablePose(object_pose.x + cy * offset[0] - sy * offset[1], object_pose.y + sy * offset[0] + cy * offset[1],
                       object_pose.yaw + turn)
    return (float(high[0] - low[0]), float(high[1] - low[1]), float(np.ptp(vertices[:, 2]))), centre


@dataclass(frozen=True)
class HandInput:
    """One hand of a preshape: its configuration c and starting-pose tuple."""

    side: str  # "right" or "left"
    hand_config: Mapping[str, float]  # c, by hand-local joint name ("FFJ2"); omitted joints are 0
    template: StartingPoseTemplate  # (x_s, f, d, r, w) of eq. (4), for P


@dataclass(frozen=True)
class PreshapeInput:
    """What phase 2 needs of a preshape S = (c, P, C_S, G, M), eq. (2)."""

    name: str
    hands: tuple[HandInput, ...]  # one, or two for a two-handed preshape
    region_size: float  # size(F) of its manipulations' final regions (eq. 7)
    min_contacts: int = 2  # C_S: fingertips that must touch the object (all hands together)

    @property
    def sides(self) -> tuple[str, ...]:
        return tuple(h.side for h in self.hands)


@dataclass(frozen=True)
class AdaptationConfig:
    weights: PreshapeWeights = PreshapeWeights()
    threshold: float = 5.0  # Q_p below this is not good enough (e.g. 2 contacts + satisfied C_S)
    contact_tolerance: float = 1e-3  # |d| of a touching pad, m
    reach_radius: float = 1.10  # shoulder to palm, m: beyond it, or beyond the arm's own reach (`ArmIK.reaches`), no IK is tried
    ik_restarts: int = 0  # random restarts rarely rescue a starting pose: its neighbours are tried anyway
    allowed_penetration: float = 2e-3  # non-pad hand parts inside the object, m
    new_pose_iterations: int = 3  # 2c: hand moves toward the fingertips' closest points
    new_pose_candidates: int = 3  # 2c: how many of the best rejected adaptations to retry
    merge_distance: float = 0.01  # starting positions closer than this are one pose, m
    enough_per_preshape: int = 3  # stop a preshape's starting poses after this many rate above the threshold
    reach_in: float = 0.01  # the palm moves this far into the object before the fingers adapt, m
    clearance: float = 0.06  # the approach starts this far back in free space, m


@dataclass(frozen=True)
class AdaptedHand:
    """One hand of an adapted preshape."""

    side: str
    modes: tuple[str, str, str]
    nominal_pose: Pose  # palm at x_s + f
    contact_pose: Pose  # palm pose touching the object
    start_pose: Pose  # palm pose in free space before the approach
    arm_q: tuple[float, ...]  # IK joints (arm + wrist) at the contact pose
    start_arm_q: tuple[float, ...]  # IK joints at the start pose
    hand_q: Mapping[str, float]  # adapted finger joints (model names)
    template_hand_q: Mapping[str, float]  # c (model names)
    contacts: tuple[FingerContact, ...]

    @property
    def n_contacts(self) -> int:
        return sum(c.in_contact for c in self.contacts)


@dataclass(frozen=True)
class AdaptedPreshape:
    """An adapted preshape: per hand its pose, arm and hand joints and contacts; its Q_p terms."""

    name: str
    hands: tuple[AdaptedHand, ...]
    score: PreshapeScore
    constraints_ok: bool
    new_start: bool  # made by step 2c

    @property
    def n_contacts(self) -> int:
        return sum(h.n_contacts for h in self.hands)

    @property
    def modes(self) -> tuple[str, str, str]:
        return self.hands[0].modes


@dataclass(frozen=True)
class AdaptationResult:
    """All adaptations above the threshold, best first, and what was discarded on the way."""

    adapted: tuple[AdaptedPreshape, ...]
    rejected: tuple[AdaptedPreshape, ...]  # adapted but below the threshold (best first)
    counts: Mapping[str, int] = field(default_factory=dict)  # starting poses, unreachable, in collision, ...
    elapsed_s: float = 0.0

    @property
    def best(self) -> AdaptedPreshape | None:
        return self.adapted[0] if self.adapted else None


class PreshapeAdapter:
    """Shared state for adapting preshapes on one scene: the scene query, IK solvers, chains."""

    def __init__(self, scene: Scene, config: AdaptationConfig = AdaptationConfig()):
        self.scene = scene
        self.config = config
        self.query = SceneQuery(scene)
        self.robot = scene.robot
        self._chains = {side: finger_chains(scene, side) for side in self.robot.sides}
        self._ik = {side: arm_ik(self.robot, side) for side in self.robot.sides}
        m = scene.model
        self._arm_limits = {side: m.jnt_range[[m.joint(j).id for j in self.robot.arm_joints(side)]] for side in self.robot.sides}
        self._hand_geoms = {side: self.query.hand_geoms(side) for side in self.robot.sides}
        self._finger_geoms = {side: frozenset(g for c in self._chains[side] for g in c.geoms) for side in self.robot.sides}
        self._seeds: dict[str, np.ndarray] = {}
        # the object's convex hull vertices: the same bounding box in any turned frame as the whole
        # mesh (a linear function's extremes lie on the hull), read once instead of per starting pose
        self._hull = np.asarray(scene.object.mesh.convex_hull.vertices, dtype=float) if scene.object is not None else None

    # ---------------------------------------------------------------------------------------
    def hand_template(self, hand: HandInput) -> dict[str, float]:
        """c by model joint name (finger joints the template omits are 0)."""
        values = {j: 0.0 for j in self.robot.finger_joints(hand.side)}
        for local, value in hand.hand_config.items():
            values[self.robot.hand_joint(hand.side, local)] = float(value)
        return values

    def _set_hand(self, side: str, values: Mapping[str, float]) -> None:
        set_hand(self.query, self._chains[side], values)

    def _arm_collision_free(self, side: str, at_contact: bool) -> bool:
        """At the contact pose the hand reaches into the object and its fingers are adapted next:
        only the arm, wrist and palm must be free. In free space (the start pose) all must be."""
        if at_contact:
            return not self.query.in_collision(allow_object=self._hand_geoms[side], ignore=self._finger_geoms[side])
        return not self.query.in_collision()

    def _solve_arm(self, side: str, target: Pose, seed: np.ndarray | None, at_contact: bool) -> np.ndarray | None:
        ik = self._ik[side]

        def accept(q: np.ndarray) -> bool:
            self.query.set_arm(side, q)
            return self._arm_collision_free(side, at_contact)

        result = ik.solve(target, seed=seed, restarts=self.config.ik_restarts, rng=np.random.default_rng(0), accept=accept)
        return result.q if result.success else None

    def _pushing_capacity(self, side: str, contacts: tuple[FingerContact, ...]) -> float:
        """Force (N) the touching pads of one hand can push the object with sideways."""
        chains = {c.name: c for c in self._chains[side]}
        jacobians, directions, torques = [], [], []
        for contact in contacts:
            if not contact.in_contact:
                continue
            chain = chains[contact.finger]
            normal = np.asarray(contact.object_point) - np.asarray(contact.finger_point)
            if np.linalg.norm(normal) < 1e-9:  # touching exactly: push from the pad's link toward the contact
                normal = np.asarray(contact.object_point) - self.query.data.xpos[chain.distal_body]
            normal = normal / np.linalg.norm(normal)
            jacobians.append(chain.fold_jacobian(self.query.point_jacobian(chain.distal_body, np.asarray(contact.finger_point), chain.dofs)))
            directions.append(normal)
            # a pad pressing down pushes sideways through friction: weight the vertical part by μ_hand
            torques.append(chain.torque_limits * (np.linalg.norm(normal[:2]) + HAND_FRICTION * abs(normal[2])))
        return finger_force_capacity(jacobians, directions, torques)

    def _rate(self, preshape: PreshapeInput, hands: list[AdaptedHand], new_start: bool) -> AdaptedPreshape:
        """Q_p (eq. 7) with sat(C_S): enough pads touch, nothing but the pads enters the object or
        the table, and the touching fingers can push the object (μ_table m g)."""
        n_contacts = sum(h.n_contacts for h in hands)
        pads = frozenset().union(*(self.query.hand_geoms(h.side, [c.finger for c in h.contacts]) for h in hands))
        ok = n_contacts >= preshape.min_contacts and not self.query.in_collision(
            allow_object=pads, tolerance=self.config.allowed_penetration
        )
        if ok:
            obj = self.scene.object
            capacity = sum(self._pushing_capacity(h.side, h.contacts) for h in hands)
            ok = capacity >= pushing_force_needed(obj.mass, obj.friction)
        arm_q = np.concatenate([np.asarray(h.arm_q)[: len(self.robot.arm_joints(h.side))] for h in hands])
        limits = np.concatenate([self._arm_limits[h.side] for h in hands])
        score = preshape_score(n_contacts, preshape.region_size, ok, arm_q, limits, self.config.weights)
        return AdaptedPreshape(name=preshape.name, hands=tuple(hands), score=score, constraints_ok=ok, new_start=new_start)

    # ---------------------------------------------------------------------------------------
    def poses_of(self, hand: HandInput, object_pose: TablePose, turn: float = 0.0) -> list[StartingPose]:
        """The starting poses of one hand, retargeted to the object's bounding box in its frame
        turned by `turn` (rad) about z (`turned_box`; 0: the object frame itself)."""
        obj = self.scene.object
        centre_z = self.scene.table.top_z + float(obj.extents[2]) / 2
        dims, frame_pose = turned_box(self._hull, object_pose, turn)
        return starting_poses(hand.template, dims, frame_pose, centre_z, self.query.shoulder_position(hand.side),
                              reach_in=self.config.reach_in, clearance=self.config.clearance)

    def adapt_preshape(self, preshape: PreshapeInput, object_pose: TablePose, counts: dict[str, int]) -> list[AdaptedPreshape]:
        """Steps 1–3 for every starting pose of one preshape (module docstring), in the next of
        `FRAME_TURNS` while none of them could be placed (`counts["frame_turns"]`: turns made)."""
        counts_before = counts.get("adapted", 0)
        results: list[AdaptedPreshape] = []
        for k, turn in enumerate(FRAME_TURNS):
            if k:
                counts["frame_turns"] = counts.get("frame_turns", 0) + 1
            results = self._adapt_starting_poses(preshape, object_pose, counts, turn)
            if counts.get("adapted", 0) > counts_before:
                break
        return results

    def _adapt_starting_poses(self, preshape: PreshapeInput, object_pose: TablePose, counts: dict[str, int],
                              turn: float) -> list[AdaptedPreshape]:
        """Steps 1–3 with the object frame turned by `turn` (`poses_of`). The hands of a
        two-handed preshape take their starting poses with the same retargeting modes together."""
        self.query.set_configuration(self.scene.home_configuration(), object_pose)
        per_hand = [self.poses_of(hand, object_pose, turn) for hand in preshape.hands]
        seen: list[np.ndarray] = []
        results: list[AdaptedPreshape] = []
        self._seeds = {hand.side: self._ik[hand.side].home for hand in preshape.hands}
        for poses in zip(*per_hand):
            if sum(r.score.total >= self.config.threshold for r in results) >= self.config.enough_per_preshape:
                counts["not_needed"] = counts.get("not_needed", 0) + 1
                continue
            counts["starting_poses"] = counts.get("starting_poses", 0) + 1
            key = np.concatenate([p.contact.pos for p in poses])
            if any(np.linalg.norm(key - k) < self.config.merge_distance for k in seen):
                counts["duplicates"] = counts.get("duplicates", 0) + 1
                continue
            seen.append(key)
            adapted = self._adapt_at(preshape, list(poses), counts, new_start=False)
            if adapted is not None:
                results.append(adapted)
        return results

    def _place(self, hand: HandInput, pose: StartingPose, counts: dict[str, int]) -> tuple[np.ndarray, np.ndarray] | None:
        """Step 1 for one hand: reachable contact and start poses, free of collisions."""
        side = hand.side
        if np.linalg.norm(pose.contact.pos - self.query.shoulder_position(side)) > self.config.reach_radius or not self._ik[side].reaches(pose.contact.pos):
            counts["unreachable"] = counts.get("unreachable", 0) + 1
            return None
        self._set_hand(side, self.hand_template(hand))
        # neighbouring starting poses are close: seed from the last solution, then from home
        arm_q = self._solve_arm(side, pose.contact, self._seeds.get(side, self._ik[side].home), at_contact=True)
        if arm_q is None and self._seeds.get(side) is not None and self._seeds[side] is not self._ik[side].home:
            arm_q = self._solve_arm(side, pose.contact, self._ik[side].home, at_contact=True)
        if arm_q is None:
            counts["unreachable_or_colliding"] = counts.get("unreachable_or_colliding", 0) + 1
            return None
        start_q = self._solve_arm(side, pose.start, arm_q, at_contact=False)
        if start_q is None:
            counts["no_free_approach"] = counts.get("no_free_approach", 0) + 1
            return None
        self.query.set_arm(side, arm_q)
        self._seeds[side] = arm_q
        return arm_q, start_q

    def _adapt_at(self, preshape: PreshapeInput, poses: list[StartingPose], counts: dict[str, int], new_start: bool) -> AdaptedPreshape | None:
        placed = []
        for hand, pose in zip(preshape.hands, poses):
            placement = self._place(hand, pose, counts)
            if placement is None:
                return None
            placed.append(placement)
        hands = []
        for hand, pose, (arm_q, start_q) in zip(preshape.hands, poses, placed):
            template = self.hand_template(hand)
            adaptation = adapt_fingers(self.query, self._chains[hand.side], template, contact_tolerance=self.config.contact_tolerance)
            hands.append(
                AdaptedHand(
                    side=hand.side, modes=pose.modes, nominal_pose=pose.nominal, contact_pose=pose.contact, start_pose=pose.start,
                    arm_q=tuple(float(v) for v in arm_q), start_arm_q=tuple(float(v) for v in start_q),
                    hand_q=dict(adaptation.joint_values), template_hand_q=dict(template), contacts=adaptation.contacts,
                )
            )
        counts["adapted"] = counts.get("adapted", 0) + 1
        return self._rate(preshape, hands, new_start)

    def new_starting_pose(self, preshape: PreshapeInput, rejected: AdaptedPreshape, object_pose: TablePose,
                          counts: dict[str, int]) -> AdaptedPreshape | None:
        """Step 2c: keep c, move each hand toward the closest surface points of its fingertips
        that do not touch yet (their mean displacement), adapt again."""
        current = rejected
        for _ in range(self.config.new_pose_iterations):
            moved = []
            for hand in current.hands:
                free = [c for c in hand.contacts if not c.in_contact and np.all(np.isfinite(c.object_point))]
                shift = np.mean([np.asarray(c.object_point) - np.asarray(c.finger_point) for c in free], axis=0) if free else np.zeros(3)
                moved.append(StartingPose(hand.modes, *(Pose(p.pos + shift, p.rot) for p in (hand.nominal_pose, hand.contact_pose, hand.start_pose))))
            if all(np.allclose(m.contact.pos, h.contact_pose.pos) for m, h in zip(moved, current.hands)):
                break
            self.query.set_configuration(self.scene.home_configuration(), object_pose)
            candidate = self._adapt_at(preshape, moved, counts, new_start=True)
            if candidate is None:
                break
            current = candidate
            if candidate.score.total >= self.config.threshold:
                return candidate
        return current if current is not rejected else None


def adapt_preshapes(
    scene: Scene,
    object_pose: TablePose,
    preshapes: Sequence[PreshapeInput],
    config: AdaptationConfig = AdaptationConfig(),
    adapter: PreshapeAdapter | None = None,
) -> AdaptationResult:
    """Phase 2 for all preshapes of a category (module docstring)."""
    started = time.perf_counter()
    adapter = adapter if adapter is not None else PreshapeAdapter(scene, config)
    config = adapter.config
    counts: dict[str, int] = {}
    everything: list[AdaptedPreshape] = []
    by_name = {p.name: p for p in preshapes}
    for preshape in preshapes:
        everything.extend(adapter.adapt_preshape(preshape, object_pose, counts))
    everything.sort(key=lambda a: -a.score.total)
    good = [a for a in everything if a.score.total >= config.threshold]
    bad = [a for a in everything if a.score.total < config.threshold]
    if not good:
        for rejected in bad[: config.new_pose_candidates]:
            retried = adapter.new_starting_pose(by_name[rejected.name], rejected, object_pose, counts)
            if retried is not None and retried.score.total >= config.threshold:
                good.append(retried)
        good.sort(key=lambda a: -a.score.total)
    counts["above_threshold"] = len(good)
    adapter.query.set_configuration(scene.home_configuration(), object_pose)
    return AdaptationResult(adapted=tuple(good), rejected=tuple(bad), counts=counts, elapsed_s=time.perf_counter() - started)
