"""Contact and solver settings for executing plans in physics, applied to a copy of a scene's model.

The planning scene (`pregrasp.world.scene`) is built for kinematics; executing a plan needs a
contact model in which a hand can press, drag and hold objects. `physics_model(scene)` returns a
copy of the scene's compiled model with the settings of `PhysicsSettings` written into its
`MjModel` fields (no recompilation: the copy is made once per scene and settings and cached).

What the settings do and why. Numbers are from MuJoCo 4.0.1 with the reference plans of
`pregrasp.sim.reference_plans` (`benchmarks/sim.py --sweep`): a credit card (0.76 mm, 5 g)
dragged 15 cm by four pads pressing ~2.3 N in all, a CD (1.2 mm, 16 g) likewise, and a
0.4 kg stapler pinched from above and lifted 0.15 m.

* Friction. The paper assumes the fingers grip better than the table: every hand geom gets
  μ = 1.0 (rubber-like pads); the table–object pairs keep the object's own sliding friction
  (0.4 by default). MuJoCo combines two geoms' friction coefficients by taking the larger of
  each, so the object's geoms are given no torsional or rolling friction of their own and
  condim 3: the hand then decides every hand–object contact. No `priority` is set anywhere
  (a priority geom's friction would be copied onto the hand's contacts and spoil slides).
  With the hand at μ 0.5 the card slipped 13 mm and the CD 25 mm instead of 4 and 10.
* Elliptic friction cones and impratio 10 (friction as hard as the normal direction): with
  pyramidal cones and impratio 1 the card slipped 103 mm over a 150 mm drag; elliptic with
  impratio 1, 11 mm; impratio 10, 4 mm; 100, 3.4 mm. The pinched stapler turned 13° in the
  hand with pyramidal cones, 7° with elliptic ones at impratio 1, 2° with these.
* Soft-finger pads: the distal pads get condim 6 (sliding, torsional and rolling friction).
  A capsule tip touches a face at one point; two such points cannot resist a torque about the
  line through them, and a pinch pivots there (DESIGN.md saw a CD turn 55–80°; the stapler,
  squeezed with only ~6 N, turned 10–17° about its grasp axis with point contacts or 5 mm of
  torsion and 4–8° with 10 mm; squeezed with the reference plan's ~20 N, 2° with any).
  The coefficients (m) stand for a pad's contact patch of radius a ≈ 7 mm: torsion up to
  about (2/3)·μ·a·N ≈ 5 mm × N, rolling 2 mm × N. On slides they cost ~1.5–2 mm of slip
  (point contacts: card 2.5 mm, CD 7.7 mm instead of 3.9 and 9.8).
* Stiff contacts (solref 4 ms, critically damped; solimp 0.95 → 0.99 over 1 mm) on the hand,
  the table and the object alike. With MuJoCo's defaults (20 ms; 0.9 → 0.95) the pads sank
  0.76 mm into the 0.76 mm card and touched the table through it (DESIGN.md: 0.9 mm into a
  CD); with these, 0.19 mm and never. Steady penetration scales with (1 − d)·τ².
* Time step 1 ms and the implicitfast integrator: the contact time constant must be at
  least twice the step (MuJoCo's rule for stable soft contacts; `PhysicsSettings` refuses
  less), and a pad at 0.1 m/s moves 0.1 mm per step. At 2 ms the card slipped 13 mm; 0.5 ms
  gave 3.1 mm at twice the cost. implicitfast integrates the servos' gains and the
  joint damping implicitly (the arm's kp 870 / damping 100 servos, the fingers' 10 g links).
* Objects at least 1 cm thick (`settings_for`) are run with a 2 ms step and contacts of
  8 ms (`THICK_OBJECT_SETTINGS`), half the steps for the same simulated time. Steady
  penetration grows with τ² to ~0.8 mm (the card's 0.19 mm × 4): under 8 % of such an
  object's thinnest side, and a pad moves 0.2 mm a step. Thinner objects (cards, CDs, rulers,
  keys: 0.76–2 mm) keep 1 ms and 4 ms. Measured on Table 2's six thick objects, poses 0–5
  (34 closed-loop trials, planner and judge both at the coarse step): 30 plans confirmed
  instead of 31 (the one lost, a stapler, had used the whole budget of physics slides at
  1 ms), planning 0.68× and execution with judging 0.53× (medians of per-trial ratios). The
  same 30 plans executed open-loop under both settings: the same verdict for 26, lift heights
  within 3 mm; two passed only at 2 ms and two only at 1 ms (a slide landing a few mm apart
  and the grasp closing beside the object), so the coarse step judges neither more nor less
  leniently there.
* Newton solver, 100 iterations, tolerance 1e-8: converged contact forces each step. The
  no-slip pass (`noslip_iterations`) took 1.5 mm off the card's slip at twice the cost; off.

What a step costs (MuJoCo's timers, CPU time, a stapler plan: a one-handed slide and grasp).
`mj_step` takes 70 µs with the hand in the air and 100–170 µs with it pressing or holding;
Python (commands, samples) adds 8 %. Collision 22–35 µs (the broad phase 10; the narrow phase
12–20, up to 8 µs of it the arms' self pairs, now off: below); constraints 16–71 µs;
velocities 11; kinematics 8. The constraint rows: 48 dry-friction rows of the hands' joints (the Shadow Hand's frictionloss) always, 11–17
joint limits, 1–4 tendon limits and the contacts. Newton uses 1–6 iterations per step on
average (at most 13 of the 100 allowed): tolerance 1e-6 or 1e-7 instead of 1e-8 costs the same
within noise (0.98–1.04×) and moves the object up to 3 mm; the dense Jacobian is 1.3× slower.
Each arm's links do not collide with each other nor with its own hand (`arm_self_collision`):
~25 mesh–mesh pairs (link0–link2, link5–link7, palm–link6, ...) tested every step. Without them
the narrow phase of the stapler's grasp plan took 13 µs instead of 20 (its hand-in-the-air plan
10 instead of 18), its CPU time 0.80–0.82× (3 paired runs each), and both records are the same to
the bit (those pairs never touch: the planner checks its paths free of them in the scene model).
Letting the idle arm and hand of a one-handed plan sleep (MuJoCo's sleeping trees) saved 14–19 %
in session 5 (0.89–0.95× in session 13); instead, since session 13, an arm and hand that a plan
never moves are left out of the physics model altogether (`pregrasp.sim.execute.idle_sides`,
`pregrasp.world.scene.scene_with_sides`: 37 instead of 68 degrees of freedom, 84 geoms instead
of 143): 0.66–0.80× the CPU time of executing and judging a one-handed plan (8 plans, paired).
Like sleeping, it changes the acting side's round-off (the stapler's reference grasp: poses within
0.5 mm), so verdicts near a threshold can flip either way; on the full Table 2 it gave 124 plans,
123 confirmed against 123 and 122 (docs/physics.md, "Idle arms left out").

What the settings cannot fix (measured, reported to the owners of `pregrasp.world`):

* The wrist servos (kp 5 N m/rad, from the Shadow Hand model) sag ~0.08 rad under the
  stapler held 11 cm in front of the wrist, i.e. ~1 cm at the fingertips; with kp 50 the lag
  fell from 10.7 to 3.2 mm and the slides slipped 2.7 / 5.5 mm (card / CD) instead of 3.9 /
  9.8 (`wrist_kp` is here for experiments).
* The fingers' distal joint J0 follows J1 through a tendon with ±1 mm (±0.14 rad) of slack:
  the first ~0.1 rad of a squeeze folds the fingertip back and presses nothing.
* The CD's collision model is 16 convex wedges: pads on their seams get contact normals
  tilted up to 25°, chatter and slip ~10 mm over 15 cm where a one-part card slips ~4 mm.
  Its table contact is its convex hull (`pregrasp.world.scene`, a support geom colliding with
  the table alone): 4 contacts at rest instead of 64; the pads still touch the wedges.
"""

from __future__ import annotations

import copy
import threading
from dataclasses import dataclass

import mujoco
import numpy as np

from pregrasp.world.robot import HAND_BITS
from pregrasp.world.scene import OBJECT_BODY, TABLE_GEOM, Scene

_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


@dataclass(frozen=True)
class PhysicsSettings:
    """Contact and solver settings for execution (see the module docstring for each value)."""

    timestep: float = 0.001
    """s; ≤ half the contact time constant, ≤ 0.1 mm of pad travel per step at 0.1 m/s."""
    integrator: str = "implicitfast"
    """Implicit in the servo gains and joint damping: stable with stiff position servos."""
    cone: str = "elliptic"
    """Friction cone: elliptic (as hard as the normal direction) or pyramidal (MuJoCo default)."""
    impratio: float = 10.0
    """Friction-to-normal impedance ratio: a dragged card slipped 4 mm with 10, 11 mm with 1."""
    iterations: int = 100
    """Newton iterations per step (at most; converged contact forces, see `tolerance`)."""
    ls_iterations: int = 50
    tolerance: float = 1e-8
    noslip_iterations: int = 0
    """The no-slip post-pass (0 = off): 1.5 mm less slip on a 15 cm slide for twice the cost."""
    hand_friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    """Sliding μ, torsional (m) and rolling (m) friction of every hand collision geom."""
    pad_condim: int = 6
    """Contact dimension of the distal pads: 6 = sliding + torsional + rolling (soft finger)."""
    pad_friction: tuple[float, float, float] = (1.0, 0.005, 0.002)
    """Pads: μ 1.0; torsion 5 mm ≈ (2/3)·μ·a and rolling 2 mm for a ~7.5 mm contact patch."""
    solref: tuple[float, float] = (0.004, 1.0)
    """Contact time constant (s) and damping ratio on hand, table and object geoms and pairs."""
    solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.001, 0.5, 2.0)
    """Impedance 0.95 at contact rising to 0.99 at 1 mm penetration."""
    wrist_kp: float | None = None
    """Position gain (N m/rad) of the hands' wrist servos for experiments; None keeps the robot
    description's (the Shadow Hand model's kp 5: a 0.4 kg object held 11 cm in front of the
    wrist makes it sag ~0.08 rad, ~1 cm at the fingertips)."""
    coupling_slack_m: float | None = None
    """Half-width (m of tendon) of the fingers' J0–J1 coupling tendons; None keeps the model's."""
    table_object_friction: float | None = None
    """Override of the table–object sliding μ (None: the object's own friction from the scene)."""
    arm_self_collision: bool = False
    """Whether an arm's links collide with each other and with its own hand. Off: each arm's
    geoms take its hand's collision bits (`pregrasp.world.robot.HAND_BITS`: nothing of one side
    collides with the same side; the other arm, the torso, the table and the object still do).
    The planner checks those pairs in the scene's own model and keeps its paths free of them;
    their mesh–mesh narrow phase cost ~20 % of a step (module docstring)."""

    def __post_init__(self) -> None:
        if not (self.timestep > 0.0 and self.timestep <= 0.01):
            raise ValueError(f"PhysicsSettings.timestep must be in (0, 0.01] s, not {self.timestep}")
        if self.integrator not in _INTEGRATORS:
            raise ValueError(f"PhysicsSettings.integrator must be one of {', '.join(_INTEGRATORS)}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise ValueError("PhysicsSettings.cone must be 'elliptic' or 'pyramidal'")
        if self.pad_condim not in (1, 3, 4, 6):
            raise ValueError("PhysicsSettings.pad_condim must be 1, 3, 4 or 6")
        if self.solref[0] > 0 and self.solref[0] < 2 * self.timestep:
            raise ValueError(
                f"PhysicsSettings.solref time constant {self.solref[0]} s is less than twice the time step "
                f"{self.timestep} s; MuJoCo's contacts go unstable there"
            )


DEFAULT_SETTINGS = PhysicsSettings()
THICK_OBJECT_SETTINGS = PhysicsSettings(timestep=0.002, solref=(0.008, 1.0))
THIN_OBJECT_M = 0.01
"""Objects whose thinnest side is below this (m) are run with `DEFAULT_SETTINGS`."""


def settings_for(scene: Scene) -> PhysicsSettings:
    """The settings a scene's plans are executed with: `THICK_OBJECT_SETTINGS` for an object at
    least `THIN_OBJECT_M` thick, `DEFAULT_SETTINGS` otherwise (module docstring)."""
    if scene.object is None or float(np.min(scene.object.extents)) < THIN_OBJECT_M:
        return DEFAULT_SETTINGS
    return THICK_OBJECT_SETTINGS


@dataclass(frozen=True)
class GeomGroups:
    """Collision geoms of a physics model by role (ids)."""

    table: tuple[int, ...]
    object: tuple[int, ...]
    hand: dict[str, tuple[int, ...]]  # by side: every collision geom of the hand
    pads: dict[str, dict[str, int]]  # by side and finger: the distal pad geom


def _subtree_collision_geoms(m: mujoco.MjModel, root: int) -> tuple[int, ...]:
    """The geoms with collision bits on the body `root` and its descendants."""
    ids = []
    for g in range(m.ngeom):
        if not (m.geom_contype[g] or m.geom_conaffinity[g]):
            continue
        b = int(m.geom_bodyid[g])
        while b not in (0, root):
            b = int(m.body_parentid[b])
        if b == root:
            ids.append(g)
    return tuple(ids)


def geom_groups(scene: Scene) -> GeomGroups:
    """The table-top, object, hand and pad geoms of a scene."""
    m = scene.model
    robot = scene.robot
    hand: dict[str, tuple[int, ...]] = {}
    pads: dict[str, dict[str, int]] = {}
    for side in robot.sides:
        hand[side] = _subtree_collision_geoms(m, m.body(f"{side}/hand/{robot.description.hand.root_body}").id)
        pads[side] = {finger: m.geom(name).id for finger, name in robot.distal_geoms(side).items()}
    obj_body = m.body(OBJECT_BODY).id if scene.object is not None else -1
    objects = tuple(int(g) for g in np.nonzero(m.geom_bodyid == obj_body)[0]) if obj_body >= 0 else ()
    return GeomGroups(table=(m.geom(TABLE_GEOM).id,), object=objects, hand=hand, pads=pads)


def apply_settings(model: mujoco.MjModel, scene: Scene, settings: PhysicsSettings) -> None:
    """Write `settings` into `model` (a copy of `scene.model`) in place."""
    opt = model.opt
    opt.timestep = settings.timestep
    opt.integrator = _INTEGRATORS[settings.integrator]
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if settings.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    opt.impratio = settings.impratio
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.iterations = settings.iterations
    opt.ls_iterations = settings.ls_iterations
    opt.tolerance = settings.tolerance
    opt.noslip_iterations = settings.noslip_iterations
    groups = geom_groups(scene)
    stiff = [*groups.table, *groups.object, *(g for ids in groups.hand.values() for g in ids)]
    for g in stiff:
        model.geom_solref[g] = settings.solref
        model.geom_solimp[g] = settings.solimp
        model.geom_priority[g] = 0
    for ids in groups.hand.values():
        for g in ids:
            model.geom_friction[g] = settings.hand_friction
    for pads in groups.pads.values():
        for g in pads.values():
            model.geom_friction[g] = settings.pad_friction
            model.geom_condim[g] = settings.pad_condim
    # MuJoCo takes the larger condim and the larger of each friction coefficient of two geoms:
    # the object's geoms are made point contacts with no torsional or rolling friction of their
    # own, so that the hand decides those (its table contact is the explicit pair below).
    for g in groups.object:
        model.geom_condim[g] = 3
        model.geom_friction[g, 1:] = 0.0
    if not settings.arm_self_collision:
        for side in scene.robot.sides:
            for g in _subtree_collision_geoms(model, model.body(scene.robot.root_body(side)).id):
                model.geom_contype[g], model.geom_conaffinity[g] = HAND_BITS[side]
    if settings.wrist_kp is not None:
        for a in wrist_actuators(model, scene):
            model.actuator_gainprm[a, 0] = settings.wrist_kp
            model.actuator_biasprm[a, 1] = -settings.wrist_kp
    if settings.coupling_slack_m is not None:
        for t in coupling_tendons(model):
            model.tendon_range[t] = (-settings.coupling_slack_m, settings.coupling_slack_m)
    # The table–object pairs (one per convex part): stiff like the geoms, the object's friction.
    object_geoms = set(groups.object)
    for p in range(model.npair):
        if int(model.pair_geom1[p]) in object_geoms or int(model.pair_geom2[p]) in object_geoms:
            model.pair_solref[p] = settings.solref
            model.pair_solimp[p] = settings.solimp
            if settings.table_object_friction is not None:
                mu = settings.table_object_friction
                model.pair_friction[p, :2] = mu


def wrist_actuators(model: mujoco.MjModel, scene: Scene) -> tuple[int, ...]:
    """The servos of the hands' wrist joints."""
    wrists = {model.joint(j).id for side in scene.robot.sides for j in scene.robot.wrist_joints(side)}
    return tuple(a for a in range(model.nu) if int(model.actuator_trnid[a, 0]) in wrists)


def coupling_tendons(model: mujoco.MjModel) -> tuple[int, ...]:
    """Tendons that couple two joints within a narrow range (the Shadow Hand's J0 to its J1:
    0.00705 q_J0 − 0.00805 q_J1 within ±1 mm, i.e. ±0.14 rad of play on J0)."""
    out = []
    for t in range(model.ntendon):
        narrow = model.tendon_limited[t] and model.tendon_range[t, 1] - model.tendon_range[t, 0] < 0.01
        if model.tendon_num[t] == 2 and narrow and model.tendon_range[t, 0] < 0.0 < model.tendon_range[t, 1]:
            out.append(t)
    return tuple(out)


_cache: dict[tuple[int, PhysicsSettings], tuple[Scene, mujoco.MjModel]] = {}
_cache_lock = threading.Lock()
_CACHE_SIZE = 32  # a bench's objects, each also without one arm


def physics_model(scene: Scene, settings: PhysicsSettings = DEFAULT_SETTINGS) -> mujoco.MjModel:
    """The scene's model with execution settings (a cached copy; the scene's own model is untouched).

    Treat the returned model as read-only: it is shared by every execution of this scene."""
    key = (id(scene), settings)
    with _cache_lock:
        hit = _cache.get(key)
        if hit is not None and hit[0] is scene:
            return hit[1]
    model = copy.copy(scene.model)
    apply_settings(model, scene, settings)
    with _cache_lock:
        if len(_cache) >= _CACHE_SIZE:
            _cache.pop(next(iter(_cache)))
        _cache[key] = (scene, model)  # the scene is kept alive so that its id is not reused
    return model
