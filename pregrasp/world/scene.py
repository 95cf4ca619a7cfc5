"""The scene: the robot seated at a table with one object resting on it, as one MuJoCo model.

World frame (DESIGN.md): x forward from the robot toward the table, y to the robot's left,
z up; the table top is horizontal and an object's pose on it is (x, y, yaw) about its upright
axis z. The object is a free body whose collision geometry is its convex parts; the table–object
contact is an explicit pair so that its friction is the object's sliding friction.

A `Scene` is built once per (robot, object, table) and reused for every pose: poses only change
`qpos`, never the model (`scene_for` caches the compiled model).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from pregrasp.errors import PoseError
from pregrasp.world.robot import ENV_BITS, Robot, compose_robot, load_robot

if TYPE_CHECKING:
    from pregrasp.world.objects import ObjectModel

OBJECT_BODY = "object"
SUPPORT_GEOM = "object_support"  # the object's convex hull, for its table contact only
TABLE_GEOM = "table_top"


@dataclass(frozen=True)
class Table:
    """A rectangular table top; the robot sits at its near edge (smallest x).

    Defaults (DESIGN.md): top at 0.72 m, near edge at x = 0.30 m where a seated person's table
    edge is, reaching x = 1.40 m and y = ±1.0 m (1.1 m × 2.0 m).
    """

    near_edge_x: float = 0.30
    far_edge_x: float = 1.40
    left_edge_y: float = 1.0
    right_edge_y: float = -1.0
    top_z: float = 0.72
    thickness: float = 0.04
    friction: float = 0.4

    @property
    def centre(self) -> np.ndarray:
        return np.array([(self.near_edge_x + self.far_edge_x) / 2, (self.left_edge_y + self.right_edge_y) / 2])

    @property
    def half_size(self) -> np.ndarray:
        return np.array([(self.far_edge_x - self.near_edge_x) / 2, (self.left_edge_y - self.right_edge_y) / 2])

    def contains(self, points_xy: np.ndarray) -> np.ndarray:
        """Whether each (x, y) point lies on the table top."""
        p = np.atleast_2d(points_xy)
        return (
            (p[:, 0] >= self.near_edge_x) & (p[:, 0] <= self.far_edge_x)
            & (p[:, 1] >= self.right_edge_y) & (p[:, 1] <= self.left_edge_y)
        )


@dataclass(frozen=True)
class TablePose:
    """An object's pose resting on the table: position of its bounding-box centre in x, y and yaw (rad)."""

    x: float
    y: float
    yaw: float

    def quat(self) -> np.ndarray:
        return np.array([math.cos(self.yaw / 2), 0.0, 0.0, math.sin(self.yaw / 2)])


MAX_TILT_RAD = math.radians(10.0)
"""An object tilted more than this is not lying on the table the way the planner assumes."""


def table_pose_of(object_qpos: np.ndarray, roll_axis: int | None = None) -> TablePose | None:
    """The table pose (x, y, yaw) of an object lying upright; None when it is tilted more than
    `MAX_TILT_RAD` (yaw of the rotation q = (w, x, y, z): atan2(2(wz + xy), 1 − 2(y² + z²))).

    An object that is a body of revolution about its horizontal `roll_axis` (0: x, 1: y;
    `ObjectModel.roll_axis`) may have rolled about it: it lies the way the planner assumes when
    that axis is level, and its yaw is the axis' heading (minus the axis' own, 90° for y)."""
    w, x, y, z = (float(v) for v in object_qpos[3:7] / np.linalg.norm(object_qpos[3:7]))
    if roll_axis is not None:
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.array([w, x, y, z]))
        axis = rot.reshape(3, 3)[:, roll_axis]
        if abs(math.asin(max(-1.0, min(1.0, float(axis[2]))))) > MAX_TILT_RAD:
            return None
        return TablePose(float(object_qpos[0]), float(object_qpos[1]), math.atan2(axis[1], axis[0]) - roll_axis * math.pi / 2)
    up_z = 1.0 - 2.0 * (x * x + y * y)  # world z of the body's z axis
    if math.acos(max(-1.0, min(1.0, up_z))) > MAX_TILT_RAD:
        return None
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return TablePose(float(object_qpos[0]), float(object_qpos[1]), yaw)


def yaw_rotation(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def footprint_corners(extents: np.ndarray, pose: TablePose) -> np.ndarray:
    """(4, 2) corners of the object's bounding box on the table at `pose`."""
    hx, hy = extents[0] / 2, extents[1] / 2
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    return local @ yaw_rotation(pose.yaw)[:2, :2].T + np.array([pose.x, pose.y])


def _add_object(spec: mujoco.MjSpec, obj: ObjectModel, table: Table) -> None:
    """The object as a free body: one convex mesh geom per part, explicit inertia from the mesh."""
    body = spec.worldbody.add_body(name=OBJECT_BODY, pos=[table.centre[0], table.centre[1], table.top_z + obj.extents[2] / 2])
    body.add_freejoint(name="object_free")
    mesh = obj.mesh
    props = mesh if mesh.is_volume else mesh.convex_hull
    scale = obj.mass / max(props.volume, 1e-12)
    inertia = np.asarray(props.moment_inertia) * scale  # about the centre of mass, in the object frame
    body.explicitinertial = True
    body.mass = obj.mass
    body.ipos = np.asarray(props.center_mass)
    body.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    for i, part in enumerate(obj.convex_parts):
        name = f"object_part{i}"
        spec.add_mesh(name=name, uservert=np.asarray(part.vertices, dtype=float).ravel(),
                      userface=np.asarray(part.faces, dtype=np.int32).ravel())
        body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name, mass=0.0,
                      friction=[obj.friction, 0.005, 0.0001], rgba=[0.85, 0.45, 0.2, 1.0],
                      contype=ENV_BITS[0], conaffinity=ENV_BITS[1], condim=4)
    # The table–object contact: an explicit pair with the object's sliding friction. A rigid
    # body resting on (or sliding over) a plane touches it only at vertices of its convex hull,
    # so with several convex parts the pair is made with the hull alone (a support geom that
    # collides with nothing else): the CD's 16 parts gave 64 table contacts at rest, the hull 4.
    support = obj.convex_parts[0] if len(obj.convex_parts) == 1 else None
    if support is None:
        hull = obj.mesh.convex_hull
        spec.add_mesh(name=SUPPORT_GEOM, uservert=np.asarray(hull.vertices, dtype=float).ravel(),
                      userface=np.asarray(hull.faces, dtype=np.int32).ravel())
        body.add_geom(name=SUPPORT_GEOM, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=SUPPORT_GEOM, mass=0.0,
                      friction=[obj.friction, 0.005, 0.0001], rgba=[0.0, 0.0, 0.0, 0.0], group=4,
                      contype=0, conaffinity=0, condim=4)
    spec.add_pair(geomname1=TABLE_GEOM, geomname2=SUPPORT_GEOM if support is None else "object_part0", condim=4,
                  friction=[obj.friction, obj.friction, 0.005, 0.0001, 0.0001])
    spec.add_exclude(bodyname1="table", bodyname2=OBJECT_BODY)


def _add_table(spec: mujoco.MjSpec, table: Table) -> None:
    hx, hy = table.half_size
    body = spec.worldbody.add_body(name="table", pos=[table.centre[0], table.centre[1], table.top_z - table.thickness / 2])
    body.add_geom(name=TABLE_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, table.thickness / 2],
                  rgba=[0.62, 0.47, 0.33, 1.0], friction=[table.friction, 0.005, 0.0001],
                  contype=ENV_BITS[0], conaffinity=ENV_BITS[1])
    leg_h = (table.top_z - table.thickness) / 2
    for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]):
        body.add_geom(name=f"table_leg{i}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.025, 0.025, leg_h],
                      pos=[sx * (hx - 0.05), sy * (hy - 0.05), -table.thickness / 2 - leg_h],
                      rgba=[0.45, 0.34, 0.24, 1.0], contype=0, conaffinity=0)


def build_scene_spec(robot: Robot, obj: ObjectModel | None, table: Table) -> mujoco.MjSpec:
    """The whole scene as an MjSpec: floor, lights, table, robot and (optionally) the object."""
    spec = mujoco.MjSpec()
    spec.modelname = "pregrasp_scene"
    spec.option.timestep = 0.002
    # Elliptic friction cones with a high impratio keep finger pads from slipping (DESIGN.md).
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.93, 0.95, 0.98], rgb2=[0.75, 0.8, 0.88], width=64, height=64)
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[4, 4, 0.1],
                            rgba=[0.82, 0.84, 0.86, 1.0], contype=0, conaffinity=0)
    spec.worldbody.add_light(name="key", pos=[0.6, -1.0, 3.0], dir=[0.0, 0.3, -1.0], diffuse=[0.7, 0.7, 0.7])
    spec.worldbody.add_light(name="fill", pos=[1.5, 1.0, 2.5], dir=[-0.4, -0.3, -1.0], diffuse=[0.3, 0.3, 0.3])
    _add_table(spec, table)
    compose_robot(robot.description, spec)
    if robot.description.torso is not None:
        for side in robot.sides:  # the arm's base is bolted to the torso
            spec.add_exclude(bodyname1="torso", bodyname2=robot.root_body(side))
    if obj is not None:
        _add_object(spec, obj, table)
    return spec


@dataclass(eq=False)
class Scene:
    """A compiled scene and the indices the planner needs; one per (robot, object, table).

    The model is shared and must not be modified; each user makes its own `MjData`
    (`new_data`). Joint configurations are vectors over `joint_names` (all robot joints, in
    `Robot.all_joints()` order).
    """

    robot: Robot
    table: Table
    object: ObjectModel | None
    model: mujoco.MjModel
    joint_names: tuple[str, ...] = field(init=False)
    qpos_index: np.ndarray = field(init=False)
    dof_index: np.ndarray = field(init=False)
    object_qpos: slice | None = field(init=False)
    object_geoms: frozenset[int] = field(init=False)
    robot_geom_side: dict[int, str] = field(init=False)

    def __post_init__(self) -> None:
        m = self.model
        self.joint_names = self.robot.all_joints()
        self.qpos_index = np.array([m.jnt_qposadr[m.joint(n).id] for n in self.joint_names])
        self.dof_index = np.array([m.jnt_dofadr[m.joint(n).id] for n in self.joint_names])
        if self.object is not None:
            adr = m.jnt_qposadr[m.joint("object_free").id]
            self.object_qpos = slice(adr, adr + 7)
            body = m.body(OBJECT_BODY).id
            # the object's shape: its convex parts (not the support geom of its table contact)
            self.object_geoms = frozenset(int(g) for g in np.nonzero(m.geom_bodyid == body)[0] if m.geom(int(g)).name != SUPPORT_GEOM)
        else:
            self.object_qpos = None
            self.object_geoms = frozenset()
        sides: dict[int, str] = {}
        for side in self.robot.sides:
            root = m.body(self.robot.root_body(side)).id
            for g in range(m.ngeom):
                b = m.geom_bodyid[g]
                while b not in (0, root):
                    b = m.body_parentid[b]
                if b == root:
                    sides[g] = side
        self.robot_geom_side = sides

    def new_data(self) -> mujoco.MjData:
        data = mujoco.MjData(self.model)
        data.qpos[self.qpos_index] = self.home_configuration()
        mujoco.mj_kinematics(self.model, data)
        return data

    def home_configuration(self) -> np.ndarray:
        home: dict[str, float] = {}
        for side in self.robot.sides:
            home.update(self.robot.home(side))
        return np.array([home[n] for n in self.joint_names])

    def joint_range(self) -> np.ndarray:
        """(n, 2) joint limits in `joint_names` order."""
        return self.model.jnt_range[[self.model.joint(n).id for n in self.joint_names]].copy()

    def object_pose_qpos(self, pose: TablePose) -> np.ndarray:
        """The object's free-joint qpos (x, y, z, qw, qx, qy, qz) resting on the table at `pose`."""
        if self.object is None:
            raise ValueError("this scene has no object")
        z = self.table.top_z + float(self.object.extents[2]) / 2
        return np.concatenate([[pose.x, pose.y, z], pose.quat()])

    def check_pose(self, pose: TablePose) -> None:
        """Raise `PoseError` if the object at `pose` is not wholly on the table or overlaps the robot."""
        if self.object is None:
            raise ValueError("this scene has no object")
        values = (pose.x, pose.y, pose.yaw)
        if not all(math.isfinite(v) for v in values):
            raise PoseError(f"--pose {pose.x} {pose.y} {pose.yaw}: the pose must be finite numbers (x y yaw in m, m, rad)")
        corners = footprint_corners(np.asarray(self.object.extents), pose)
        if not self.table.contains(corners).all():
            t = self.table
            raise PoseError(
                f"--pose {pose.x:g} {pose.y:g} {pose.yaw:g}: the object's footprint leaves the table top "
                f"(x {t.near_edge_x:g}..{t.far_edge_x:g} m, y {t.right_edge_y:g}..{t.left_edge_y:g} m); "
                f"choose x, y so the whole object rests on it"
            )
        data = self.new_data()
        data.qpos[self.object_qpos] = self.object_pose_qpos(pose)
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_collision(self.model, data)
        for contact in data.contact[: data.ncon]:
            geoms = {int(contact.geom1), int(contact.geom2)}
            if geoms & self.object_geoms and any(g in self.robot_geom_side or self.model.geom(g).name in ("torso", "head") for g in geoms) and contact.dist < 0:
                raise PoseError(f"--pose {pose.x:g} {pose.y:g} {pose.yaw:g}: the object would be inside the robot; move it away from the body")


@functools.lru_cache(maxsize=32)  # a bench's objects, each also without one arm (`scene_with_sides`)
def _scene_cached(robot: Robot, obj: ObjectModel | None, table: Table) -> Scene:
    model = build_scene_spec(robot, obj, table).compile()
    return Scene(robot=robot, table=table, object=obj, model=model)


def scene_for(obj: ObjectModel | None, robot: Robot | None = None, table: Table | None = None) -> Scene:
    """The compiled scene for an object (cached: the same arguments give the same `Scene`)."""
    return _scene_cached(robot if robot is not None else load_robot(), obj, table if table is not None else Table())


def scene_with_sides(scene: Scene, sides: tuple[str, ...]) -> Scene:
    """`scene` with only the arms (and hands) of `sides` mounted: the same table, object, torso
    and, for those sides, the same bodies, joints, actuators and names (cached like `scene_for`).
    Physics of a plan that never moves one arm runs on it (`pregrasp.sim.execute`)."""
    if tuple(sides) == scene.robot.sides:
        return scene
    description = scene.robot.description
    unknown = [s for s in sides if s not in description.sides]
    if unknown or not sides:
        raise ValueError(f"sides must be a non-empty subset of {', '.join(description.sides)}, not {sides}")
    robot = Robot(replace(description, mounts=tuple(m for m in description.mounts if m.side in sides)))
    return _scene_cached(robot, scene.object, scene.table)
