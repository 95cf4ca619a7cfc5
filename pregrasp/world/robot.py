"""The robot: a description (TOML) and its composition into a MuJoCo model with `MjSpec`.

A robot description names an arm model and a hand model (MJCF files or fragments read from
installed packages at run time), where the hand goes on the arm's flange, the arm mounts, joint
groups, fingertip sites and the palm frame. `compose_robot` attaches one arm per mount with the
hand on its flange; a left hand is the mirror image of the model's right hand
(`pregrasp.world.mirror`). The built-in humanoid is `data/humanoid.toml`.

Names in the composed model: arm elements get the prefix ``"{side}/"`` and hand elements
``"{side}/hand/"`` on top of their names in the source files, e.g. ``right/hand/robot0:FFJ3``.
`Robot` maps hand-local names ("FFJ3") and groups to those names.
"""

from __future__ import annotations

import functools
import importlib.util
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from pregrasp.errors import RobotDescriptionError
from pregrasp.world.mirror import mirror_subtree_x

DEFAULT_DESCRIPTION = Path(__file__).parent / "data" / "humanoid.toml"
SIDES = ("right", "left")

# Collision bits (contype / conaffinity). The environment and the arms collide with everything;
# a hand collides with the environment, the arms and the other hand but not with itself (its
# finger–finger pairs are explicit <pair>s in the hand model).
ENV_BITS = (1, 1)
HAND_BITS = {"right": (2, 1 | 4), "left": (4, 1 | 2)}


@dataclass(frozen=True)
class ModelSource:
    """Where a model comes from: an MJCF text (with `{package}` / `{here}` placeholders) or a file."""

    mjcf: str | None
    file: str | None
    package: str | None
    here: Path
    mesh_path_from: str | None = None
    mesh_path_to: str | None = None

    def _expand(self, text: str, where: str) -> str:
        values = {"here": str(self.here)}
        if self.package is not None:
            spec = importlib.util.find_spec(self.package)
            if spec is None or not spec.submodule_search_locations:
                raise RobotDescriptionError(
                    f"{where}: package '{self.package}' is not installed (pip install {self.package})"
                )
            values["package"] = spec.submodule_search_locations[0]
        try:
            return text.format(**values)
        except (KeyError, IndexError, ValueError) as error:
            raise RobotDescriptionError(f"{where}: bad placeholder in model text ({error}); use {{package}} or {{here}}") from None

    def load(self, where: str) -> mujoco.MjSpec:
        """Parse the model into a fresh MjSpec (cheap: no meshes are read before compilation)."""
        try:
            if self.file is not None:
                path = Path(self._expand(self.file, where))
                if not path.is_file():
                    raise RobotDescriptionError(f"{where}.file: model file '{path}' does not exist")
                spec = mujoco.MjSpec.from_file(str(path))
            else:
                spec = mujoco.MjSpec.from_string(self._expand(self.mjcf or "", where))
        except (ValueError, mujoco.FatalError) as error:
            raise RobotDescriptionError(f"{where}: the model does not parse: {str(error).strip()}") from None
        if self.mesh_path_from and self.mesh_path_to:
            old = self._expand(self.mesh_path_from, where)
            new = self._expand(self.mesh_path_to, where)
            for mesh in spec.meshes:
                if mesh.file.startswith(old) and not Path(mesh.file).is_file():
                    mesh.file = new + mesh.file[len(old):]
        for mesh in spec.meshes:
            if mesh.file and not Path(mesh.file).is_absolute():
                mesh.file = str(Path(spec.meshdir or "") / mesh.file)
            if mesh.file and not Path(mesh.file).is_file():
                raise RobotDescriptionError(f"{where}: mesh '{mesh.name}' names a missing file '{mesh.file}'")
        return spec


@dataclass(frozen=True)
class FingerDescription:
    name: str
    joints: tuple[str, ...]
    tip_site: str
    distal_geom: str


@dataclass(frozen=True)
class ArmDescription:
    model: ModelSource
    root_body: str
    shoulder_body: str
    flange_body: str
    flange_pos: tuple[float, float, float]
    flange_quat: tuple[float, float, float, float]
    joints: tuple[str, ...]
    kp: tuple[float, ...]
    force_limit: tuple[float, ...]
    velocity_limit: tuple[float, ...]
    home: tuple[float, ...]
    remove_bodies: tuple[str, ...] = ()
    remove_geom_meshes: tuple[str, ...] = ()
    remove_sites: tuple[str, ...] = ()


@dataclass(frozen=True)
class HandDescription:
    model: ModelSource
    root_body: str
    name_prefix: str
    palm_body: str
    wrist_joints: tuple[str, ...]
    fingers: tuple[FingerDescription, ...]
    finger_kp: float | None
    model_side: str
    wrist_kp: float | None = None

    @property
    def finger_joints(self) -> tuple[str, ...]:
        return tuple(j for finger in self.fingers for j in finger.joints)

    def finger(self, name: str) -> FingerDescription:
        for finger in self.fingers:
            if finger.name == name:
                return finger
        raise KeyError(f"no finger '{name}' (known: {', '.join(f.name for f in self.fingers)})")


@dataclass(frozen=True)
class Mount:
    side: str
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]


@dataclass(frozen=True)
class Torso:
    pos: tuple[float, float, float]
    half_size: tuple[float, float, float]
    head_pos: tuple[float, float, float]
    head_radius: float


@dataclass(frozen=True)
class RobotDescription:
    name: str
    path: Path
    arm: ArmDescription
    hand: HandDescription
    mounts: tuple[Mount, ...]
    torso: Torso | None
    gravity_compensation: bool

    @functools.cached_property
    def sides(self) -> tuple[str, ...]:
        return tuple(m.side for m in self.mounts)

    def mount(self, side: str) -> Mount:
        for mount in self.mounts:
            if mount.side == side:
                return mount
        raise KeyError(f"robot '{self.name}' has no {side} arm (sides: {', '.join(self.sides)})")


# --------------------------------------------------------------------------------------------
# Loading and validating a description


class _Table:
    """A TOML table being read, for messages that name the file and the field."""

    def __init__(self, data: Any, path: Path, where: str):
        if not isinstance(data, dict):
            raise RobotDescriptionError(f"{path.name}: {where} must be a table")
        self.data, self.path, self.where = data, path, where
        self.used: set[str] = set()

    def _name(self, key: str) -> str:
        return f"{self.path.name}: {self.where + '.' if self.where else ''}{key}"

    def get(self, key: str, kind: type | tuple[type, ...], default: Any = ..., length: int | None = None) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise RobotDescriptionError(f"{self._name(key)} is missing")
            return default
        value = self.data[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if kind is tuple:
            if not isinstance(value, list):
                raise RobotDescriptionError(f"{self._name(key)} must be a list")
            if length is not None and len(value) != length:
                raise RobotDescriptionError(f"{self._name(key)} must have {length} entries, not {len(value)}")
            return tuple(value)
        if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
            raise RobotDescriptionError(f"{self._name(key)} must be of type {getattr(kind, '__name__', kind)}")
        return value

    def floats(self, key: str, length: int | None = None, default: Any = ...) -> tuple[float, ...]:
        values = self.get(key, tuple, default, length)
        if values is default:
            return values
        try:
            out = tuple(float(v) for v in values if not isinstance(v, bool))
        except (TypeError, ValueError):
            out = ()
        if len(out) != len(values) or not all(math.isfinite(v) for v in out):
            raise RobotDescriptionError(f"{self._name(key)} must be a list of finite numbers")
        return out

    def strings(self, key: str, default: Any = ...) -> tuple[str, ...]:
        values = self.get(key, tuple, default)
        if values is default:
            return values
        if not all(isinstance(v, str) for v in values):
            raise RobotDescriptionError(f"{self._name(key)} must be a list of names")
        return values

    def table(self, key: str) -> _Table:
        self.used.add(key)
        if key not in self.data:
            raise RobotDescriptionError(f"{self._name(key)} is missing")
        return _Table(self.data[key], self.path, f"{self.where + '.' if self.where else ''}{key}")

    def tables(self, key: str) -> list[_Table]:
        self.used.add(key)
        items = self.data.get(key)
        if not isinstance(items, list) or not items:
            raise RobotDescriptionError(f"{self._name(key)} must be a non-empty array of tables ([[{key}]])")
        prefix = f"{self.where + '.' if self.where else ''}{key}"
        return [_Table(item, self.path, f"{prefix}[{i}]") for i, item in enumerate(items)]

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise RobotDescriptionError(f"{self._name(unknown[0])} is not a known field (known: {', '.join(sorted(self.used))})")


def _model_source(table: _Table) -> ModelSource:
    mjcf = table.get("mjcf", str, None)
    file = table.get("file", str, None)
    if (mjcf is None) == (file is None):
        raise RobotDescriptionError(f"{table.path.name}: {table.where} needs exactly one of 'mjcf' or 'file'")
    return ModelSource(
        mjcf=mjcf,
        file=file,
        package=table.get("package", str, None),
        here=table.path.parent,
        mesh_path_from=table.get("mesh_path_from", str, None),
        mesh_path_to=table.get("mesh_path_to", str, None),
    )


def _quat(table: _Table, key: str) -> tuple[float, float, float, float]:
    quat = np.array(table.floats(key, 4))
    norm = float(np.linalg.norm(quat))
    if norm < 1e-9:
        raise RobotDescriptionError(f"{table.path.name}: {table.where}.{key} is not a rotation (zero quaternion)")
    return tuple(float(v) for v in quat / norm)  # type: ignore[return-value]


def _read_arm(table: _Table) -> ArmDescription:
    joints = table.strings("joints")
    n = len(joints)
    arm = ArmDescription(
        model=_model_source(table),
        root_body=table.get("root_body", str),
        shoulder_body=table.get("shoulder_body", str),
        flange_body=table.get("flange_body", str),
        flange_pos=table.floats("flange_pos", 3),  # type: ignore[arg-type]
        flange_quat=_quat(table, "flange_quat"),
        joints=joints,
        kp=table.floats("kp", n),
        force_limit=table.floats("force_limit", n),
        velocity_limit=table.floats("velocity_limit", n),
        home=table.floats("home", n),
        remove_bodies=table.strings("remove_bodies", ()),
        remove_geom_meshes=table.strings("remove_geom_meshes", ()),
        remove_sites=table.strings("remove_sites", ()),
    )
    table.finish()
    return arm


def _read_hand(table: _Table) -> HandDescription:
    fingers = []
    for finger_table in table.tables("fingers"):
        fingers.append(
            FingerDescription(
                name=finger_table.get("name", str),
                joints=finger_table.strings("joints"),
                tip_site=finger_table.get("tip_site", str),
                distal_geom=finger_table.get("distal_geom", str),
            )
        )
        finger_table.finish()
    finger_kp = table.get("finger_kp", float, None)
    if finger_kp is not None and not finger_kp > 0:
        raise RobotDescriptionError(f"{table.path.name}: hand.finger_kp must be positive")
    wrist_kp = table.get("wrist_kp", float, None)
    if wrist_kp is not None and not wrist_kp > 0:
        raise RobotDescriptionError(f"{table.path.name}: hand.wrist_kp must be positive")
    model_side = table.get("model_side", str, "right")
    if model_side not in SIDES:
        raise RobotDescriptionError(f"{table.path.name}: hand.model_side must be 'right' or 'left'")
    hand = HandDescription(
        model=_model_source(table),
        root_body=table.get("root_body", str),
        name_prefix=table.get("name_prefix", str, ""),
        palm_body=table.get("palm_body", str),
        wrist_joints=table.strings("wrist_joints", ()),
        fingers=tuple(fingers),
        finger_kp=finger_kp,
        model_side=model_side,
        wrist_kp=wrist_kp,
    )
    table.finish()
    return hand


def load_description(path: str | Path | None = None) -> RobotDescription:
    """Read and check a robot description; `None` gives the built-in humanoid."""
    path = Path(path) if path is not None else DEFAULT_DESCRIPTION
    if not path.is_file():
        raise RobotDescriptionError(f"robot description '{path}' does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise RobotDescriptionError(f"{path.name}: not valid TOML ({error})") from None
    top = _Table(data, path, "")
    mounts = []
    for mount_table in top.tables("mounts"):
        side = mount_table.get("side", str)
        if side not in SIDES:
            raise RobotDescriptionError(f"{path.name}: {mount_table.where}.side must be 'right' or 'left', not '{side}'")
        mounts.append(Mount(side=side, pos=mount_table.floats("pos", 3), quat=_quat(mount_table, "quat")))  # type: ignore[arg-type]
        mount_table.finish()
    if len({m.side for m in mounts}) != len(mounts):
        raise RobotDescriptionError(f"{path.name}: mounts name the same side twice")
    torso = None
    if "torso" in data:
        t = top.table("torso")
        torso = Torso(
            pos=t.floats("pos", 3),  # type: ignore[arg-type]
            half_size=t.floats("half_size", 3),  # type: ignore[arg-type]
            head_pos=t.floats("head_pos", 3),  # type: ignore[arg-type]
            head_radius=t.get("head_radius", float),
        )
        t.finish()
    description = RobotDescription(
        name=top.get("name", str),
        path=path,
        arm=_read_arm(top.table("arm")),
        hand=_read_hand(top.table("hand")),
        mounts=tuple(mounts),
        torso=torso,
        gravity_compensation=top.get("gravity_compensation", bool, True),
    )
    top.finish()
    return description


# --------------------------------------------------------------------------------------------
# Composition


def _require(found: Any, what: str, name: str, path: Path, field: str) -> Any:
    if found is None:
        raise RobotDescriptionError(f"{path.name}: {field} names {what} '{name}' that the model does not have")
    return found


def _prepare_hand(description: RobotDescription, side: str, kinematic_only: bool) -> mujoco.MjsBody:
    """Load the hand, mirror it for the other side, set collision bits and gains; return its root."""
    hand = description.hand
    spec = hand.model.load("hand")
    for key in ("nuser_jnt", "nuser_site", "nuser_tendon", "nuser_sensor", "nuser_actuator", "nuser_body", "nuser_geom"):
        setattr(spec, key, -1)
    spec.njmax = -1
    spec.nconmax = -1
    root = _require(spec.body(hand.root_body), "a body", hand.root_body, description.path, "hand.root_body")
    _require(spec.body(hand.palm_body), "a body", hand.palm_body, description.path, "hand.palm_body")
    prefix = hand.name_prefix
    for joint_name in (*hand.wrist_joints, *hand.finger_joints):
        _require(spec.joint(prefix + joint_name), "a joint", joint_name, description.path, "hand.fingers/wrist_joints")
    for finger in hand.fingers:
        _require(spec.site(finger.tip_site), "a site", finger.tip_site, description.path, f"hand.fingers.{finger.name}.tip_site")
        _require(spec.geom(finger.distal_geom), "a geom", finger.distal_geom, description.path, f"hand.fingers.{finger.name}.distal_geom")
    for texture in list(spec.textures):  # the hand file's green skybox: the scene has its own
        if texture.type == mujoco.mjtTexture.mjTEXTURE_SKYBOX:
            spec.delete(texture)
    # The root goes exactly where the description's flange frame says: drop its pose in the
    # hand file (the Shadow Hand's wrist sits 0.256 m along its forearm there).
    root.pos = [0.0, 0.0, 0.0]
    root.quat = [1.0, 0.0, 0.0, 0.0]
    root.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    if side != hand.model_side:
        mirror_subtree_x(spec, root)
    contype, conaffinity = HAND_BITS[side]
    for geom in [*root.geoms, *root.find_all(mujoco.mjtObj.mjOBJ_GEOM)]:
        if geom.contype or geom.conaffinity:
            geom.contype, geom.conaffinity = contype, conaffinity
    if kinematic_only:
        # Only the wrist chain matters for the palm pose: drop what refers to finger joints.
        for element in [*spec.tendons, *spec.actuators, *spec.sensors, *spec.pairs, *spec.excludes]:
            spec.delete(element)
        palm = spec.body(hand.palm_body)
        for child in list(palm.bodies):
            spec.delete(child)
    else:
        wrist = {prefix + j for j in hand.wrist_joints}
        for actuator in spec.actuators:
            kp = hand.wrist_kp if actuator.target in wrist else hand.finger_kp
            if kp is not None:
                actuator.gainprm[0] = kp
                actuator.biasprm[1] = -kp
    return root


def _prepare_arm(description: RobotDescription) -> mujoco.MjSpec:
    arm = description.arm
    spec = arm.model.load("arm")
    spec.nuser_actuator = -1
    path = description.path
    _require(spec.body(arm.root_body), "a body", arm.root_body, path, "arm.root_body")
    _require(spec.body(arm.shoulder_body), "a body", arm.shoulder_body, path, "arm.shoulder_body")
    flange = _require(spec.body(arm.flange_body), "a body", arm.flange_body, path, "arm.flange_body")
    for name in arm.joints:
        _require(spec.joint(name), "a joint", name, path, "arm.joints")
    for name in arm.remove_bodies:
        spec.delete(_require(spec.body(name), "a body", name, path, "arm.remove_bodies"))
    for name in arm.remove_sites:
        spec.delete(_require(spec.site(name), "a site", name, path, "arm.remove_sites"))
    for body in spec.worldbody.find_all(mujoco.mjtObj.mjOBJ_BODY):
        for geom in list(body.geoms):
            if geom.meshname in arm.remove_geom_meshes:
                spec.delete(geom)
    for actuator in list(spec.actuators):
        spec.delete(actuator)
    for geom in spec.worldbody.find_all(mujoco.mjtObj.mjOBJ_GEOM):
        if geom.contype or geom.conaffinity:
            geom.contype, geom.conaffinity = ENV_BITS
    return spec


def _add_arm_actuators(spec: mujoco.MjSpec, description: RobotDescription, side: str) -> None:
    arm = description.arm
    for name, kp, limit in zip(arm.joints, arm.kp, arm.force_limit):
        joint = spec.joint(f"{side}/{name}")
        spec.add_actuator(
            name=f"{side}/{name}/servo",
            target=joint.name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            gainprm=[kp] + [0.0] * 9,
            biasprm=[0.0, -kp, 0.0] + [0.0] * 7,
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            ctrlrange=joint.range,
            forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            forcerange=[-limit, limit],
        )


def compose_robot(
    description: RobotDescription,
    spec: mujoco.MjSpec | None = None,
    sides: Sequence[str] | None = None,
    kinematic_only: bool = False,
) -> mujoco.MjSpec:
    """Attach the arms (with their hands) of `description` to `spec`'s world body.

    `kinematic_only` builds the palm-pose chain only (arm + wrist joints, no fingers, no
    actuators): the small model the arm IK works on.
    """
    spec = spec if spec is not None else mujoco.MjSpec()
    for side in sides if sides is not None else description.sides:
        mount = description.mount(side)
        arm_spec = _prepare_arm(description)
        flange = arm_spec.body(description.arm.flange_body)
        hand_root = _prepare_hand(description, side, kinematic_only)
        frame = flange.add_frame(pos=description.arm.flange_pos, quat=description.arm.flange_quat)
        frame.attach_body(hand_root, "hand/", "")
        world_frame = spec.worldbody.add_frame(pos=mount.pos, quat=mount.quat)
        world_frame.attach_body(arm_spec.body(description.arm.root_body), f"{side}/", "")
        if not kinematic_only:
            _add_arm_actuators(spec, description, side)
        if description.gravity_compensation:
            root = spec.body(f"{side}/{description.arm.root_body}")
            for body in [root, *root.find_all(mujoco.mjtObj.mjOBJ_BODY)]:
                body.gravcomp = 1.0
    if description.torso is not None and not kinematic_only:
        torso = description.torso
        body = spec.worldbody.add_body(name="torso", pos=torso.pos)
        body.add_geom(name="torso", type=mujoco.mjtGeom.mjGEOM_BOX, size=torso.half_size, rgba=[0.55, 0.57, 0.62, 1.0],
                      contype=ENV_BITS[0], conaffinity=ENV_BITS[1])
        head = np.asarray(torso.head_pos) - np.asarray(torso.pos)
        body.add_geom(name="head", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[torso.head_radius, 0, 0], pos=head,
                      rgba=[0.55, 0.57, 0.62, 1.0], contype=ENV_BITS[0], conaffinity=ENV_BITS[1])
    return spec


# --------------------------------------------------------------------------------------------
# Names in the composed model


@dataclass(frozen=True)
class Robot:
    """Names of the composed robot's parts, by side ("right", "left") and group.

    All names are names in the composed MuJoCo model; `hand_joint(side, "FFJ3")` maps a
    hand-local joint name (as templates use) to it.
    """

    description: RobotDescription

    @property
    def sides(self) -> tuple[str, ...]:
        return self.description.sides

    def _check(self, side: str) -> None:
        if side not in self.sides:
            raise KeyError(f"robot '{self.description.name}' has no {side} arm (sides: {', '.join(self.sides)})")

    def arm_joints(self, side: str) -> tuple[str, ...]:
        self._check(side)
        return tuple(f"{side}/{name}" for name in self.description.arm.joints)

    def hand_joint(self, side: str, local: str) -> str:
        self._check(side)
        return f"{side}/hand/{self.description.hand.name_prefix}{local}"

    def hand_local_name(self, side: str, model_name: str) -> str:
        prefix = f"{side}/hand/{self.description.hand.name_prefix}"
        if not model_name.startswith(prefix):
            raise KeyError(f"'{model_name}' is not a joint of the {side} hand")
        return model_name[len(prefix):]

    def wrist_joints(self, side: str) -> tuple[str, ...]:
        return tuple(self.hand_joint(side, j) for j in self.description.hand.wrist_joints)

    def ik_joints(self, side: str) -> tuple[str, ...]:
        """The joints that place the palm: the arm's and the wrist's."""
        return self.arm_joints(side) + self.wrist_joints(side)

    def finger_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.description.hand.fingers)

    def finger_joints(self, side: str, finger: str | None = None) -> tuple[str, ...]:
        hand = self.description.hand
        locals_ = hand.finger(finger).joints if finger is not None else hand.finger_joints
        return tuple(self.hand_joint(side, j) for j in locals_)

    def hand_joints(self, side: str) -> tuple[str, ...]:
        return self.wrist_joints(side) + self.finger_joints(side)

    def fingertip_sites(self, side: str) -> dict[str, str]:
        self._check(side)
        return {f.name: f"{side}/hand/{f.tip_site}" for f in self.description.hand.fingers}

    def distal_geoms(self, side: str) -> dict[str, str]:
        self._check(side)
        return {f.name: f"{side}/hand/{f.distal_geom}" for f in self.description.hand.fingers}

    def palm_body(self, side: str) -> str:
        self._check(side)
        return f"{side}/hand/{self.description.hand.palm_body}"

    def shoulder_body(self, side: str) -> str:
        self._check(side)
        return f"{side}/{self.description.arm.shoulder_body}"

    def root_body(self, side: str) -> str:
        self._check(side)
        return f"{side}/{self.description.arm.root_body}"

    def all_joints(self) -> tuple[str, ...]:
        return tuple(j for side in self.sides for j in self.arm_joints(side) + self.hand_joints(side))

    def home(self, side: str) -> dict[str, float]:
        """Home joint values: the arm's from the description, the hand's at zero (open, flat)."""
        values = dict(zip(self.arm_joints(side), self.description.arm.home))
        values.update({j: 0.0 for j in self.hand_joints(side)})
        return values


@functools.lru_cache(maxsize=8)
def _load_robot_cached(path: Path) -> Robot:
    return Robot(load_description(path))


def load_robot(path: str | Path | None = None) -> Robot:
    """The robot of a description file (cached by path); `None` gives the built-in humanoid."""
    return _load_robot_cached(Path(path).resolve() if path is not None else DEFAULT_DESCRIPTION)


def joint_limits(model: mujoco.MjModel, names: Sequence[str]) -> np.ndarray:
    """(n, 2) ranges of named joints in a compiled model."""
    return np.array([model.joint(name).range for name in names], dtype=float)

