"""pregrasp: pre-grasp sliding and grasping for a humanoid with multi-fingered hands.

Implements Kappler, Chang, Pollard, Asfour, Dillmann, "Templates for pre-grasp sliding
interactions", Robotics and Autonomous Systems 60 (2012) 411-423, with plans checked in MuJoCo.
"""

__version__ = "0.1.0"
