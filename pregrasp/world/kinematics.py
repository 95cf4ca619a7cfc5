"""Kinematic queries the planner calls in tight loops: FK, arm IK, collisions, fingertip distances.

Everything is built once: `ArmIK` compiles a small palm-chain model per arm (arm + wrist joints,
no fingers) and keeps one mink configuration; `SceneQuery` keeps one `MjData` of the scene.
No call recompiles a model or reloads a mesh. `ArmIK` remembers its last `SOLVE_CACHE_SIZE`
local solves (each a pure function of target, seed and tolerances): a repeated solve costs a
lookup and returns the same result to the bit.

Palm frame (the frame IK places): the hand model's palm body. For the Shadow Hand its z axis
points from the wrist toward the fingers, the palm faces -y (fingers flex toward -y) and the
thumb is on +x for a right hand, on -x for the (mirrored) left hand.
"""

from __future__ import annotations

import copy
import ctypes
import functools
import math
from collections import OrderedDict
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, replace

import daqp
import mink
import mujoco
import numpy as np

from pregrasp.world.robot import Robot, compose_robot
from pregrasp.world.scene import SUPPORT_GEOM, Scene, TablePose


# --------------------------------------------------------------------------------------------
# Rotations


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.asarray(mat, dtype=float).ravel())
    return quat


_NO_POINTS = np.full(6, np.nan)
_NO_POINTS.setflags(write=False)
"""`SceneQuery.geom_distance`'s nearest points when none lies within its `max_distance` (read-only)."""


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) of the rotation between two rotation matrices: arccos((tr(AᵀB) − 1) / 2)."""
    cos = (np.trace(a.T @ b) - 1.0) / 2.0
    return float(np.arccos(min(1.0, max(-1.0, cos))))  # clipped with Python's min and max: np.clip costs ~3 µs


@dataclass(frozen=True)
class Pose:
    """A rigid pose: position (m) and rotation matrix, world frame unless stated otherwise."""

    pos: np.ndarray
    rot: np.ndarray

    @staticmethod
    def from_quat(pos: np.ndarray, quat: np.ndarray) -> Pose:
        return Pose(np.asarray(pos, dtype=float), quat_to_mat(quat))

    @property
    def quat(self) -> np.ndarray:
        return mat_to_quat(self.rot)

    def compose(self, other: Pose) -> Pose:
        """self ∘ other: `other` expressed in this pose's frame, mapped to this pose's parent."""
        return Pose(self.pos + self.rot @ other.pos, self.rot @ other.rot)

    def inverse(self) -> Pose:
        return Pose(-self.rot.T @ self.pos, self.rot.T)


# --------------------------------------------------------------------------------------------
# Arm IK (mink)


@dataclass(frozen=True)
class IKResult:
    """Outcome of an IK solve. Failure is a value: `success` False with the residual errors."""

    success: bool
    q: np.ndarray  # joint values in `ArmIK.joint_names` order (arm then wrist)
    position_error: float  # m
    rotation_error: float  # rad
    iterations: int


SOLVE_CACHE_SIZE = 8192
"""Local IK solves an `ArmIK` remembers (`ArmIK._solve_from`; ~0.3 kB each)."""


class ArmIK:
    """Palm-pose IK for one arm with mink: a frame task on the palm, a weak posture task toward
    the seed (redundancy resolution), joint limits as QP inequalities, solved with daqp.

    Each iteration solves min ‖J Δq − e‖²_W + λ‖Δq‖² s.t. limits (mink's differential IK)
    and applies Δq; it stops when the palm is within `position_tolerance` and
    `rotation_tolerance` of the target.
    """

    def __init__(self, robot: Robot, side: str):
        self.robot = robot
        self.side = side
        spec = compose_robot(robot.description, sides=[side], kinematic_only=True)
        self.model = spec.compile()
        self.joint_names = robot.ik_joints(side)
        m = self.model
        self._qpos_index = np.array([m.jnt_qposadr[m.joint(n).id] for n in self.joint_names])
        if len(self._qpos_index) != m.nq:
            raise AssertionError("the palm-chain model must contain exactly the IK joints")
        self.limits = np.array([m.joint(n).range for n in self.joint_names])
        self.palm_body = robot.palm_body(side)
        self.configuration = mink.Configuration(m)
        self._solved: OrderedDict[bytes, IKResult] = OrderedDict()  # `_solve_from` results, least recently used first
        self.frame_task = mink.FrameTask(self.palm_body, "body", position_cost=1.0, orientation_cost=0.3, lm_damping=1e-3)
        self.posture_task = mink.PostureTask(m, cost=1e-3)
        self.mink_limits = [mink.ConfigurationLimit(m)]
        self._step = _IKStep(m, self.frame_task, self.posture_task, self.mink_limits[0])
        home = robot.home(side)
        self.home = np.array([home[n] for n in self.joint_names])
        self.base_point, self.reach = _arm_reach(m, self.joint_names, self.limits, m.body(self.palm_body).id)

    def holding(self, joints: Collection[str], q: np.ndarray) -> ArmIK:
        """A copy of this solver with `joints` held at their values in `q` (IK joint order): their
        limits narrowed to ±1e-6 rad there (a mink limit of its own, the model shared), with a
        solve cache of its own (a held solve is not the free one)."""
        solver = copy.copy(self)
        limits = self.limits.copy()
        held = mink.ConfigurationLimit(self.model)
        held.lower, held.upper = held.lower.copy(), held.upper.copy()
        for i, name in enumerate(self.joint_names):
            if name in joints:
                limits[i] = (q[i] - 1e-6, q[i] + 1e-6)
                adr = self.model.jnt_qposadr[self.model.joint(name).id]
                held.lower[adr], held.upper[adr] = limits[i]
        solver.limits = limits
        solver.mink_limits = [held]
        solver._step = _IKStep(self.model, self.frame_task, self.posture_task, held)
        solver._solved = OrderedDict()
        return solver

    def beyond_reach(self, point: np.ndarray) -> float:
        """How far (m) the palm origin at `point` would lie beyond the arm's reach plus
        `REACH_MARGIN` (≤ 0: within it)."""
        return float(np.linalg.norm(np.asarray(point, dtype=float) - self.base_point)) - self.reach - REACH_MARGIN

    def reaches(self, point: np.ndarray, position_tolerance: float = 5e-4) -> bool:
        """Whether `solve` tries to put the palm origin at `point` at all: not when it lies more
        than the position tolerance beyond the reach (`beyond_reach`)."""
        return self.beyond_reach(point) <= position_tolerance

    def fk(self, q: np.ndarray) -> Pose:
        """Palm pose for IK joint values `q` (the small model; equals the scene's FK)."""
        self.configuration.update(self._to_qpos(q))
        data = self.configuration.data
        body = self.model.body(self.palm_body).id
        return Pose(data.xpos[body].copy(), data.xmat[body].reshape(3, 3).copy())

    def _to_qpos(self, q: np.ndarray) -> np.ndarray:
        qpos = np.zeros(self.model.nq)
        qpos[self._qpos_index] = q
        return qpos

    def solve(
        self,
        target: Pose,
        seed: np.ndarray | None = None,
        max_iterations: int = 60,
        position_tolerance: float = 5e-4,
        rotation_tolerance: float = 5e-3,
        restarts: int = 0,
        rng: np.random.Generator | None = None,
        accept: Callable[[np.ndarray], bool] | None = None,
    ) -> IKResult:
        """Joint values that put the palm at `target`, from `seed` (default: home), with up to
        `restarts` extra attempts from seeded random configurations if the first fails.

        `accept(q)` can reject a converged solution (e.g. one in collision); the search then
        goes on with the next seed, and a rejected solution is reported as a failure."""
        seeds = [np.asarray(seed if seed is not None else self.home, dtype=float)]
        if not self.reaches(target.pos, position_tolerance):
            # no joint values put the palm there: the same failure the iterations would end in
            # (on three Table 2 trials 33 % of the solves, 37 % of the IK time, none solved)
            return IKResult(False, np.clip(seeds[0], self.limits[:, 0], self.limits[:, 1]), self.beyond_reach(target.pos), math.inf, 0)
        if restarts:
            rng = rng if rng is not None else np.random.default_rng(0)
            lo, hi = self.limits[:, 0], self.limits[:, 1]
            seeds += [lo + (hi - lo) * rng.uniform(0.15, 0.85, size=len(lo)) for _ in range(restarts)]
        best: IKResult | None = None
        for start in seeds:
            result = self._solve_from(target, start, max_iterations, position_tolerance, rotation_tolerance)
            if result.success and accept is not None and not accept(result.q):
                result = IKResult(False, result.q, result.position_error, result.rotation_error, result.iterations)
                best = best if best is not None else result
                continue
            if result.success:
                return result
            if best is None or result.position_error < best.position_error:
                best = result
        assert best is not None
        return best

    def _solve_from(self, target: Pose, seed: np.ndarray, max_iterations: int, pos_tol: float, rot_tol: float) -> IKResult:
        """One local solve from `seed`: a pure function of its arguments (the solver's state is
        reset from the seed), so a repeated call returns the remembered result (`SOLVE_CACHE_SIZE`
        calls, least recently used forgotten first). Planning asks the same solve again and again
        (a grasp candidate tried again after each slide, the same approach from the same seed):
        on four Table 2 trials 2–38 % of the calls were repeats, 0–10 % of the planning time."""
        key = b"".join((np.ascontiguousarray(target.pos, dtype=float).tobytes(), np.ascontiguousarray(target.rot, dtype=float).tobytes(),
                        np.ascontiguousarray(seed, dtype=float).tobytes(), np.array([max_iterations, pos_tol, rot_tol], dtype=float).tobytes()))
        known = self._solved.get(key)
        if known is not None:
            self._solved.move_to_end(key)
            return replace(known, q=known.q.copy())
        result = self._solve_uncached(target, seed, max_iterations, pos_tol, rot_tol)
        self._solved[key] = replace(result, q=result.q.copy())
        if len(self._solved) > SOLVE_CACHE_SIZE:
            self._solved.popitem(last=False)
        return result

    def _solve_uncached(self, target: Pose, seed: np.ndarray, max_iterations: int, pos_tol: float, rot_tol: float) -> IKResult:
        q = np.clip(seed, self.limits[:, 0], self.limits[:, 1])
        configuration = self.configuration
        configuration.update(self._to_qpos(q))
        self.frame_task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(target.rot), target.pos))
        self.posture_task.set_target(configuration.q.copy())
        body = self.model.body(self.palm_body).id
        data = configuration.data
        pos_err = rot_err = np.inf
        iteration = 0
        history: list[float] = []
        for iteration in range(1, max_iterations + 1):
            pos_err = float(np.linalg.norm(data.xpos[body] - target.pos))
            rot_err = rotation_angle(data.xmat[body].reshape(3, 3), target.rot)
            if pos_err <= pos_tol and rot_err <= rot_tol:
                return IKResult(True, configuration.q[self._qpos_index].copy(), pos_err, rot_err, iteration - 1)
            # stagnation: far from the target and no longer getting closer (limits or out of reach)
            history.append(pos_err + 0.1 * rot_err)
            if len(history) > 8 and history[-1] > 0.98 * history[-6] and pos_err > 20 * pos_tol:
                break
            velocity = self._step(configuration)
            if velocity is None:
                break
            configuration.integrate_inplace(velocity, 1.0)
        pos_err = float(np.linalg.norm(data.xpos[body] - target.pos))
        rot_err = rotation_angle(data.xmat[body].reshape(3, 3), target.rot)
        ok = pos_err <= pos_tol and rot_err <= rot_tol
        return IKResult(ok, configuration.q[self._qpos_index].copy(), pos_err, rot_err, iteration)


REACH_MARGIN = 0.01
"""m beyond an arm's computed reach (`_arm_reach`, a local maximum's estimate of the true one)
at which IK is no longer tried."""


def _arm_reach(model: mujoco.MjModel, joints: Sequence[str], limits: np.ndarray, palm: int,
               starts: int = 8, samples: int = 1000) -> tuple[np.ndarray, float]:
    """(b, r): the anchor b of the chain's first joint (fixed: every joint moves what lies beyond
    it) and the largest distance r = max_q |p(q) − b| of the palm origin p from it within the
    joint limits: the best of `samples` seeded random configurations, each of the `starts` best
    climbed by projected gradient ascent (∇ = (p − b)ᵀ J_p / |p − b|). An estimate from below
    of the true maximum (within 1 mm of it on the Panda arm with the Shadow wrist: 0.8895 m from
    100 000 samples, the ascent finds more); `REACH_MARGIN` covers the rest."""
    data = mujoco.MjData(model)
    ids = [model.joint(n).id for n in joints]
    qpos, dofs = model.jnt_qposadr[ids], model.jnt_dofadr[ids]
    mujoco.mj_kinematics(model, data)
    base = data.xanchor[ids[0]].copy()
    jac = np.zeros((3, model.nv))

    def distance(q: np.ndarray) -> float:
        """|p(q) − b|, leaving `data` at q."""
        data.qpos[qpos] = q
        mujoco.mj_kinematics(model, data)
        return float(np.linalg.norm(data.xpos[palm] - base))

    lo, hi = limits[:, 0], limits[:, 1]
    configurations = lo + (hi - lo) * np.random.default_rng(0).uniform(size=(samples, len(lo)))
    reach = np.array([distance(q) for q in configurations])
    best = float(reach.max())
    for q in configurations[np.argsort(reach)[-starts:]]:
        step, current = 0.2, distance(q)
        for _ in range(100):
            mujoco.mj_comPos(model, data)
            mujoco.mj_jacBody(model, data, jac, None, palm)
            trial = np.clip(q + step * ((data.xpos[palm] - base) @ jac[:, dofs] / max(current, 1e-9)), lo, hi)
            value = distance(trial)
            if value > current:
                q, current = trial, value
                continue
            step *= 0.5
            if step < 1e-6:
                break
            distance(q)  # back at q for its Jacobian
        best = max(best, current)
    return base, best


IK_DAMPING = 1e-4
"""Levenberg–Marquardt damping of every IK step (mink's `damping`)."""


class _IKStep:
    """One step of mink's differential IK for `ArmIK`'s tasks (a frame task on the palm, a
    posture task) and one `mink.ConfigurationLimit`, i.e. `mink.solve_ik(configuration, [frame,
    posture], 1.0, "daqp", damping=IK_DAMPING, limits=[limit])`: the QP

        min ½ Δqᵀ H Δq + cᵀ Δq  s.t.  G Δq ≤ h,   W = [W_frame; W_posture],  H = WᵀW + (λ + μ) I,
        c = −[e_frame; e_posture]ᵀ W,  G = [P; −P],  h = [γ (q_max − q); γ (q − q_min)]

    assembled with mink's own arithmetic, operation for operation (the same step to the bit,
    tested), and solved by daqp as qpsolvers would pass it (inequalities only, lower bounds
    −1e30). The frame task's weighted residual is mink's (`compute_qp_residual`); what does not
    change between steps is computed once: the posture task's weighted Jacobian diag(cost) and
    the limit's rows P. For chains of hinge and slide joints only (q ⊖ q' = q − q' exactly, as
    `mj_differentiatePos` with dt 1 computes it), which the IK models are. Skipping mink's
    generic assembly, the per-call limit check and qpsolvers' wrapping: 0.4x the time of
    `mink.solve_ik` per step (`benchmarks/kinematics.py`)."""

    def __init__(self, model: mujoco.MjModel, frame_task: mink.FrameTask, posture_task: mink.PostureTask,
                 limit: mink.ConfigurationLimit):
        hinge_or_slide = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        if model.nq != model.nv or any(int(model.jnt_type[j]) not in hinge_or_slide for j in range(model.njnt)):
            raise ValueError("_IKStep: the IK chain must have hinge and slide joints only")
        if posture_task._v_ids is not None or len(limit._ball_qposadr):
            raise ValueError("_IKStep: no posture-free joints or ball joints")
        self.frame_task, self.posture_task, self.limit = frame_task, posture_task, limit
        self.nv = model.nv
        self._posture_jacobian = posture_task.cost[:, None] * np.eye(model.nv)
        projection = limit.projection_matrix if limit.projection_matrix is not None else np.zeros((0, model.nv))
        self._G = np.vstack([projection, -projection])
        self._lower_bounds = np.full(len(self._G), -1e30)
        self._sense = np.zeros(len(self._G), dtype=ctypes.c_int)

    def __call__(self, configuration: mink.Configuration) -> np.ndarray | None:
        """Δq for the configuration's current joint values, or None when daqp finds no solution
        (mink's `NoSolutionFound`)."""
        nv = self.nv
        frame_jacobian, frame_error, frame_mu = self.frame_task.compute_qp_residual(configuration)
        posture, q = self.posture_task, configuration.data.qpos
        posture_error = posture.cost * (-posture.gain * (q - posture.target_q))
        posture_mu = posture.lm_damping * float(posture_error @ posture_error)
        W = np.vstack([frame_jacobian, self._posture_jacobian])
        H = W.T @ W
        c = -(np.concatenate([frame_error, posture_error]) @ W)
        H.flat[:: nv + 1] += IK_DAMPING + (0.0 + frame_mu + posture_mu)
        limit = self.limit
        h = np.hstack([limit.gain * (limit.upper - q)[limit.indices], limit.gain * (q - limit.lower)[limit.indices]])
        x, _, exitflag, _ = daqp.solve(H, c, self._G, h, self._lower_bounds, self._sense)
        return x if exitflag > 0 else None


@functools.lru_cache(maxsize=8)
def arm_ik(robot: Robot, side: str) -> ArmIK:
    """The (cached) IK solver of one arm. Not thread-safe: one per thread or process."""
    return ArmIK(robot, side)


# --------------------------------------------------------------------------------------------
# Scene queries: FK, collisions, fingertip distances


@dataclass(frozen=True)
class Contact:
    """A penetrating contact found by a collision query."""

    kind: str  # "robot-table", "robot-object", "robot-robot", "robot-environment"
    geom1: str
    geom2: str
    depth: float  # penetration, m (> 0)


@dataclass(frozen=True)
class FingertipDistance:
    """Signed distance (m, negative when penetrating) from a finger's distal pad to the object,
    with the nearest points on the finger and on the object (world frame)."""

    finger: str
    distance: float
    finger_point: np.ndarray
    object_point: np.ndarray


@dataclass(frozen=True)
class FingerChain:
    """One finger of one hand, resolved in the scene model.

    `couplings` are the model's tendon couplings inside the chain (the Shadow Hand's J0 follows
    J1: 0.00705·q_J0 = 0.00805·q_J1 within ±1 mm of tendon): (follower, leader, ratio) with
    q_follower = ratio · q_leader, as indices into `joints`.
    """

    side: str
    name: str
    joints: tuple[str, ...]
    qpos: np.ndarray
    dofs: np.ndarray
    limits: np.ndarray  # (n, 2)
    distal_geom: int
    distal_body: int
    couplings: tuple[tuple[int, int, float], ...]
    geoms: tuple[int, ...] = ()  # collision geoms of the chain's links
    torque_limits: np.ndarray | None = None  # of the independent joints (their servos' force range), N m

    @functools.cached_property
    def free(self) -> np.ndarray:
        """Indices of the joints that are not followers: the chain's independent DoF."""
        followers = {f for f, _, _ in self.couplings}
        return np.array([i for i in range(len(self.joints)) if i not in followers], dtype=int)

    def expand(self, free_values: np.ndarray) -> np.ndarray:
        """Joint values of the whole chain from the independent ones (followers set by coupling)."""
        q = np.zeros(len(self.joints))
        q[self.free] = free_values
        for follower, leader, ratio in self.couplings:
            q[follower] = ratio * q[leader]
        return np.minimum(np.maximum(q, self.limits[:, 0]), self.limits[:, 1])  # np.clip's values, without its dispatch

    @functools.cached_property
    def free_limit_array(self) -> np.ndarray:
        return self.free_limits()

    def fold_jacobian(self, jac: np.ndarray) -> np.ndarray:
        """A (3, n) Jacobian over all chain joints as (3, k) over the independent ones (followers folded in)."""
        folded = jac[:, self.free].copy()
        index = {int(i): k for k, i in enumerate(self.free)}
        for follower, leader, ratio in self.couplings:
            folded[:, index[leader]] += ratio * jac[:, follower]
        return folded

    def free_limits(self) -> np.ndarray:
        """Limits of the independent joints, narrowed so that their followers stay in range."""
        lim = self.limits.copy()
        for follower, leader, ratio in self.couplings:
            lo, hi = sorted((self.limits[follower, 0] / ratio, self.limits[follower, 1] / ratio))
            lim[leader] = [max(lim[leader, 0], lo), min(lim[leader, 1], hi)]
        return lim[self.free]


def _servo_torque_limit(m: mujoco.MjModel, joint: int) -> float:
    """The force range of the position servo driving `joint` (inf without one)."""
    servos = [a for a in range(m.nu) if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and m.actuator_trnid[a, 0] == joint]
    return float(m.actuator_forcerange[servos[0], 1]) if servos and m.actuator_forcelimited[servos[0]] else np.inf


@functools.lru_cache(maxsize=32)
def arm_servo_limits(scene: Scene, side: str) -> tuple[np.ndarray, np.ndarray]:
    """The dofs of one arm's IK joints (arm and wrist) and their servos' torque limits (N m)."""
    m = scene.model
    ids = [m.joint(n).id for n in scene.robot.ik_joints(side)]
    return np.array([m.jnt_dofadr[j] for j in ids]), np.array([_servo_torque_limit(m, j) for j in ids])


@functools.lru_cache(maxsize=32)
def finger_chains(scene: Scene, side: str) -> tuple[FingerChain, ...]:
    """The finger chains of one hand, with the tendon couplings the model declares (cached per scene)."""
    m = scene.model
    robot = scene.robot
    chains = []
    for finger in robot.finger_names():
        names = robot.finger_joints(side, finger)
        ids = [m.joint(n).id for n in names]
        couplings = []
        for t in range(m.ntendon):
            adr, num = m.tendon_adr[t], m.tendon_num[t]
            narrow = m.tendon_limited[t] and m.tendon_range[t, 1] - m.tendon_range[t, 0] < 0.01
            joints = [int(m.wrap_objid[adr + i]) for i in range(num)]
            if num == 2 and narrow and all(j in ids for j in joints):
                c0, c1 = m.wrap_prm[adr], m.wrap_prm[adr + 1]
                # c0 q_a + c1 q_b = 0  ->  the joint nearer the tip (later in the chain) follows.
                a, b = ids.index(joints[0]), ids.index(joints[1])
                follower, leader, ratio = (a, b, -c1 / c0) if a > b else (b, a, -c0 / c1)
                couplings.append((follower, leader, float(ratio)))
        geom = m.geom(robot.distal_geoms(side)[finger]).id
        bodies = {int(m.jnt_bodyid[j]) for j in ids}
        link_geoms = tuple(g for g in range(m.ngeom) if m.geom_bodyid[g] in bodies and (m.geom_contype[g] or m.geom_conaffinity[g]))
        followers = {f for f, _, _ in couplings}
        torques = []
        for i, joint in enumerate(ids):
            if i in followers:
                continue  # driven through its leader's servo
            torques.append(_servo_torque_limit(m, joint))
        chains.append(
            FingerChain(
                side=side, name=finger, joints=names,
                qpos=np.array([m.jnt_qposadr[j] for j in ids]), dofs=np.array([m.jnt_dofadr[j] for j in ids]),
                limits=m.jnt_range[ids].copy(), distal_geom=geom, distal_body=int(m.geom_bodyid[geom]),
                couplings=tuple(couplings), geoms=link_geoms, torque_limits=np.array(torques),
            )
        )
    return tuple(chains)


def set_hand(query: SceneQuery, chains: tuple[FingerChain, ...], values: Mapping[str, float]) -> None:
    """Put a hand's fingers at `values` (model joint names; missing joints 0), followers of
    coupled joints set from their leaders; run FK."""
    for chain in chains:
        q = np.array([values.get(j, 0.0) for j in chain.joints])
        query.set_qpos(chain.qpos, chain.expand(q[chain.free]), forward=False)
    query.forward()


class SceneQuery:
    """Kinematic queries on one scene, with its own `MjData` (one per thread or process)."""

    def __init__(self, scene: Scene):
        self.scene = scene
        self.model = scene.model
        self.data = scene.new_data()
        m = self.model
        robot = scene.robot
        self._palm = {side: m.body(robot.palm_body(side)).id for side in robot.sides}
        self._shoulder = {side: m.body(robot.shoulder_body(side)).id for side in robot.sides}
        self._tips = {side: {f: m.site(s).id for f, s in robot.fingertip_sites(side).items()} for side in robot.sides}
        self._distal = {side: {f: m.geom(g).id for f, g in robot.distal_geoms(side).items()} for side in robot.sides}
        self._ik_qpos = {
            side: np.array([m.jnt_qposadr[m.joint(n).id] for n in robot.ik_joints(side)]) for side in robot.sides
        }
        self._table_geoms = frozenset(g for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name == "table")
        self._table_solids = tuple(sorted(g for g in self._table_geoms if m.geom_contype[g] or m.geom_conaffinity[g]))
        self._body_geoms = frozenset(g for g in range(m.ngeom) if m.geom(g).name in ("torso", "head"))
        self._object_geoms = tuple(sorted(scene.object_geoms))
        self._object_geom_array = np.array(self._object_geoms, dtype=int)
        support = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, SUPPORT_GEOM)
        self._object_hull = support if support >= 0 and len(self._object_geoms) > 1 else None  # the parts' convex hull
        self._hand_geom_sets = {side: self._whole_hand_geoms(side) for side in robot.sides}
        self._fromto = np.zeros(6)

    # -- state
    def set_configuration(self, q: np.ndarray, object_qpos: np.ndarray | TablePose | None = None) -> None:
        """Set all robot joints (`scene.joint_names` order) and optionally the object's pose; run FK."""
        self.data.qpos[self.scene.qpos_index] = q
        if object_qpos is not None:
            self.set_object(object_qpos, forward=False)
        mujoco.mj_kinematics(self.model, self.data)

    def set_arm(self, side: str, q_ik: np.ndarray) -> None:
        """Set one arm's IK joints (arm + wrist, `ArmIK.joint_names` order); run FK."""
        self.data.qpos[self._ik_qpos[side]] = q_ik
        mujoco.mj_kinematics(self.model, self.data)

    def set_object(self, pose: np.ndarray | TablePose, forward: bool = True) -> None:
        if self.scene.object_qpos is None:
            raise ValueError("this scene has no object")
        qpos = self.scene.object_pose_qpos(pose) if isinstance(pose, TablePose) else np.asarray(pose, dtype=float)
        self.data.qpos[self.scene.object_qpos] = qpos
        if forward:
            mujoco.mj_kinematics(self.model, self.data)

    def forward(self) -> None:
        """Recompute forward kinematics after `set_qpos(..., forward=False)` calls."""
        mujoco.mj_kinematics(self.model, self.data)

    def set_joints(self, values: Mapping[str, float]) -> None:
        """Set joints by model name (as given: no coupling) and run FK."""
        names = list(values)
        index = np.array([self.model.jnt_qposadr[self.model.joint(n).id] for n in names], dtype=int)
        self.set_qpos(index, np.array([values[n] for n in names], dtype=float))

    def set_qpos(self, index: np.ndarray, values: np.ndarray, forward: bool = True) -> None:
        """Set chosen qpos entries (e.g. a finger chain's) and optionally run FK."""
        self.data.qpos[index] = values
        if forward:
            mujoco.mj_kinematics(self.model, self.data)

    def point_jacobian(self, body: int, point: np.ndarray, dofs: np.ndarray) -> np.ndarray:
        """(3, len(dofs)) translational Jacobian of a world point fixed to `body` (needs current FK)."""
        mujoco.mj_comPos(self.model, self.data)
        jacp = np.zeros((3, self.model.nv))
        mujoco.mj_jac(self.model, self.data, jacp, None, np.asarray(point, dtype=float), body)
        return jacp[:, dofs]

    def geom_distance(self, geom: int, max_distance: float = 0.5) -> tuple[float, np.ndarray, np.ndarray]:
        """Signed distance from a geom to the object (minimum over its convex parts), with the
        nearest points on the geom and on the object.

        Parts are visited nearest first by a bounding-sphere lower bound and skipped once the
        bound exceeds the best distance found (exact: the bound never overestimates). With
        several parts, the distance to their convex hull comes first: it is at most every
        part's, so at `max_distance` or beyond it none is nearer (a fingertip closing on a CD's
        16 parts: one query while it is still farther)."""
        best, best_fromto = max_distance, _NO_POINTS
        if self._object_hull is not None and mujoco.mj_geomDistance(self.model, self.data, geom, self._object_hull,
                                                                   max_distance, None) >= max_distance:
            return float(max_distance), best_fromto[:3], best_fromto[3:]
        parts = self._object_geom_array
        if len(parts) > 1:
            gap = np.linalg.norm(self.data.geom_xpos[parts] - self.data.geom_xpos[geom], axis=1)
            bounds = gap - self.model.geom_rbound[parts] - self.model.geom_rbound[geom]
            order = np.argsort(bounds)
            parts, bounds = parts[order], bounds[order]
        else:
            bounds = np.full(len(parts), -np.inf)
        for part, bound in zip(parts, bounds):
            if bound > best:
                break
            dist = mujoco.mj_geomDistance(self.model, self.data, geom, int(part), max_distance, self._fromto)
            if dist < best:
                best, best_fromto = dist, self._fromto.copy()
        return float(best), best_fromto[:3], best_fromto[3:]

    def table_penetration(self, geoms: Collection[int]) -> float:
        """Deepest penetration (m, ≥ 0) of the given geoms into the table's colliding geoms (its
        top; the legs collide with nothing). Distances are asked up to 1 mm only: a penetration
        is a negative distance, exact whatever that bound, and geoms farther are skipped sooner."""
        deepest = 0.0
        for geom in geoms:
            for table in self._table_solids:
                dist = mujoco.mj_geomDistance(self.model, self.data, geom, table, 1e-3, None)
                deepest = max(deepest, -dist)
        return deepest

    def configuration(self) -> np.ndarray:
        return self.data.qpos[self.scene.qpos_index].copy()

    # -- forward kinematics
    def palm_pose(self, side: str) -> Pose:
        body = self._palm[side]
        return Pose(self.data.xpos[body].copy(), self.data.xmat[body].reshape(3, 3).copy())

    def shoulder_position(self, side: str) -> np.ndarray:
        return self.data.xpos[self._shoulder[side]].copy()

    def fingertip_positions(self, side: str) -> dict[str, np.ndarray]:
        return {f: self.data.site_xpos[s].copy() for f, s in self._tips[side].items()}

    def hand_geoms(self, side: str, fingers: Collection[str] | None = None) -> frozenset[int]:
        """Geom ids of a hand (all of it, or only the distal pads of `fingers`)."""
        if fingers is not None:
            return frozenset(self._distal[side][f] for f in fingers)
        return self._hand_geom_sets[side]

    def _whole_hand_geoms(self, side: str) -> frozenset[int]:
        """Geom ids of the bodies below the palm's parent (`hand_geoms`, made once per side)."""
        palm_root = int(self.model.body_parentid[self._palm[side]])
        ids = set()
        for g, s in self.scene.robot_geom_side.items():
            b = self.model.geom_bodyid[g]
            while b not in (0, palm_root):
                b = self.model.body_parentid[b]
            if s == side and b == palm_root:
                ids.add(g)
        return frozenset(ids)

    # -- collisions
    def collisions(
        self, allow_object: Collection[int] = (), tolerance: float = 1e-4, first_only: bool = False, ignore: Collection[int] = (),
        object_tolerance: float | None = None, object_clearance: float = 0.0,
    ) -> list[Contact]:
        """Penetrations deeper than `tolerance` at the current state, excluding the object resting
        on the table, robot geoms in `allow_object` touching the object (intended contacts) and
        any contact of a geom in `ignore`. Robot–object penetrations may be given their own
        tolerance (`object_tolerance`: the object is what the hand holds, the table is not).
        With `object_clearance` > 0 (m), robot geoms outside `allow_object` nearer the object
        than that count as well (their `depth` is then minus the gap): MuJoCo reports those
        pairs while the object's geoms carry that margin, for this call only."""
        object_tolerance = tolerance if object_tolerance is None else object_tolerance
        d = self.data
        objects = self.scene.object_geoms
        self._collide(object_clearance)
        side_of = self.scene.robot_geom_side
        found: list[Contact] = []
        loosest = max(tolerance, object_tolerance)
        skip_from = max(-loosest, object_clearance)  # contacts at this distance or farther never count
        object_limit = object_clearance if object_clearance > 0.0 else -object_tolerance
        for i in range(d.ncon):
            contact = d.contact[i]
            if contact.dist >= skip_from:
                continue
            g1, g2 = int(contact.geom1), int(contact.geom2)
            if g1 in ignore or g2 in ignore:
                continue
            robot1 = g1 in side_of or g1 in self._body_geoms
            robot2 = g2 in side_of or g2 in self._body_geoms
            if not (robot1 or robot2):
                continue  # object–table
            other = g2 if robot1 else g1
            mine = g1 if robot1 else g2
            if robot1 and robot2:
                if self._same_hand(g1, g2) or contact.dist >= -tolerance:
                    # finger–finger contacts inside one hand: the hand model's own pairs keep its
                    # fingers apart in physics; they are not collisions for planning
                    continue
                kind = "robot-robot"
            elif other in objects:
                if mine in allow_object or contact.dist >= object_limit:
                    continue
                kind = "robot-object"
            elif contact.dist >= -tolerance:
                continue
            elif other in self._table_geoms:
                kind = "robot-table"
            else:
                kind = "robot-environment"
            found.append(Contact(kind, self._geom_label(g1), self._geom_label(g2), -float(contact.dist)))
            if first_only:
                break
        return found

    def _collide(self, object_margin: float = 0.0) -> None:
        """`mj_collision` at the current state; with `object_margin` > 0 (m) the object's geoms
        carry at least that margin for this call only, so that MuJoCo reports the pairs nearer
        than it too (their `dist` then positive)."""
        m, d = self.model, self.data
        if object_margin <= 0.0:
            mujoco.mj_collision(m, d)
            return
        ids = self._object_geom_array
        margins = m.geom_margin[ids].copy()
        m.geom_margin[ids] = np.maximum(margins, object_margin)
        try:
            mujoco.mj_collision(m, d)
        finally:
            m.geom_margin[ids] = margins

    def _same_hand(self, g1: int, g2: int) -> bool:
        side = self.scene.robot_geom_side.get(g1)
        if side is None or side != self.scene.robot_geom_side.get(g2):
            return False
        return g1 in self._hand_geom_sets[side] and g2 in self._hand_geom_sets[side]

    def _geom_label(self, geom: int) -> str:
        """A geom's name, or `body#index` for the unnamed geoms of the arm model."""
        name = self.model.geom(geom).name
        return name or f"{self.model.body(self.model.geom_bodyid[geom]).name}#{geom}"

    def in_collision(
        self, allow_object: Collection[int] = (), tolerance: float = 1e-4, ignore: Collection[int] = (), object_tolerance: float | None = None,
        object_clearance: float = 0.0,
    ) -> bool:
        return bool(self.collisions(allow_object, tolerance, first_only=True, ignore=ignore, object_tolerance=object_tolerance,
                                    object_clearance=object_clearance))

    # -- distances
    def hand_contacts(self, side: str, within: float = 2e-3) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
        """Where the hand of `side` (any of its geoms: pads, phalanges, palm) touches the object,
        nearer than `within`: (point, the object's inward surface normal there) per contact, world
        frame, from MuJoCo's narrow phase (`mj_collision`, with the object's geoms given that
        margin for this call only): its contact normal is well defined at zero or negative
        distance and on a thin object's edge, where nearest points lie a fraction of a
        millimetre apart."""
        self._collide(within)
        d = self.data
        hand, objects = self._hand_geom_sets[side], self.scene.object_geoms
        out = []
        for i in range(d.ncon):
            contact = d.contact[i]
            g1, g2 = int(contact.geom1), int(contact.geom2)
            if contact.dist > within:
                continue
            if g1 in hand and g2 in objects:
                out.append((contact.pos.copy(), contact.frame[:3].copy()))  # the frame's normal points from geom1 to geom2
            elif g2 in hand and g1 in objects:
                out.append((contact.pos.copy(), -contact.frame[:3]))
        return tuple(out)

    def fingertip_distances(self, side: str, max_distance: float = 0.5) -> tuple[FingertipDistance, ...]:
        """Signed distance from each finger's distal pad (its collision capsule) to the object:
        the minimum over the object's convex parts (mj_geomDistance; exact for convex parts,
        within GJK/EPA tolerance). Distances beyond `max_distance` are reported as it."""
        out = []
        for finger, geom in self._distal[side].items():
            dist, on_finger, on_object = self.geom_distance(geom, max_distance)
            out.append(FingertipDistance(finger, dist, on_finger, on_object))
        return tuple(out)
