"""Hand-built reference plans for checking execution and the judge on real grasps.

A reference grasp is built kinematically, step by step, the way a careful person would:

1. the palm is put by arm IK at a pose around the object (`grasp_offset` from the object's
   centre, rotation `palm_rot`), reached along the straight line `approach`;
2. each finger closes along a path in its joint space (a polyline of waypoints from open to
   closed); the contact configuration is the first point on the path where any link of the
   finger touches the object (scan + bisection on the signed distance, to 0.2 mm);
3. a squeeze: each finger is commanded `squeeze_rad` further along the last segment of its
   path (largest joint change), so that its position servo presses on the object;
4. a straight vertical lift of `lift_m` (IK along the line with the arm's joints only, the
   wrist held), the fingers holding the squeeze.

`top_pinch_grasp` is the grasp fixture of the tests: the library's stapler (0.4 kg,
20 × 4 × 6 cm) standing across the hand's path, taken from above with the four fingertips on
its far face and the thumb's tip on its near face. The Shadow Hand's thumb meets the curled
fingers only 6–7 cm below the palm and 9–14 cm along it, so a box is held in front of the
palm, not against it, and must be ≤ ~4.5 cm wide: a 6 × 6 cm box can neither be pinched (the
thumb cannot reach its near face) nor wrapped (proximal + middle phalanges, 7 cm, do not reach
round a 6 cm deep face). `pad_slide` presses four fingertips on a flat object and drags it.

These are fixtures, not planner output: they show how a plan is put together and what the
physics does with it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from pregrasp.motion.trajectory import JointTrajectory
from pregrasp.sim.execute import Phase
from pregrasp.world.kinematics import ArmIK, FingerChain, Pose, SceneQuery, arm_ik, finger_chains
from pregrasp.world.scene import Scene, TablePose

PALM_DOWN_FINGERS_FORWARD = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
"""Palm frame columns in the world: thumb side (x) to the left, back of the hand (y) up so the
palm faces down, fingers (z) forward."""

FingerPath = Sequence[Mapping[str, float]]
"""Waypoints of one finger's hand-local joints (e.g. {"FFJ2": 0.5, "FFJ1": 0.1}); joints a
waypoint does not name keep 0 (J0 followers are set from their J1 leaders)."""


@dataclass(frozen=True)
class FingerClosure:
    """Where a finger's closing path first touched the object."""

    finger: str
    touched: bool
    path_fraction: float  # along the whole path, 0..1
    distance: float  # signed distance at the contact configuration, m
    link: str  # the finger's collision geom nearest the object there
    path: tuple[np.ndarray, ...]  # the closing path's points (chain joint values)
    contact_q: Mapping[str, float]  # model joint names
    squeeze_q: Mapping[str, float]


@dataclass(frozen=True)
class ReferencePlan:
    """A plan with its start state and what was built kinematically."""

    phases: tuple[Phase, ...]
    initial_q: np.ndarray
    object_pose: TablePose
    grasp_palm: Pose
    closures: tuple[FingerClosure, ...]

    @property
    def n_touching(self) -> int:
        return sum(c.touched for c in self.closures)


def _line_ik(ik: ArmIK, start: Pose, end: Pose, seed: np.ndarray, n: int) -> np.ndarray:
    """IK along the straight line from `start` to `end` (same rotation): (n + 1, k) joint values."""
    rows = [seed]
    q = seed
    for s in np.linspace(0.0, 1.0, n + 1)[1:]:
        target = Pose(start.pos + s * (end.pos - start.pos), end.rot)
        result = ik.solve(target, seed=q, max_iterations=80)
        if not result.success:
            raise RuntimeError(f"reference plan: IK failed along the line at s = {s:.2f} ({result.position_error:.2e} m)")
        q = result.q
        rows.append(q)
    return np.array(rows)


def _line_arm_only(query: SceneQuery, side: str, q_ik: np.ndarray, end: Pose, n: int, iterations: int = 20) -> np.ndarray:
    """Like `_line_ik` but moving the 7 arm joints only, the wrist held (damped least squares
    on the palm's 6-D Jacobian): (n + 1, k) values of the IK joints (arm then wrist).

    The palm-chain IK may swing the Shadow Hand's wrist to its limits along a lift; a wrist
    held still keeps the grasp the hand closed."""
    scene = query.scene
    robot = scene.robot
    model = scene.model
    arm = robot.arm_joints(side)
    dofs = np.array([model.jnt_dofadr[model.joint(j).id] for j in arm])
    palm = model.body(robot.palm_body(side)).id
    query.set_arm(side, q_ik)
    start = query.palm_pose(side)
    q = np.array(q_ik, dtype=float)
    rows = [q.copy()]
    limits = np.array([model.joint(j).range for j in arm])
    for s in np.linspace(0.0, 1.0, n + 1)[1:]:
        target = start.pos + s * (end.pos - start.pos)
        for _ in range(iterations):
            query.set_arm(side, q)
            pose = query.palm_pose(side)
            err = np.concatenate([target - pose.pos, 0.5 * _rotation_error(pose.rot, end.rot)])
            if np.linalg.norm(err[:3]) < 1e-5 and np.linalg.norm(err[3:]) < 1e-4:
                break
            jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
            mujoco.mj_comPos(model, query.data)
            mujoco.mj_jacBody(model, query.data, jacp, jacr, palm)
            jac = np.vstack([jacp[:, dofs], 0.5 * jacr[:, dofs]])
            step = jac.T @ np.linalg.solve(jac @ jac.T + 1e-6 * np.eye(6), err)
            q[: len(arm)] = np.clip(q[: len(arm)] + step, limits[:, 0], limits[:, 1])
        query.set_arm(side, q)
        if np.linalg.norm(query.palm_pose(side).pos - target) > 5e-4:
            raise RuntimeError(f"reference plan: the arm cannot follow the line at s = {s:.2f}")
        rows.append(q.copy())
    return np.array(rows)


def _clear_of_limits(ik: ArmIK, margin: float = 0.3) -> Callable[[np.ndarray], bool]:
    """IK acceptance: every arm joint at least `margin` rad inside its range (so that the arm
    alone can carry the hand along a lift); the wrist may be anywhere."""
    lo, hi = ik.limits[:7, 0] + margin, ik.limits[:7, 1] - margin

    def accept(q: np.ndarray) -> bool:
        return bool(np.all(q[:7] >= lo) and np.all(q[:7] <= hi))

    return accept


def _rotation_error(current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Axis × angle (world frame) of the rotation from `current` to `target`."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, (target @ current.T).ravel())
    vel = np.empty(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


def smooth_trajectory(names: Sequence[str], rows: np.ndarray, duration: float) -> JointTrajectory:
    """Waypoints `rows` spread over `duration` with a cosine time law (zero speed at both ends)."""
    s = np.linspace(0.0, 1.0, len(rows))
    times = duration * np.arccos(1.0 - 2.0 * s) / np.pi  # s(t) = (1 − cos(πt/T)) / 2
    return JointTrajectory(tuple(names), times, np.asarray(rows, dtype=float))


def _chain_values(scene: Scene, chain: FingerChain, waypoint: Mapping[str, float]) -> np.ndarray:
    local = [scene.robot.hand_local_name(chain.side, j) for j in chain.joints]
    unknown = set(waypoint) - set(local)
    if unknown:
        raise ValueError(f"finger '{chain.name}': waypoint names joints {sorted(unknown)} not in the chain")
    raw = np.array([waypoint.get(n, 0.0) for n in local])
    return chain.expand(raw[chain.free])


def _chain_distance(query: SceneQuery, chain: FingerChain, q: np.ndarray) -> float:
    """Smallest signed distance from any link of the chain (at `q`) to the object."""
    return _nearest_link(query, chain, q)[0]


def _nearest_link(query: SceneQuery, chain: FingerChain, q: np.ndarray) -> tuple[float, int]:
    query.set_qpos(chain.qpos, q)
    return min((query.geom_distance(g, 0.1)[0], g) for g in chain.geoms)


def path_at(points: Sequence[np.ndarray], u: float) -> tuple[np.ndarray, int]:
    """The point a fraction `u` (0..1, by max-norm length) along a polyline, and its segment."""
    lengths = [float(np.max(np.abs(b - a))) for a, b in zip(points, points[1:])]
    target = min(max(u, 0.0), 1.0) * sum(lengths)
    for i, length in enumerate(lengths):
        if target <= length or i == len(lengths) - 1:
            f = 0.0 if length == 0 else min(1.0, target / length)
            return points[i] + f * (points[i + 1] - points[i]), i
        target -= length
    raise ValueError("a path needs at least two points")


def close_finger(
    query: SceneQuery, scene: Scene, chain: FingerChain, path: FingerPath, squeeze_rad: float,
    tolerance: float = 2e-4, scan_step: float = 0.02,
) -> FingerClosure:
    """Move `chain` along `path` until a link touches the object (see the module docstring)."""
    points = tuple(_chain_values(scene, chain, w) for w in path)
    if len(points) < 2:
        raise ValueError(f"finger '{chain.name}': a closing path needs at least two waypoints")
    total = sum(float(np.max(np.abs(b - a))) for a, b in zip(points, points[1:]))
    if _chain_distance(query, chain, points[0]) <= 0.0:
        raise ValueError(f"finger '{chain.name}': the path starts inside the object")
    step = scan_step / max(total, 1e-9)
    lo, hi = 0.0, None
    for u in np.arange(step, 1.0 + step, step):
        u = min(float(u), 1.0)
        if _chain_distance(query, chain, path_at(points, u)[0]) <= 0.0:
            hi = u
            break
        lo = u
    if hi is not None:
        while (hi - lo) * total > 1e-4:
            mid = 0.5 * (lo + hi)
            if _chain_distance(query, chain, path_at(points, mid)[0]) <= 0.0:
                hi = mid
            else:
                lo = mid
    fraction = lo if hi is not None else 1.0
    contact, segment = path_at(points, fraction)
    dist, link = _nearest_link(query, chain, contact)
    direction = points[segment + 1] - points[segment]
    peak = float(np.max(np.abs(direction)))
    squeeze = contact + squeeze_rad * direction / peak if peak > 0 else contact
    squeeze = np.clip(squeeze, chain.limits[:, 0], chain.limits[:, 1])
    query.set_qpos(chain.qpos, contact)
    return FingerClosure(
        finger=chain.name, touched=hi is not None and dist <= tolerance, path_fraction=fraction, distance=dist,
        link=scene.model.geom(link).name,
        path=points, contact_q=dict(zip(chain.joints, (float(v) for v in contact))),
        squeeze_q=dict(zip(chain.joints, (float(v) for v in squeeze))),
    )


def grasp_plan(
    scene: Scene,
    object_pose: TablePose,
    *,
    palm_rot: np.ndarray,
    grasp_offset: Sequence[float],
    approach: Sequence[float],
    finger_paths: Mapping[str, FingerPath],
    squeeze_rad: Mapping[str, float],
    palm_offset: Sequence[float] = (0.0, 0.0, 0.0),
    lift_m: float = 0.15,
    durations: tuple[float, float, float, float] = (0.8, 0.8, 0.4, 1.5),
    side: str = "right",
) -> ReferencePlan:
    """A reference grasp-and-lift plan (module docstring). `approach` is the palm's straight
    motion into the grasp pose (world, m); `durations` are of approach, close, squeeze and
    lift (s). `palm_offset` (world, m) moves the arm's whole motion while the fingers do what
    they do in the plan without it: the same plan with the hand displaced (e.g. onto air)."""
    robot = scene.robot
    query = SceneQuery(scene)
    query.set_object(object_pose)
    centre = scene.object_pose_qpos(object_pose)[:3]
    ik = arm_ik(robot, side)
    nominal = Pose(centre + np.asarray(grasp_offset, dtype=float), np.asarray(palm_rot))
    nominal_q = ik.solve(nominal, restarts=30, accept=_clear_of_limits(ik))
    if not nominal_q.success:
        raise RuntimeError("reference plan: the grasp pose is out of reach")
    query.set_arm(side, nominal_q.q)  # the fingers close around the object at the nominal pose
    grasp = Pose(nominal.pos + np.asarray(palm_offset, dtype=float), nominal.rot)
    pre = Pose(grasp.pos - np.asarray(approach, dtype=float), grasp.rot)
    start = ik.solve(pre, seed=nominal_q.q, restarts=10)
    if not start.success:
        raise RuntimeError("reference plan: the pre-grasp pose is out of reach")
    approach_rows = _line_ik(ik, pre, grasp, start.q, 8)
    chains = finger_chains(scene, side)
    finger_names = tuple(j for c in chains for j in c.joints)
    open_q: dict[str, float] = {}
    for chain in chains:
        path = finger_paths.get(chain.name, [{}])
        open_q.update(zip(chain.joints, (float(v) for v in _chain_values(scene, chain, path[0]))))
    for chain in chains:
        query.set_qpos(chain.qpos, np.array([open_q[j] for j in chain.joints]))
    closures = []
    contact_q, squeeze_q = dict(open_q), dict(open_q)
    for chain in chains:
        if chain.name not in finger_paths:
            continue
        closure = close_finger(query, scene, chain, finger_paths[chain.name], squeeze_rad.get(chain.name, 0.0))
        closures.append(closure)
        contact_q.update(closure.contact_q)
        squeeze_q.update(closure.squeeze_q)
    lift_rows = _line_arm_only(query, side, approach_rows[-1], Pose(grasp.pos + np.array([0.0, 0.0, lift_m]), grasp.rot), 10)

    arm_names = robot.ik_joints(side)
    vec = lambda values: np.array([values[j] for j in finger_names])  # noqa: E731
    t_approach, t_close, t_squeeze, t_lift = durations
    # every finger follows its own path up to its contact, all in step (one parameter u)
    close_rows = []
    for u in np.linspace(0.0, 1.0, 25):
        values = dict(open_q)
        for closure in closures:
            chain = next(c for c in chains if c.name == closure.finger)
            values.update(zip(chain.joints, (float(v) for v in path_at(closure.path, u * closure.path_fraction)[0])))
        close_rows.append(vec(values))
    phases = (
        Phase("approach", "approach", smooth_trajectory(arm_names, approach_rows, t_approach)),
        Phase("close", "grasp", smooth_trajectory(finger_names, np.array(close_rows), t_close)),
        Phase("squeeze", "squeeze", smooth_trajectory(finger_names, np.linspace(vec(contact_q), vec(squeeze_q), 5), t_squeeze)),
        Phase("lift", "lift", smooth_trajectory(arm_names, lift_rows, t_lift)),
    )
    q0 = scene.home_configuration()
    index = {n: i for i, n in enumerate(scene.joint_names)}
    q0[[index[n] for n in arm_names]] = approach_rows[0]
    q0[[index[n] for n in finger_names]] = vec(open_q)
    return ReferencePlan(phases=phases, initial_q=q0, object_pose=object_pose, grasp_palm=grasp, closures=tuple(closures))


STAPLER_POSE = TablePose(0.55, -0.30, np.pi / 2)
"""The stapler standing across the hand's path (long axis along y), in the right hand's reach."""

_FINGER_PATH = ({"J2": 0.3, "J1": 0.1}, {"J2": 0.5, "J1": 0.3}, {"J2": 0.6, "J1": 1.2})
"""Four fingers: flex at the knuckle with the tips past the far face, then curl (J1, and J0
with it) so that the tips come back onto the face from beyond it."""

THUMB_PATH = (
    {"THJ4": 0.4, "THJ3": 1.2, "THJ2": 0.1},
    {"THJ4": 1.047, "THJ3": 1.2, "THJ2": 0.1},
)
"""Thumb: flexed down (THJ3) before the approach, so that it comes down in front of the near
face with ~1 cm to spare, then in against it by opposition (THJ4), tip first."""


def top_pinch_grasp(
    scene: Scene,
    object_pose: TablePose = STAPLER_POSE,
    *,
    palm_offset: Sequence[float] = (0.0, 0.0, 0.0),
    finger_squeeze: float = 0.1,
    thumb_squeeze: float = 0.3,
    lift_m: float = 0.15,
    durations: tuple[float, float, float, float] = (0.8, 0.8, 0.4, 1.5),
) -> ReferencePlan:
    """Take a 4 cm wide, 6 cm tall box (the stapler at `STAPLER_POSE`) from above: palm down
    4.5 cm above its top, four fingertips on its far face, the thumb's tip on its near face.

    Palm 11.5 cm behind the box's centre and 7.5 cm above it: the near face is then 9.5 cm in
    front of the palm frame along the fingers, where the thumb's tip reaches it with THJ3 at
    1.2 rad and THJ4 ≈ 0.6 (the thumb cannot oppose nearer the palm); the far face at 13.5 cm is
    where the curled fingertips land, ~2.5 cm below its top edge.
    Squeezes are unequal on purpose: the thumb alone balances four fingers. 0.1 rad on the
    fingers and 0.3 rad on the thumb give ~20 N of grip in total; with 0.03 / 0.2 rad (~9 N)
    the stapler lifted but slipped 9 mm and turned 17° about the grasp axis in the hand."""
    paths = {name: tuple({f"{name.upper()}{k}": v for k, v in w.items()} for w in _FINGER_PATH) for name in ("ff", "mf", "rf", "lf")}
    paths["th"] = THUMB_PATH
    squeeze = {name: finger_squeeze for name in ("ff", "mf", "rf", "lf")}
    squeeze["th"] = thumb_squeeze
    return grasp_plan(
        scene, object_pose, palm_rot=PALM_DOWN_FINGERS_FORWARD, grasp_offset=(-0.115, 0.0, 0.075),
        approach=(0.0, 0.0, -0.06), finger_paths=paths, squeeze_rad=squeeze, palm_offset=palm_offset,
        lift_m=lift_m, durations=durations,
    )


CD_POSE = TablePose(0.65, -0.35, 0.0)
"""A flat object lying in the right hand's reach, 35 cm beyond the table's near edge."""

CARD_POSE = TablePose(0.65, -0.35, math.pi / 2)
"""A credit card with its long side across the hand, so that all four fingertips land on it."""

_PRESS_PATH = ({"J2": 0.3, "J1": 0.15}, {"J2": 1.1, "J1": 0.55})
"""Fingers flexing down onto a flat object from above: the distal pads meet the table top at
30–50° from it."""


def _first_touch_height(query: SceneQuery, ik: ArmIK, side: str, xy: np.ndarray, rot: np.ndarray,
                        z_high: float, z_low: float, seed: np.ndarray) -> tuple[float, np.ndarray]:
    """The palm height at which a finger first touches the object when the palm is lowered from
    `z_high` toward `z_low` (1 mm scan, then bisection to 0.1 mm); with the arm joint values there."""
    hand = query.hand_geoms(side)

    def gap(z: float) -> tuple[float, np.ndarray]:
        result = ik.solve(Pose(np.array([xy[0], xy[1], z]), rot), seed=seed, max_iterations=80)
        if not result.success:
            raise RuntimeError(f"reference plan: palm height {z:.3f} m is out of reach")
        query.set_arm(side, result.q)
        return min(query.geom_distance(g, 0.2)[0] for g in hand), result.q

    if gap(z_high)[0] <= 0.0:
        raise RuntimeError("reference plan: the fingers already touch the object at the start height")
    hi, lo = z_high, None
    for z in np.arange(z_high - 0.001, z_low, -0.001):  # 1 mm steps: thinner than a CD
        if gap(float(z))[0] <= 0.0:
            lo = float(z)
            break
        hi = float(z)
    if lo is None:
        raise RuntimeError("reference plan: the fingers do not come down onto the object between the heights given")
    while hi - lo > 1e-4:
        mid = 0.5 * (hi + lo)
        if gap(mid)[0] > 0.0:
            hi = mid
        else:
            lo = mid
    return hi, gap(hi)[1]


def pad_slide(
    scene: Scene,
    object_pose: TablePose = CARD_POSE,
    *,
    pad_offset: Sequence[float] = (0.0, 0.0),
    slide: Sequence[float] = (-0.15, 0.0),
    clearance_m: float = 0.01,
    press_rad: float = 0.2,
    fingers: Sequence[str] = ("ff", "mf", "rf", "lf"),
    durations: tuple[float, float, float, float] = (0.8, 0.5, 0.3, 1.5),
    side: str = "right",
) -> ReferencePlan:
    """Press finger pads onto a flat object and drag it over the table (default: a credit card,
    15 cm toward the table's near edge at 0.1 m/s).

    The palm is down, fingers forward (`PALM_DOWN_FINGERS_FORWARD`), the thumb out of the way
    in the palm plane. The palm is placed so that the fingertips are `pad_offset` (x, y) from
    the object's centre (use 3 cm beyond it on a CD, clear of its 15 mm hole), at the height
    where the first finger touches the object (scan and bisection) plus `clearance_m`; then each
    finger of `fingers` flexes along `_PRESS_PATH` until its pad touches, and is commanded
    `press_rad` further so that it presses. The press must exceed the play of the fingers'
    distal joints: J0 hangs on its J1 through a tendon with ±1 mm (±0.14 rad) of slack, so
    the first ~0.1 rad of a squeeze only folds the fingertip back; 0.2 rad gives ~0.6 N per
    pad (2–2.5 N in all; 0.15 rad gives 1.8 N and the card slips 6 mm instead of 4). Then the palm moves by `slide` (x, y) at constant height. `durations` are of
    approach, close, press and slide (s)."""
    robot = scene.robot
    query = SceneQuery(scene)
    query.set_object(object_pose)
    chains = finger_chains(scene, side)
    names = tuple(j for c in chains for j in c.joints)
    paths = {c.name: tuple({f"{c.name.upper()}{k}": v for k, v in w.items()} for w in _PRESS_PATH) for c in chains if c.name in fingers}
    open_q: dict[str, float] = {}
    for chain in chains:
        start = paths[chain.name][0] if chain.name in paths else {}
        open_q.update(zip(chain.joints, (float(v) for v in _chain_values(scene, chain, start))))
        query.set_qpos(chain.qpos, np.array([open_q[j] for j in chain.joints]))
    ik = arm_ik(robot, side)
    top = scene.table.top_z + float(scene.object.extents[2]) if scene.object is not None else scene.table.top_z
    probe = ik.solve(Pose(np.array([object_pose.x - 0.15, object_pose.y, top + 0.15]), PALM_DOWN_FINGERS_FORWARD), restarts=10)
    if not probe.success:
        raise RuntimeError("reference plan: the hand cannot be put over the object")
    query.set_arm(side, probe.q)
    palm = query.palm_pose(side)
    tips = query.fingertip_positions(side)
    reach = np.mean([tips[f] for f in fingers], axis=0) - palm.pos
    target_xy = np.array([object_pose.x, object_pose.y]) + np.asarray(pad_offset, dtype=float) - reach[:2]
    z_touch, q_touch = _first_touch_height(query, ik, side, target_xy, PALM_DOWN_FINGERS_FORWARD, top + 0.15, top - 0.05, probe.q)
    placed = Pose(np.array([target_xy[0], target_xy[1], z_touch + clearance_m]), PALM_DOWN_FINGERS_FORWARD)
    above = Pose(placed.pos + np.array([0.0, 0.0, 0.05]), placed.rot)
    slid = Pose(placed.pos + np.array([slide[0], slide[1], 0.0]), placed.rot)
    start = ik.solve(above, seed=q_touch)
    if not start.success:
        raise RuntimeError("reference plan: the pre-slide pose is out of reach")
    approach_rows = _line_ik(ik, above, placed, start.q, 8)
    query.set_arm(side, approach_rows[-1])
    closures = []
    contact_q, press_q = dict(open_q), dict(open_q)
    for chain in chains:
        if chain.name not in paths:
            continue
        closure = close_finger(query, scene, chain, paths[chain.name], press_rad)
        closures.append(closure)
        contact_q.update(closure.contact_q)
        press_q.update(closure.squeeze_q)
    slide_rows = _line_ik(ik, placed, slid, approach_rows[-1], 15)
    arm_names = robot.ik_joints(side)
    vec = lambda values: np.array([values[j] for j in names])  # noqa: E731
    t_approach, t_close, t_press, t_slide = durations
    phases = (
        Phase("approach", "approach", smooth_trajectory(arm_names, approach_rows, t_approach)),
        Phase("close", "grasp", smooth_trajectory(names, np.linspace(vec(open_q), vec(contact_q), 9), t_close)),
        Phase("press", "squeeze", smooth_trajectory(names, np.linspace(vec(contact_q), vec(press_q), 5), t_press)),
        Phase("slide", "slide", smooth_trajectory(arm_names, slide_rows, t_slide)),
    )
    q0 = scene.home_configuration()
    index = {n: i for i, n in enumerate(scene.joint_names)}
    q0[[index[n] for n in arm_names]] = approach_rows[0]
    q0[[index[n] for n in names]] = vec(open_q)
    return ReferencePlan(phases=phases, initial_q=q0, object_pose=object_pose, grasp_palm=placed, closures=tuple(closures))
