"""How the free-space offsets f of the shipped preshapes were derived (eq. 4, §4.3).

The database has no motion-capture data: each preshape's joint values c, axes r and w, surface
point x_s and the hand parts meant to touch (`contacts`) were authored by hand. The offset f
then follows from the hand's forward kinematics. If the palm is one of the contacts, it is the
reference: f puts the palm's contact point on x_s (the fingers then wrap or lie around it).
Otherwise the fingertips are: f puts their centroid on x_s, lifted off the surface along its
normal by their pad radius:

    f = normal * mean(pad_i) - R(r, w) * mean(p_i)

where p_i are the reference contact points in the palm frame at configuration c (fingertip
sites `S_fftip` ... `S_thtip`; for the palm the centre of the palm's collision box on its palm
side) and pad_i the radius of the distal capsule (0 for the palm). `R` is
`schema.palm_rotation`.
Each entry uses its own hand's geometry, the aligned frame taken as a proper frame; the left
hand is the mirror of the right one (contact points with x_p negated).

When the shoulder alignment of a new scene is a reflection (one axis negated), the hand built
right-handed from r and w (§4.3) is not the mirror image of the template hand: its contacts
land off x_s by twice the contacts' centroid along the palm's x axis (0 for four fingers, about
2 cm for index and middle). The finger adaptation and the pose correction of §4.4 (Fig. 4,
step 2c) absorb this.
"""

from __future__ import annotations

import functools
from typing import Mapping, Sequence

import numpy as np

from pregrasp.knowledge.hand_limits import _compiled_hand
from pregrasp.knowledge.schema import palm_rotation

_TIP_SITES = {"ff": "S_fftip", "mf": "S_mftip", "rf": "S_rftip", "lf": "S_lftip", "th": "S_thtip"}
_TIP_GEOMS = {"ff": "C_ffdistal", "mf": "C_mfdistal", "rf": "C_rfdistal", "lf": "C_lfdistal", "th": "C_thdistal"}


@functools.lru_cache(maxsize=1)
def _palm_contact() -> np.ndarray:
    """Centre of the palm's collision box `C_palm0` on its palm side (-y), in the palm frame."""
    import mujoco

    model = _compiled_hand()
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "robot0:C_palm0")
    centre, half = model.geom_pos[g].copy(), model.geom_size[g]
    centre[1] -= half[1]
    return centre


def contact_points(c: Mapping[str, float], contacts: Sequence[str], hand: str = "right") -> tuple[np.ndarray, np.ndarray]:
    """Contact points (n, 3) in the palm frame at configuration c, and their pad radii (n,)."""
    import mujoco

    model = _compiled_hand()
    data = mujoco.MjData(model)
    for name, q in c.items():
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "robot0:" + name)
        if j < 0:
            raise KeyError(name)
        data.qpos[model.jnt_qposadr[j]] = q
    mujoco.mj_kinematics(model, data)
    palm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "robot0:palm")
    origin, rot = data.xpos[palm], data.xmat[palm].reshape(3, 3)
    points, pads = [], []
    for part in contacts:
        if part == "palm":
            points.append(_palm_contact())
            pads.append(0.0)
            continue
        s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "robot0:" + _TIP_SITES[part])
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "robot0:" + _TIP_GEOMS[part])
        points.append(rot.T @ (data.site_xpos[s] - origin))
        pads.append(float(model.geom_size[g][0]))
    points_array = np.array(points)
    if hand == "left":
        points_array[:, 0] *= -1.0
    return points_array, np.array(pads)


def offset_from_contacts(
    c: Mapping[str, float],
    contacts: Sequence[str],
    r: Sequence[float],
    w: Sequence[float],
    normal: Sequence[float],
    hand: str = "right",
) -> np.ndarray:
    """The offset f (aligned object frame) that puts the contacts' centroid on x_s (see above)."""
    reference = ["palm"] if "palm" in contacts else list(contacts)
    points, pads = contact_points(c, reference, hand)
    rotation = palm_rotation(r, w)
    return np.asarray(normal, dtype=float) * pads.mean() - rotation @ points.mean(axis=0)
