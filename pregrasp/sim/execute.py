"""Open-loop execution of a plan in MuJoCo physics, recording what the object and the hand did.

A plan is a sequence of `Phase`s, each a `JointTrajectory` over any subset of the scene's
joints. Execution (`execute`):

1. the robot starts at `initial_q`, the object at `object_pose`; everything is commanded to
   stay put for `settle_s` so that the object comes to rest on the table (its *resting pose*);
2. each phase in turn: at every physics step the position servos' `ctrl` is the phase's
   trajectory, linearly interpolated at the step's end time; joints the phase does not name
   keep their last command. Actuators are mapped by their target joint; the fingers' coupled
   distal joints (Shadow Hand J0, driven by J1 through a tendon) have no actuator, so their
   values in a trajectory are ignored. Commands are clamped to the actuators' ranges;
3. a hold of `hold_s` with the last command (with `hold_until_still`, it ends early once the
   object has come to rest: `StillObject`);
4. optionally the disturbance test: from the state at the end of the hold, push the object
   with `factor` × its weight along ±x, ±y, ±z, one at a time, for `push_s`, then `relax_s`
   with no push. The state is **restored** before each push, so the six trials are
   independent of each other and of their order. A push stops early once the object has
   moved or turned past the judge's limits (`Disturbance.stop_move_m`, `stop_turn_rad`).

The object is a free body; nothing holds it but contacts. Every phase is recorded every
`record_dt` (10 ms) and at its end: the object's pose, the acting hand's palm pose, its
contacts with the object (pads touching, all contacts, total normal force). Execution is
deterministic: the same inputs give the same record (wall-clock fields aside).

Plans are checked before anything runs (`PlanError`): unknown joints, non-finite values and
jumps of a driven joint larger than `MAX_JUMP_RAD` within any `JUMP_WINDOW_S` (0.2 rad in
10 ms, i.e. 20 rad/s, about ten times the Panda's joint speed limits) inside a trajectory or
at the start of a phase.
"""

from __future__ import annotations

import copy
import difflib
import functools
import hashlib
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from pregrasp.errors import PlanError
from pregrasp.motion.trajectory import JointTrajectory
from pregrasp.sim.physics import PhysicsSettings, coupling_tendons, geom_groups, physics_model, settings_for
from pregrasp.world.scene import OBJECT_BODY, Scene, Table, TablePose, scene_with_sides

PHASE_KINDS = ("approach", "preshape", "close", "squeeze", "slide", "grasp", "lift", "move", "release", "retreat", "rest")
"""Kinds a plan's phase may have. The judge reads "slide" phases; lifting and holding it judges
from the object's height at the end of the plan and during the hold, whatever the kinds.
A "rest" phase ends early once the object is still (`StillObject`), at most its duration:
the closed loop waits in one after each slide before it reads where the object lies."""
REST_KIND = "rest"
RESERVED_KINDS = ("settle", "hold")
"""Kinds of the phases execution adds itself."""

MAX_JUMP_RAD = 0.2
JUMP_WINDOW_S = 0.01
"""A trajectory may not move a joint more than 0.2 rad within any 10 ms (nor jump 0.2 rad
between phases): faster commands make the servos saturate and hit like a hammer."""

Replanner = Callable[["PhaseRecord", mujoco.MjData, np.ndarray], "Sequence[Phase] | None"]
"""Closed-loop hook: called after each phase with its record, the live `MjData` (it may read
the object's actual pose; a test may nudge the object and call `mj_forward`) and the robot's
current command (all scene joints, a copy); returns phases that replace the rest of the plan,
or None to go on with it."""

Stop = Callable[["PhaseRecord", np.ndarray], bool]
"""Called after each phase with its record and the object's resting pose (7,); True ends the
execution there: no more phases, no hold, no pushes (e.g. a lift that left the object on the
table has failed, whatever a hold would do)."""

Watch = Callable[[str, np.ndarray, np.ndarray], bool]
"""Called at every recorded sample with the phase name, the object's pose (7,) and the acting
palm's (7,); True ends the execution at that sample, as `Stop` does after a phase (e.g. a lift
in which the object has fallen too far behind the palm to end high enough)."""

@dataclass
class StillObject:
    """A `Watch` for a hold that only waits for the object to come to rest (e.g. where a slide
    leaves it): True once, over the last `window_s`, the object's centre moved less than
    `move_m` and its frame turned less than `turn_rad` (defaults: below 1 mm/s and 1°/s over
    0.2 s, so it drifts less than 2 mm in the 2 s of a full hold). Stateful: one per execution."""

    window_s: float = 0.2
    move_m: float = 2e-4
    turn_rad: float = math.radians(0.2)
    _poses: list[np.ndarray] = field(default_factory=list)

    def __call__(self, name: str, obj: np.ndarray, palm: np.ndarray) -> bool:
        self._poses.append(np.array(obj, dtype=float))
        n = round(self.window_s / RECORD_DT)
        if len(self._poses) <= n:
            return False
        old, new = self._poses[-1 - n], self._poses[-1]
        return float(np.linalg.norm(new[:3] - old[:3])) < self.move_m and _rotation_angle(old[3:], new[3:]) < self.turn_rad


Observer = Callable[[str, mujoco.MjData], None]
"""Called with the phase name and the live `MjData` at every recorded sample (e.g. to film it);
it must not change the data."""

RECORD_DT = 0.01
"""Recording period (s) of the subsampled trajectories: 10 ms resolves a 0.1 m/s slide to 1 mm."""

CONTACT_FORCE_MIN = 1e-3
"""Normal force (N) above which a contact counts as touching (margin-only contacts push 0 N)."""


# --------------------------------------------------------------------------------------------
# Plan input


@dataclass(frozen=True)
class Phase:
    """One phase of a plan: a named, typed joint trajectory for (usually) one hand and arm.

    `side` is the acting hand whose palm and contacts are recorded; None infers it from the
    joint names (the side with most named joints; "right" if none is named or on a tie)."""

    name: str
    kind: str
    trajectory: JointTrajectory
    side: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise PlanError("Phase.name must be a non-empty string")
        if self.kind not in PHASE_KINDS:
            raise PlanError(f"phase '{self.name}': kind '{self.kind}' is not one of {', '.join(PHASE_KINDS)}")
        if not isinstance(self.trajectory, JointTrajectory):
            raise PlanError(f"phase '{self.name}': trajectory must be a JointTrajectory")

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "kind": self.kind, "side": self.side, "trajectory": self.trajectory.to_dict()}

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> Phase:
        """Read `to_dict` output (e.g. from a plan file); bad fields raise `PlanError`."""
        if not isinstance(data, Mapping):
            raise PlanError("a phase must be a mapping with name, kind and trajectory")
        for key in ("name", "kind", "trajectory"):
            if key not in data:
                raise PlanError(f"phase: field '{key}' is missing")
        unknown = sorted(set(data) - {"name", "kind", "trajectory", "side"})
        if unknown:
            raise PlanError(f"phase '{data.get('name')}': '{unknown[0]}' is not a known field (known: name, kind, side, trajectory)")
        try:
            trajectory = JointTrajectory.from_dict(data["trajectory"])
        except ValueError as error:
            raise PlanError(f"phase '{data.get('name')}': {error}") from None
        return Phase(name=data["name"], kind=data["kind"], trajectory=trajectory, side=data.get("side"))


def actuated_joints(scene: Scene) -> frozenset[str]:
    """Joints driven by a servo (the others, e.g. tendon-coupled finger joints, are not commanded)."""
    m = scene.model
    return frozenset(
        m.joint(int(m.actuator_trnid[a, 0])).name for a in range(m.nu) if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
    )


@dataclass(frozen=True)
class TendonPlay:
    """A joint without a servo coupled to one with a servo by a tendon with play (the Shadow
    Hand's J0 follows J1: −1 mm ≤ 0.00705 q_J0 − 0.00805 q_J1 ≤ 1 mm, ±0.14 rad of J0):
    low ≤ c_follower q_follower + c_leader q_leader ≤ high; joints as indices into
    `scene.joint_names`."""

    follower: int
    leader: int
    c_follower: float
    c_leader: float
    low: float
    high: float

    def dragged(self, q_follower: float, q_leader: float) -> float:
        """Where the follower is once the leader is at `q_leader`: where it was, unless the play
        has run out, which drags it to the play's end."""
        a = (self.low - self.c_leader * q_leader) / self.c_follower
        b = (self.high - self.c_leader * q_leader) / self.c_follower
        return min(max(q_follower, min(a, b)), max(a, b))


@functools.lru_cache(maxsize=32)
def tendon_plays(scene: Scene) -> tuple[TendonPlay, ...]:
    """The scene's two-joint coupling tendons with play (`coupling_tendons`) whose one joint has a
    servo and whose other has none."""
    m = scene.model
    index = {name: i for i, name in enumerate(scene.joint_names)}
    driven = actuated_joints(scene)
    out = []
    for t in coupling_tendons(m):
        adr = int(m.tendon_adr[t])
        (ja, ca), (jb, cb) = [(m.joint(int(m.wrap_objid[adr + i])).name, float(m.wrap_prm[adr + i])) for i in (0, 1)]
        if ja in driven:
            (ja, ca), (jb, cb) = (jb, cb), (ja, ca)
        if ja in driven or jb not in driven or ja not in index or jb not in index:
            continue
        out.append(TendonPlay(index[ja], index[jb], ca, cb, float(m.tendon_range[t, 0]), float(m.tendon_range[t, 1])))
    return tuple(out)


def commanded_state(scene: Scene, q: np.ndarray, trajectories: Sequence[JointTrajectory]) -> np.ndarray:
    """The robot's joint positions (`scene.joint_names` order) once `trajectories` have been
    commanded in turn from positions `q` and the servos have arrived: every joint at its last
    value, except the followers of tendons with play (`tendon_plays`), which execution never
    commands: each stays where it was until the play runs out and its leader drags it along
    (`TendonPlay.dragged` at every sample; exact for the piecewise-linear commands between them).

    The planner's physics checks start here instead of simulating the free motions before
    them. Approximation: neither gravity nor the arm's accelerations move a follower within
    its play (a CD's slide, Table 2 pose 9: these J0 values within 4 mrad of the simulated
    ones after the 7 s approach; the followers at their nominal coupled values instead were
    43–47 mrad off, and the slide then left the CD 5.5 mm and 3.2° from where execution left it)."""
    out = np.array(q, dtype=float, copy=True)
    index = {name: i for i, name in enumerate(scene.joint_names)}
    plays = tendon_plays(scene)
    followers = {p.follower for p in plays}
    for traj in trajectories:
        cols = np.array([index[n] for n in traj.joint_names], dtype=int)
        keep = np.array([c not in followers for c in cols], dtype=bool)
        positions = np.asarray(traj.positions, dtype=float)
        column = {int(c): k for k, c in enumerate(cols) if keep[k]}  # commanded joint -> its column
        for p in plays:
            if p.leader in column:
                qf = float(out[p.follower])
                for ql in positions[:, column[p.leader]]:
                    qf = p.dragged(qf, float(ql))
                out[p.follower] = qf
        out[cols[keep]] = positions[-1, keep]
    return out


def max_window_change(trajectory: JointTrajectory, window: float = JUMP_WINDOW_S,
                      columns: Sequence[int] | None = None) -> tuple[float, int, float]:
    """Largest change of any joint (of `columns`, default all) over any `window` seconds of a
    piecewise-linear trajectory: (change in rad, joint index, time it starts). Exact: the
    extremes of q(t + w) − q(t) lie where t or t + w is a sample time."""
    times = trajectory.times
    cols = np.arange(len(trajectory.joint_names)) if columns is None else np.asarray(columns, dtype=int)
    if trajectory.n_samples < 2 or cols.size == 0:
        return 0.0, 0, float(times[0])
    t0, t1 = float(times[0]), float(times[-1])
    if t1 - t0 <= window:
        starts = np.array([t0])
        change = np.abs(trajectory.positions[-1] - trajectory.positions[0])[None, cols]
    else:
        starts = np.unique(np.clip(np.concatenate([times, times - window]), t0, t1 - window))
        change = np.abs(trajectory.at(starts + window) - trajectory.at(starts))[:, cols]
    row, col = np.unravel_index(int(np.argmax(change)), change.shape)
    return float(change[row, col]), int(cols[col]), float(starts[row])


@dataclass(frozen=True)
class _Compiled:
    """A validated phase, ready to run: command columns and the acting side."""

    phase: Phase
    columns: np.ndarray  # indices into scene.joint_names
    side: str


def _side_of(scene: Scene, phase: Phase) -> str:
    sides = scene.robot.sides
    if phase.side is not None:
        if phase.side not in sides:
            raise PlanError(f"phase '{phase.name}': side '{phase.side}' is not one of {', '.join(sides)}")
        return phase.side
    counts = {s: sum(n.startswith(f"{s}/") for n in phase.trajectory.joint_names) for s in sides}
    best = max(counts.values())
    if best == 0:
        return "right" if "right" in sides else sides[0]
    winners = [s for s in sides if counts[s] == best]
    return "right" if "right" in winners else winners[0]


def validate_plan(scene: Scene, phases: Sequence[Phase], initial_q: np.ndarray) -> tuple[_Compiled, ...]:
    """Check a plan against a scene before anything runs; raise `PlanError` naming the problem."""
    if isinstance(phases, Phase) or not isinstance(phases, Sequence) or not phases:
        raise PlanError("a plan needs a non-empty list of phases")
    n = len(scene.joint_names)
    q0 = np.asarray(initial_q, dtype=float)
    if q0.shape != (n,):
        raise PlanError(f"initial_q must have one value per scene joint ({n}), not shape {q0.shape}")
    if not np.all(np.isfinite(q0)):
        bad = int(np.argmin(np.isfinite(q0)))
        raise PlanError(f"initial_q: joint '{scene.joint_names[bad]}' is {q0[bad]}")
    index = {name: i for i, name in enumerate(scene.joint_names)}
    driven = actuated_joints(scene)
    command = q0.copy()
    compiled = []
    for k, phase in enumerate(phases):
        if not isinstance(phase, Phase):
            raise PlanError(f"plan item {k} is not a Phase")
        traj = phase.trajectory
        for name in traj.joint_names:
            if name not in index:
                near = difflib.get_close_matches(name, scene.joint_names, n=1)
                hint = f"; did you mean '{near[0]}'?" if near else ""
                raise PlanError(f"phase '{phase.name}': joint '{name}' is not in the scene{hint}")
        positions = np.asarray(traj.positions, dtype=float)
        if not np.all(np.isfinite(positions)) or not np.all(np.isfinite(traj.times)):
            row, col = np.argwhere(~np.isfinite(positions))[0] if not np.all(np.isfinite(positions)) else (0, 0)
            raise PlanError(f"phase '{phase.name}': joint '{traj.joint_names[col]}' is not finite at sample {row}")
        cols = [k for k, name in enumerate(traj.joint_names) if name in driven]
        change, col, at = max_window_change(traj, columns=cols)
        if change > MAX_JUMP_RAD + 1e-12:
            raise PlanError(
                f"phase '{phase.name}': joint '{traj.joint_names[col]}' moves {change:.3g} rad within "
                f"{JUMP_WINDOW_S * 1e3:.0f} ms at t = {at:.3f} s (limit {MAX_JUMP_RAD} rad); retime the trajectory"
            )
        columns = np.array([index[name] for name in traj.joint_names], dtype=int)
        gap = np.where([name in driven for name in traj.joint_names], np.abs(positions[0] - command[columns]), 0.0)
        j = int(np.argmax(gap))
        if gap[j] > MAX_JUMP_RAD + 1e-12:
            raise PlanError(
                f"phase '{phase.name}': joint '{traj.joint_names[j]}' starts {gap[j]:.3g} rad away from its "
                f"previous command (limit {MAX_JUMP_RAD} rad); start each phase where the last one ended"
            )
        command[columns] = positions[-1]
        compiled.append(_Compiled(phase=phase, columns=columns, side=_side_of(scene, phase)))
    return tuple(compiled)


# --------------------------------------------------------------------------------------------
# Records


def _frozen(array: Any, dtype: type = float) -> np.ndarray:
    out = np.array(array, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class PhaseRecord:
    """What happened during one phase, sampled every `RECORD_DT` and at the phase's end.

    Poses are (x, y, z, qw, qx, qy, qz) rows in the world frame: the object's frame (its
    bounding-box centre) and the acting hand's palm body. Contacts are between the acting hand
    and the object: `pad_contacts` counts the distal pads pushing on it, `hand_contacts` all
    its touching contacts, `normal_force` their summed normal force (N, `mj_contactForce`).
    """

    name: str
    kind: str
    side: str
    t_start: float  # simulated time, s
    t_end: float
    wall_s: float
    times: np.ndarray
    object_pose: np.ndarray  # (k, 7)
    palm_pose: np.ndarray  # (k, 7)
    pad_contacts: np.ndarray  # (k,) int
    hand_contacts: np.ndarray  # (k,) int
    normal_force: np.ndarray  # (k,)

    @property
    def object_final(self) -> np.ndarray:
        return self.object_pose[-1].copy()

    @property
    def palm_final(self) -> np.ndarray:
        return self.palm_pose[-1].copy()

    @property
    def sim_s(self) -> float:
        return self.t_end - self.t_start


@dataclass(frozen=True)
class DisturbanceTrial:
    """One push of the held object: `force_n` along `direction` for `push_s`, then `relax_s` free.

    Displacements are of the object's centre of mass from where it was when the push began;
    rotations are the angle of its rotation since then (rad); `max_*` over push and relax."""

    direction: str  # "+x", "-x", "+y", "-y", "+z", "-z"
    force_n: float
    push_s: float
    relax_s: float
    max_displacement_m: float
    max_rotation_rad: float
    final_displacement_m: float
    final_rotation_rad: float
    final_hand_contacts: int
    stopped: bool = False  # ended early: the object had moved or turned past `Disturbance.stop_*`


@dataclass(frozen=True, eq=False)
class ExecutionRecord:
    """The outcome of executing a plan (`execute`)."""

    settle: PhaseRecord
    phases: tuple[PhaseRecord, ...]
    hold: PhaseRecord
    disturbances: tuple[DisturbanceTrial, ...]
    disturbance_skipped: str | None  # why no pushes were made (None: they were, or not asked)
    rest_pose: np.ndarray  # (7,) object pose after settling
    object_mass: float
    object_extents: np.ndarray  # (3,)
    table: Table
    settings: PhysicsSettings
    sim_s: float
    wall_s: float
    wall_s_disturbance: float
    stopped_after: str | None = None  # the phase after which `stop` ended the execution (no hold)

    @property
    def final_pose(self) -> np.ndarray:
        """The object's pose at the end of the hold."""
        return self.hold.object_final

    def phases_of_kind(self, kind: str) -> tuple[PhaseRecord, ...]:
        return tuple(p for p in self.phases if p.kind == kind)


# --------------------------------------------------------------------------------------------
# Execution


@dataclass(frozen=True)
class Disturbance:
    """The push test (DESIGN.md, after recent dexterous-grasp benchmarks)."""

    factor: float = 10.0  # × the object's weight
    push_s: float = 0.5
    relax_s: float = 0.2
    min_clearance_m: float = 0.02  # pushes are made only if the object is this far above its rest height
    stop_move_m: float = 0.05
    stop_turn_rad: float = math.radians(15.0)
    """A push stops once the object has moved `stop_move_m` or turned `stop_turn_rad` from where
    it began (the judge's limits, `pregrasp.sim.judge`): the grasp has lost it, and what follows
    (it is usually thrown metres away) cannot undo that. The trial is marked `stopped`."""


DIRECTIONS: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("+x", (1.0, 0.0, 0.0)), ("-x", (-1.0, 0.0, 0.0)),
    ("+y", (0.0, 1.0, 0.0)), ("-y", (0.0, -1.0, 0.0)),
    ("+z", (0.0, 0.0, 1.0)), ("-z", (0.0, 0.0, -1.0)),
)


@dataclass
class _Runner:
    """Steps one `MjData` and samples it; all MuJoCo state of an execution lives here."""

    scene: Scene
    model: mujoco.MjModel
    data: mujoco.MjData
    actuator_columns: np.ndarray  # per actuator: index into scene.joint_names
    command: np.ndarray  # per scene joint
    record_every: int
    object_body: int
    object_qpos: slice
    palm_body: dict[str, int]
    hand_mask: dict[str, np.ndarray]  # per side: bool over geoms
    pad_mask: dict[str, np.ndarray]
    object_mask: np.ndarray
    table_geoms: frozenset[int]
    observer: Observer | None = None
    watched: bool = False  # a `Watch` ended the last phase run early
    view_scene: Scene | None = None  # the scene executed, when `model` lacks an idle arm of it
    _view: mujoco.MjData | None = None
    _to_view: tuple[np.ndarray, ...] = ()  # `_joint_map(model, view_scene.model)`, made at the first view
    _force: np.ndarray = field(default_factory=lambda: np.zeros(6))

    def view(self) -> mujoco.MjData:
        """The state as an `MjData` of the scene's own model (what observers and re-planners
        see): `data` itself, or, when an idle arm was left out of the physics, a copy in the
        scene's layout with that arm at its command (positions and velocities copied, then
        `mj_kinematics`)."""
        if self.view_scene is None:
            return self.data
        if self._view is None:
            self._view = mujoco.MjData(self.view_scene.model)
            self._view.qpos[self.view_scene.qpos_index] = self.command
            self._to_view = _joint_map(self.model, self.view_scene.model)
        _copy_state(self.data, self._view, self._to_view)
        mujoco.mj_kinematics(self.view_scene.model, self._view)
        return self._view

    def absorb(self, view: mujoco.MjData) -> None:
        """Take back into `data` what a re-planner changed in `view()` (a test nudges the object)."""
        if view is self.data:
            return
        q_dst, q_src, v_dst, v_src = self._to_view
        if not (np.array_equal(view.qpos[q_dst], self.data.qpos[q_src]) and np.array_equal(view.qvel[v_dst], self.data.qvel[v_src])):
            self.data.qpos[q_src], self.data.qvel[v_src] = view.qpos[q_dst], view.qvel[v_dst]
            mujoco.mj_forward(self.model, self.data)

    def apply_command(self) -> None:
        self.data.ctrl[:] = self.command[self.actuator_columns]

    def contacts(self, side: str) -> tuple[int, int, float]:
        """(pads touching, hand contacts touching, total normal force) between `side` and the object."""
        d = self.data
        if d.ncon == 0:
            return 0, 0, 0.0
        geoms = d.contact.geom[: d.ncon]
        hand, pad, obj = self.hand_mask[side], self.pad_mask[side], self.object_mask
        g1, g2 = geoms[:, 0], geoms[:, 1]
        mask = (hand[g1] & obj[g2]) | (obj[g1] & hand[g2])
        pads: set[int] = set()
        touching = 0
        total = 0.0
        for i in np.nonzero(mask)[0]:
            mujoco.mj_contactForce(self.model, d, int(i), self._force)
            normal = float(self._force[0])
            if normal <= CONTACT_FORCE_MIN:
                continue
            touching += 1
            total += normal
            for g in (int(g1[i]), int(g2[i])):
                if pad[g]:
                    pads.add(g)
        return len(pads), touching, total

    def object_on_table(self) -> bool:
        d = self.data
        geoms = d.contact.geom[: d.ncon]
        for g1, g2 in geoms:
            if (self.object_mask[g1] and g2 in self.table_geoms) or (self.object_mask[g2] and g1 in self.table_geoms):
                return True
        return False

    def sample(self, side: str) -> tuple[float, np.ndarray, np.ndarray, int, int, float]:
        """The recorded quantities at the current state: the object's pose (its qpos) and the palm's
        (`mj_kinematics` of the current qpos) at the current instant; the contacts and their
        forces are those `mj_step` solved at the start of its last step, one time step earlier (a full
        `mj_forward` here cost a tenth of the stepping; none of it changes the state)."""
        d = self.data
        mujoco.mj_kinematics(self.model, d)
        palm = self.palm_body[side]
        obj = d.qpos[self.object_qpos].copy()
        palm_pose = np.concatenate([d.xpos[palm], d.xquat[palm]])
        pads, touching, force = self.contacts(side)
        return float(d.time), obj, palm_pose, pads, touching, force

    def run(self, name: str, kind: str, side: str, steps: int,
            targets: np.ndarray | None = None, columns: np.ndarray | None = None, watch: Watch | None = None) -> PhaseRecord:
        """Step `steps` times; before step k set the command of `columns` to `targets[k]`.
        Without targets the command is constant and MuJoCo steps a whole recording period at a
        time (`mj_step` with nstep): no Python runs between those steps. Stops early at the
        first sample for which `watch` returns True (the record ends there, `watched` set)."""
        wall = time.perf_counter()
        t_start = float(self.data.time)
        rows = [self.sample(side)]
        m, d = self.model, self.data
        ctrl = None
        if targets is not None and steps:
            command = np.repeat(self.command[None, :], steps, axis=0)
            command[:, columns] = targets[:steps]
            ctrl = command[:, self.actuator_columns]  # the servos' command at every step
            self.command[columns] = targets[steps - 1]
        k = 0
        while k < steps:
            n = min(self.record_every - k % self.record_every, steps - k)  # steps to the next sample
            if ctrl is None:
                mujoco.mj_step(m, d, n)
            else:
                for row in ctrl[k:k + n]:
                    d.ctrl[:] = row
                    mujoco.mj_step(m, d)
            k += n
            rows.append(self.sample(side))
            if self.observer is not None:
                self.observer(name, self.view())
            if watch is not None and watch(name, rows[-1][1], rows[-1][2]):
                self.watched = True
                break
        times, objs, palms, pads, touching, forces = zip(*rows)
        return PhaseRecord(
            name=name, kind=kind, side=side, t_start=t_start, t_end=float(self.data.time),
            wall_s=time.perf_counter() - wall,
            times=_frozen(times), object_pose=_frozen(objs), palm_pose=_frozen(palms),
            pad_contacts=_frozen(pads, int), hand_contacts=_frozen(touching, int), normal_force=_frozen(forces),
        )


def _make_runner(scene: Scene, physics: Scene, model: mujoco.MjModel, initial_q: np.ndarray, object_qpos: np.ndarray,
                 observer: Observer | None) -> _Runner:
    """A runner stepping `model`, the physics model of `physics`: `scene` itself, or `scene`
    without the arms the plan never moves (`idle_sides`, `scene_with_sides`). Commands stay
    vectors over `scene.joint_names`; the joints `physics` lacks are never commanded."""
    m = model
    index = {name: i for i, name in enumerate(scene.joint_names)}
    columns = []
    for a in range(m.nu):
        if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            raise PlanError(f"actuator '{m.actuator(a).name}' does not drive a joint; execution supports joint servos only")
        joint = m.joint(int(m.actuator_trnid[a, 0])).name
        columns.append(index[joint])
    data = mujoco.MjData(m)
    data.qpos[physics.qpos_index] = initial_q[[index[name] for name in physics.joint_names]]
    data.qpos[physics.object_qpos] = object_qpos
    mujoco.mj_forward(m, data)
    groups = geom_groups(physics)
    hand_mask, pad_mask = {}, {}
    for side in physics.robot.sides:
        hand_mask[side] = np.zeros(m.ngeom, dtype=bool)
        hand_mask[side][list(groups.hand[side])] = True
        pad_mask[side] = np.zeros(m.ngeom, dtype=bool)
        pad_mask[side][list(groups.pads[side].values())] = True
    object_mask = np.zeros(m.ngeom, dtype=bool)
    object_mask[list(groups.object)] = True
    runner = _Runner(
        scene=physics, model=m, data=data, actuator_columns=np.array(columns, dtype=int),
        command=np.array(initial_q, dtype=float), record_every=max(1, round(RECORD_DT / m.opt.timestep)),
        object_body=m.body(OBJECT_BODY).id, object_qpos=physics.object_qpos,
        palm_body={s: m.body(physics.robot.palm_body(s)).id for s in physics.robot.sides},
        hand_mask=hand_mask, pad_mask=pad_mask, object_mask=object_mask, table_geoms=frozenset(groups.table),
        observer=observer,
    )
    if physics is not scene:
        runner.view_scene = scene
    runner.apply_command()
    return runner


class StateCache:
    """The simulation states of earlier executions after their settle and after each phase, so
    that a later execution that begins the same way resumes there instead of simulating it again
    (the planner plays a slide, then the same slide aimed elsewhere: the same approach and press
    first). MuJoCo is deterministic: the state after the settle and phases 1..k depends only on
    the model, the start (robot, object, settle time) and those phases, which the key digests; a
    resumed execution's record is the same bit for bit. Holds the `size` latest states
    (an `MjData` copy is ~0.7 MB)."""

    def __init__(self, size: int = 32):
        self.size = size
        self.hits = 0
        self._states: dict[bytes, tuple[mujoco.MjModel, mujoco.MjData, np.ndarray, tuple[PhaseRecord, ...]]] = {}

    def clear(self) -> None:
        self._states.clear()
        self.hits = 0

    def get(self, key: bytes, model: mujoco.MjModel):
        hit = self._states.get(key)
        return hit if hit is not None and hit[0] is model else None

    def put(self, key: bytes, model: mujoco.MjModel, runner: _Runner, records: Sequence[PhaseRecord]) -> None:
        """Keep a copy of the runner's state under `key`; once full, the oldest state's `MjData`
        is written over (`mj_copyData`, ~0.1 ms) rather than a new one made (~1.3 ms)."""
        state = None
        if len(self._states) >= self.size:
            old_model, state, _, _ = self._states.pop(next(iter(self._states)))
            if old_model is model:
                mujoco.mj_copyData(state, model, runner.data)
            else:
                state = None
        self._states[key] = (model, copy.copy(runner.data) if state is None else state, runner.command.copy(), tuple(records))


def _state_keys(initial_q: np.ndarray, object_qpos: np.ndarray, settle_s: float, compiled: Sequence[_Compiled]) -> list[bytes]:
    """Digests of the start and of each prefix of the phases: key k names the state after the
    settle and the first k phases."""
    h = hashlib.sha256()
    h.update(np.asarray(initial_q, dtype=float).tobytes())
    h.update(np.asarray(object_qpos, dtype=float).tobytes())
    h.update(repr(float(settle_s)).encode())
    keys = [h.digest()]
    for c in compiled:
        t = c.phase.trajectory
        h.update(repr((c.phase.name, c.phase.kind, c.side, tuple(t.joint_names))).encode())
        h.update(np.asarray(t.times, dtype=float).tobytes())
        h.update(np.asarray(t.positions, dtype=float).tobytes())
        keys.append(h.digest())
    return keys


def _rotation_angle(q0: np.ndarray, q1: np.ndarray) -> float:
    """Angle (rad) of the rotation taking unit quaternion q0 to q1."""
    dot = abs(float(np.dot(q0, q1)))
    return 2.0 * math.acos(min(1.0, dot))


def _push(runner: _Runner, snapshot: mujoco.MjData, label: str, direction: np.ndarray, force: float,
          spec: Disturbance, side: str) -> DisturbanceTrial:
    runner.data = copy.copy(snapshot)
    d, m = runner.data, runner.model
    body = runner.object_body
    p0, q0 = d.xipos[body].copy(), d.xquat[body].copy()
    push_steps = round(spec.push_s / m.opt.timestep)
    relax_steps = round(spec.relax_s / m.opt.timestep)
    max_disp = max_rot = 0.0
    every = runner.record_every
    stopped = False
    k = 0
    while k < push_steps + relax_steps and not stopped:  # a recording period at a time, or up to the push's end
        n = min(every - k % every, push_steps - k) if k < push_steps else min(every - k % every, push_steps + relax_steps - k)
        d.xfrc_applied[body, :3] = force * direction if k < push_steps else 0.0
        mujoco.mj_step(m, d, n)
        k += n
        if k % every == 0:
            max_disp = max(max_disp, float(np.linalg.norm(d.xipos[body] - p0)))
            max_rot = max(max_rot, _rotation_angle(q0, d.xquat[body]))
            stopped = max_disp >= spec.stop_move_m or max_rot >= spec.stop_turn_rad
    d.xfrc_applied[body, :3] = 0.0
    mujoco.mj_forward(m, d)  # poses and contacts of the final state (during the push: 1 step old)
    final_disp = float(np.linalg.norm(d.xipos[body] - p0))
    final_rot = _rotation_angle(q0, d.xquat[body])
    _, touching, _ = runner.contacts(side)
    return DisturbanceTrial(
        direction=label, force_n=force, push_s=spec.push_s, relax_s=spec.relax_s,
        max_displacement_m=max(max_disp, final_disp), max_rotation_rad=max(max_rot, final_rot),
        final_displacement_m=final_disp, final_rotation_rad=final_rot, final_hand_contacts=touching, stopped=stopped,
    )


def _joint_map(src: mujoco.MjModel, dst: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(qpos in dst, qpos in src, dofs in dst, dofs in src) of the joints both models have, by name."""
    widths = {int(mujoco.mjtJoint.mjJNT_FREE): (7, 6), int(mujoco.mjtJoint.mjJNT_BALL): (4, 3)}
    q_dst, q_src, v_dst, v_src = [], [], [], []
    for j in range(dst.njnt):
        k = mujoco.mj_name2id(src, mujoco.mjtObj.mjOBJ_JOINT, dst.joint(j).name)
        if k < 0:
            continue
        nq, nv = widths.get(int(dst.jnt_type[j]), (1, 1))
        q_dst += range(dst.jnt_qposadr[j], dst.jnt_qposadr[j] + nq)
        q_src += range(src.jnt_qposadr[k], src.jnt_qposadr[k] + nq)
        v_dst += range(dst.jnt_dofadr[j], dst.jnt_dofadr[j] + nv)
        v_src += range(src.jnt_dofadr[k], src.jnt_dofadr[k] + nv)
    return tuple(np.array(a, dtype=int) for a in (q_dst, q_src, v_dst, v_src))


def _copy_state(src: mujoco.MjData, dst: mujoco.MjData, joint_map: tuple[np.ndarray, ...]) -> None:
    """Time, and the positions, velocities and solver warm start of the joints in `joint_map`
    (`_joint_map(src's model, dst's model)`), from `src` into `dst`."""
    q_dst, q_src, v_dst, v_src = joint_map
    dst.time = src.time
    dst.qpos[q_dst], dst.qvel[v_dst], dst.qacc_warmstart[v_dst] = src.qpos[q_src], src.qvel[v_src], src.qacc_warmstart[v_src]


def _with_all_arms(runner: _Runner, scene: Scene, settings: PhysicsSettings) -> _Runner:
    """A runner on the scene's full physics model that goes on from `runner`'s state: every
    joint of the smaller model keeps its position, velocity and solver warm start, the arm
    that was left out stands at its command, at rest (as its servos held it)."""
    model = physics_model(scene, settings)
    full = _make_runner(scene, scene, model, runner.command.copy(), runner.data.qpos[runner.object_qpos].copy(), runner.observer)
    _copy_state(runner.data, full.data, _joint_map(runner.model, model))
    mujoco.mj_forward(model, full.data)
    return full


def idle_sides(scene: Scene, compiled: Sequence[_Compiled], initial_q: np.ndarray) -> tuple[str, ...]:
    """The robot's sides that no phase acts with and whose driven joints every phase keeps at
    `initial_q`: their arm and hand stand still throughout the plan."""
    driven = actuated_joints(scene)
    acting = {c.side for c in compiled}
    idle = []
    for side in scene.robot.sides:
        if side in acting:
            continue
        joints = driven & {*scene.robot.arm_joints(side), *scene.robot.hand_joints(side)}
        still = True
        for c in compiled:
            cols = [k for k, name in enumerate(c.phase.trajectory.joint_names) if name in joints]
            if cols and np.any(np.asarray(c.phase.trajectory.positions)[:, cols] != initial_q[c.columns[cols]]):
                still = False
                break
        if still:
            idle.append(side)
    return tuple(idle)


def execute(
    scene: Scene,
    phases: Sequence[Phase],
    initial_q: np.ndarray,
    object_pose: TablePose | np.ndarray,
    *,
    settle_s: float = 0.3,
    hold_s: float = 2.0,
    disturbance: Disturbance | None = Disturbance(),
    settings: PhysicsSettings | None = None,
    observer: Observer | None = None,
    replan: Replanner | None = None,
    stop: Stop | None = None,
    watch: Watch | None = None,
    cache: StateCache | None = None,
    hold_until_still: bool = False,
    drop_idle_arms: bool = True,
) -> ExecutionRecord:
    """Execute `phases` open-loop from `initial_q` (all scene joints, `scene.joint_names` order)
    with the object at `object_pose`, in physics with `settings` (by default `settings_for(scene)`:
    the step and contacts the object's thickness needs); see the module docstring. `disturbance=None` skips the
    push test; `observer` sees every recorded sample (not the pushes); `replan` may replace the
    rest of the plan after any phase (closed loop; its phases are validated the same way from
    the current command); `stop` may end the execution after any phase (`Stop`), `watch` at
    any recorded sample (`Watch`); `hold_until_still` ends the hold once the object is at rest
    (`StillObject`; not with a disturbance test, which starts from the end of the hold); `cache`
    resumes from the state after the longest prefix of settle and phases it holds, and keeps the
    new states (`StateCache`; ignored with an `observer` or a `replan`). With `drop_idle_arms`,
    an arm and hand that stand still throughout (`idle_sides`) are left out of the physics
    model (`scene_with_sides`): a one-handed plan's other arm only costs time there (0.78x the
    CPU time of a CD plan), and the planner keeps every motion clear of it. Observers and
    re-planners still see an `MjData` of the scene's model (`_Runner.view`); when a re-plan's
    phases move the arm left out, execution goes on with the full model from the same state
    (`_with_all_arms`). Raises `PlanError` for a plan that cannot run, before stepping anything."""
    if scene.object is None or scene.object_qpos is None:
        raise PlanError("the scene has no object to act on")
    compiled = validate_plan(scene, phases, initial_q)
    for label, value in (("settle_s", settle_s), ("hold_s", hold_s)):
        if not (math.isfinite(value) and 0.0 <= value <= 60.0):
            raise PlanError(f"{label} must be between 0 and 60 s, not {value}")
    if hold_until_still and disturbance is not None:
        raise PlanError("hold_until_still ends the hold early: the disturbance test needs the whole hold")
    if isinstance(object_pose, TablePose):
        object_qpos = scene.object_pose_qpos(object_pose)
    else:
        object_qpos = np.asarray(object_pose, dtype=float)
        if object_qpos.shape != (7,) or not np.all(np.isfinite(object_qpos)):
            raise PlanError("object_pose must be a TablePose or a finite (x, y, z, qw, qx, qy, qz) vector")
        object_qpos = object_qpos.copy()
        object_qpos[3:] /= np.linalg.norm(object_qpos[3:])

    wall = time.perf_counter()
    settings = settings_for(scene) if settings is None else settings
    initial_q = np.asarray(initial_q, dtype=float)
    physics, idle = scene, ()
    if drop_idle_arms:
        idle = idle_sides(scene, compiled, initial_q)
        if idle:
            physics = scene_with_sides(scene, tuple(s for s in scene.robot.sides if s not in idle))
    model = physics_model(physics, settings)
    dt = model.opt.timestep
    runner = _make_runner(scene, physics, model, initial_q, object_qpos, observer)
    first_side = compiled[0].side
    records: list[PhaseRecord] = []
    stopped_after: str | None = None
    queue = list(compiled)
    k = 0
    keys = (_state_keys(initial_q, object_qpos, settle_s, compiled)
            if cache is not None and observer is None and replan is None and watch is None else [])
    resumed = None  # the settle and the first k phases as an earlier execution simulated them
    for j, key in enumerate(keys):
        hit = cache.get(key, model)
        if hit is None:
            break
        resumed = (j, hit)
        if j and stop is not None and stop(hit[3][-1], hit[3][0].object_final):  # once per phase, in order, as below
            stopped_after, hold_s, disturbance = hit[3][-1].name, 0.0, None
            queue = queue[:j]
            break
    if resumed is None:
        settle = runner.run("settle", "settle", first_side, round(settle_s / dt))
        if keys:
            cache.put(keys[0], model, runner, (settle,))
    else:
        k, (_, data, command, (settle, *done)) = resumed
        mujoco.mj_copyData(runner.data, model, data)  # the runner's own MjData of `model` takes the state
        runner.command = command.copy()
        records = list(done)
        cache.hits += 1
    while k < len(queue) and stopped_after is None:
        item = queue[k]
        k += 1
        traj = item.phase.trajectory
        steps = round(traj.duration / dt)
        times = traj.start_time + dt * np.arange(1, steps + 1)
        if steps:
            times[-1] = traj.end_time  # the phase ends on its last sample exactly
        targets = traj.at(times) if steps else None
        if steps == 0:  # a single sample: a new command, no time
            runner.command[item.columns] = traj.positions[-1]
            runner.apply_command()
        resting = item.phase.kind == REST_KIND  # ends the phase, not the execution, once the object is still
        records.append(runner.run(item.phase.name, item.phase.kind, item.side, steps, targets, item.columns,
                                  StillObject() if resting else watch))
        if resting:
            runner.watched = False
        if keys:
            cache.put(keys[k], model, runner, (settle, *records))
        if runner.watched or (stop is not None and stop(records[-1], settle.object_final)):
            queue, stopped_after = queue[:k], item.phase.name
            hold_s = 0.0
            disturbance = None
            break
        if replan is not None:
            view = runner.view()
            rest = replan(records[-1], view, runner.command.copy())
            runner.absorb(view)
            if rest is not None:
                queue = queue[:k] + list(validate_plan(scene, rest, runner.command)) if rest else queue[:k]
                if runner.view_scene is not None and set(idle_sides(scene, queue[k:], runner.command)) < set(idle):
                    runner = _with_all_arms(runner, scene, settings)  # the new phases move an arm left out
                    model = runner.model
    last_side = queue[-1].side
    hold = runner.run("hold", "hold", last_side, round(hold_s / dt), watch=StillObject() if hold_until_still else None)
    sim_s = float(runner.data.time)
    wall_s = time.perf_counter() - wall

    trials: list[DisturbanceTrial] = []
    skipped: str | None = None
    wall_disturbance = time.perf_counter()
    if disturbance is not None:
        rest_z = float(settle.object_final[2])
        height = float(runner.data.qpos[runner.object_qpos][2]) - rest_z
        if height < disturbance.min_clearance_m or runner.object_on_table():
            skipped = f"the object is not held off the table at the end of the hold (height {height:.3f} m above rest)"
        else:
            runner.observer = None
            snapshot = copy.copy(runner.data)
            weight = float(scene.object.mass) * float(np.linalg.norm(model.opt.gravity))
            for label, direction in DIRECTIONS:
                trials.append(_push(runner, snapshot, label, np.array(direction), disturbance.factor * weight,
                                    disturbance, last_side))
    wall_disturbance = time.perf_counter() - wall_disturbance
    return ExecutionRecord(
        settle=settle, phases=tuple(records), hold=hold, disturbances=tuple(trials), disturbance_skipped=skipped,
        rest_pose=_frozen(settle.object_final), object_mass=float(scene.object.mass),
        object_extents=_frozen(scene.object.extents), table=scene.table, settings=settings,
        sim_s=sim_s, wall_s=wall_s, wall_s_disturbance=wall_disturbance, stopped_after=stopped_after,
    )
