"""Arm motion planning: collision-free joint-space paths (straight segment or OMPL RRT-Connect),
deterministic shortcutting and time parametrisation into fixed-step joint trajectories.

Modules: `trajectory` (JointTrajectory), `resolution` (collision-checking step from lever
arms), `validity` (subspace state / segment checks), `rrt` (plan_path), `shortcut`, `timing`,
`plan` (plan_motion: path → shortcut → timing).
"""

from pregrasp.motion.plan import MotionResult, plan_motion
from pregrasp.motion.rrt import PathResult, plan_path
from pregrasp.motion.shortcut import shortcut
from pregrasp.motion.timing import acceleration_limits, time_parametrize, velocity_limits
from pregrasp.motion.trajectory import JointTrajectory
from pregrasp.motion.validity import SubspaceChecker

__all__ = [
    "JointTrajectory",
    "MotionResult",
    "PathResult",
    "SubspaceChecker",
    "acceleration_limits",
    "plan_motion",
    "plan_path",
    "shortcut",
    "time_parametrize",
    "velocity_limits",
]
