"""Kinematic replay of a plan: the robot's joints and the object's *planned* pose at any time.

The planner assumes (as the paper does) that the object moves rigidly with the hand in the
phases that move it (the slide, the lift): there its pose is the palm's motion applied to its
pose at the start of the phase. `frames` yields the scene states of a plan at a fixed rate, for
pictures and videos of the planned motion (`pregrasp render`).
"""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import numpy as np

from pregrasp.plan import Plan
from pregrasp.world.kinematics import Pose, SceneQuery, mat_to_quat, quat_to_mat
from pregrasp.world.scene import Scene


def frames(scene: Scene, plan: Plan, fps: float = 20.0) -> Iterator[tuple[float, str, mujoco.MjData]]:
    """(plan time, phase name, scene data) at `fps`, with the object following the planned motion."""
    query = SceneQuery(scene)
    joints = {n: float(v) for n, v in plan.initial_configuration.items()}
    object_qpos = scene.object_pose_qpos(plan.start_pose)
    side = plan.hands[0] if plan.hands else scene.robot.sides[0]
    clock = 0.0
    for phase in plan.phases:
        traj = phase.trajectory
        joints.update(zip(traj.joint_names, map(float, traj.start)))
        query.set_configuration(np.array([joints.get(n, 0.0) for n in scene.joint_names]), object_qpos)
        palm0 = query.palm_pose(side)
        obj0 = Pose(object_qpos[:3].copy(), quat_to_mat(object_qpos[3:]))
        hold = palm0.inverse().compose(obj0)
        times = np.arange(0.0, traj.duration + 1e-9, 1.0 / fps) if traj.duration > 0 else np.zeros(1)
        for t in times:
            joints.update(zip(traj.joint_names, map(float, traj.at(traj.start_time + t))))
            query.set_configuration(np.array([joints.get(n, 0.0) for n in scene.joint_names]), object_qpos)
            if phase.object_moves:
                obj = query.palm_pose(side).compose(hold)
                object_qpos = np.concatenate([obj.pos, mat_to_quat(obj.rot)])
                query.set_object(object_qpos)
            yield clock + float(t), phase.name, query.data
        clock += traj.duration
