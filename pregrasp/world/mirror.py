"""Mirror a kinematic tree in an `mujoco.MjSpec` through the plane x = 0 of its root frame.

A reflection R = diag(-1, 1, 1) maps a right hand onto a left hand. Applied to a body tree:

- every position p (body, inertial, joint, geom, site, capsule `fromto`) becomes R p;
- every orientation Q becomes R Q R, a proper rotation: quaternion (w, x, y, z) -> (w, x, -y, -z);
- a hinge about axis a turning by q becomes a hinge about -R a turning by q, so that joint
  ranges, actuators and tendons keep their sign: a = (ax, ay, az) -> (ax, -ay, -az);
- the shape of each geom is reflected in its own frame: primitives (sphere, capsule, cylinder,
  box, ellipsoid) are symmetric under x -> -x, meshes get their x scale negated.

Mass, inertia and all distances are preserved exactly.
"""

from __future__ import annotations

import mujoco
import numpy as np

_REFLECT = np.array([-1.0, 1.0, 1.0])


def _resolved_quat(quat, alt: mujoco.MjsOrientation, compiler: mujoco.MjsCompiler) -> np.ndarray:
    """An orientation as a quaternion, whatever form (euler, axis-angle, ...) it was given in."""
    if alt.type == mujoco.mjtOrientation.mjORIENTATION_QUAT:
        return np.array(quat, dtype=float)
    resolved = mujoco.MjSpec.resolve_orientation(compiler.degree, compiler.eulerseq, alt)
    alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    return np.array(resolved, dtype=float)


def _mirror_quat(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = quat
    return np.array([w, x, -y, -z])


def _mirror_frame(element: mujoco.MjsBody | mujoco.MjsGeom | mujoco.MjsSite, compiler: mujoco.MjsCompiler) -> None:
    element.pos = np.asarray(element.pos) * _REFLECT
    element.quat = _mirror_quat(_resolved_quat(element.quat, element.alt, compiler))


def _mirror_fromto(element: mujoco.MjsGeom | mujoco.MjsSite) -> None:
    fromto = np.asarray(element.fromto, dtype=float)
    if np.all(np.isfinite(fromto)) and np.any(fromto != 0.0):
        element.fromto = fromto * np.concatenate([_REFLECT, _REFLECT])


def mirror_subtree_x(spec: mujoco.MjSpec, root: mujoco.MjsBody) -> None:
    """Mirror `root`'s subtree in place through the x = 0 plane of `root`'s own frame.

    `root` keeps its pose in its parent; everything below it (and its own geoms, sites,
    joints and inertia) is reflected. Meshes used by the subtree get their x scale negated,
    so they must not be shared with geoms outside it.
    """
    compiler = spec.compiler
    meshes: set[str] = set()
    bodies = [root, *root.find_all(mujoco.mjtObj.mjOBJ_BODY)]
    for body in bodies:
        if body is not root:
            _mirror_frame(body, compiler)
        body.ipos = np.asarray(body.ipos) * _REFLECT
        body.iquat = _mirror_quat(_resolved_quat(body.iquat, body.ialt, compiler))
        full = np.asarray(body.fullinertia, dtype=float)
        if np.all(np.isfinite(full)):  # (ixx, iyy, izz, ixy, ixz, iyz) -> R I R
            body.fullinertia = full * np.array([1.0, 1.0, 1.0, -1.0, -1.0, 1.0])
        for joint in body.joints:
            joint.pos = np.asarray(joint.pos) * _REFLECT
            if joint.type in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                # A slide along a moves to R a; a hinge about a to -R a (see module docstring).
                sign = -1.0 if joint.type == mujoco.mjtJoint.mjJNT_HINGE else 1.0
                joint.axis = sign * np.asarray(joint.axis) * _REFLECT
        for geom in body.geoms:
            _mirror_frame(geom, compiler)
            _mirror_fromto(geom)
            if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
                meshes.add(geom.meshname)
        for site in body.sites:
            _mirror_frame(site, compiler)
            _mirror_fromto(site)
    for name in meshes:
        mesh = spec.mesh(name)
        mesh.scale = np.asarray(mesh.scale) * _REFLECT
