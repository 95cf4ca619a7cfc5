"""Joint limits and tendon couplings of the Shadow Hand, read from the installed model.

The hand is gymnasium-robotics' Shadow Hand (`envs/assets/hand/robot.xml`); joint names are
given without the `robot0:` prefix (FFJ3, ..., THJ0). The mirrored left hand has the same names
and ranges, so one table serves both hands. The model is compiled with MuJoCo from a small
wrapper (the hand's own `shared.xml`, `shared_asset.xml` and `robot.xml`); the result is cached.
The robot module may later provide the same data from the assembled robot.
"""

from __future__ import annotations

import functools
import importlib.util
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

from pregrasp.errors import RobotDescriptionError

_PREFIX = "robot0:"
#: Joints of the arm's IK chain (the wrist); a preshape configuration c omits them (DESIGN, §4.1.1).
WRIST_JOINTS: tuple[str, ...] = ("WRJ1", "WRJ0")


@dataclass(frozen=True)
class JointCoupling:
    """A fixed tendon `lo <= coef_a * q[joint_a] + coef_b * q[joint_b] <= hi` (the J0-J1 coupling)."""

    name: str
    joint_a: str
    coef_a: float
    joint_b: str
    coef_b: float
    lo: float
    hi: float

    def residual(self, q_a: float, q_b: float) -> float:
        """Signed violation: 0 inside the range, else the distance to it (tendon length units)."""
        length = self.coef_a * q_a + self.coef_b * q_b
        if length < self.lo:
            return length - self.lo
        if length > self.hi:
            return length - self.hi
        return 0.0


def hand_asset_dir() -> Path:
    """Folder with gymnasium-robotics' hand assets (found without importing the package)."""
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise RobotDescriptionError(
            "gymnasium-robotics is not installed: the Shadow Hand model (envs/assets/hand/robot.xml) is needed "
            "for the hand's joint limits; install it with pip"
        )
    assets = Path(list(spec.submodule_search_locations)[0]) / "envs" / "assets"
    if not (assets / "hand" / "robot.xml").is_file():
        raise RobotDescriptionError(f"Shadow Hand model not found at {assets / 'hand' / 'robot.xml'}")
    return assets


@functools.lru_cache(maxsize=1)
def _compiled_hand():  # -> mujoco.MjModel
    import mujoco

    assets = hand_asset_dir()
    hand = assets / "hand"
    xml = (
        f'<mujoco><compiler angle="radian" meshdir="{assets / "stls" / "hand"}"/>'
        f'<include file="{hand / "shared.xml"}"/>'
        f'<asset><include file="{hand / "shared_asset.xml"}"/></asset>'
        f'<worldbody><include file="{hand / "robot.xml"}"/></worldbody></mujoco>'
    )
    return mujoco.MjSpec.from_string(xml).compile()


def _strip(name: str) -> str:
    return name[len(_PREFIX):] if name.startswith(_PREFIX) else name


@functools.lru_cache(maxsize=1)
def shadow_hand_joint_limits() -> Mapping[str, tuple[float, float]]:
    """All hinge joints of the hand (wrist included) -> (lower, upper) in rad, in model order."""
    import mujoco

    model = _compiled_hand()
    limits: dict[str, tuple[float, float]] = {}
    for j in range(model.njnt):
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            continue
        name = _strip(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j))
        lo, hi = (float(v) for v in model.jnt_range[j])
        limits[name] = (lo, hi)
    return MappingProxyType(limits)


@functools.lru_cache(maxsize=1)
def shadow_hand_couplings() -> tuple[JointCoupling, ...]:
    """Limited fixed tendons that couple two joints (FFJ0-FFJ1, MFJ0-MFJ1, RFJ0-RFJ1, LFJ0-LFJ1).

    Only the "c" tendons, whose coefficients have opposite signs, constrain one joint relative to
    the other; the others are per-joint range tendons.
    """
    import mujoco

    model = _compiled_hand()
    couplings = []
    for t in range(model.ntendon):
        if not model.tendon_limited[t]:
            continue
        adr, num = model.tendon_adr[t], model.tendon_num[t]
        if num != 2 or any(model.wrap_type[adr + k] != mujoco.mjtWrap.mjWRAP_JOINT for k in range(2)):
            continue
        coefs = [float(model.wrap_prm[adr + k]) for k in range(2)]
        if coefs[0] * coefs[1] >= 0:
            continue
        names = [_strip(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(model.wrap_objid[adr + k]))) for k in range(2)]
        lo, hi = (float(v) for v in model.tendon_range[t])
        tname = _strip(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TENDON, t))
        couplings.append(JointCoupling(tname, names[0], coefs[0], names[1], coefs[1], lo, hi))
    return tuple(couplings)
